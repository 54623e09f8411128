# Table VI "2D image proposal initialization": ray samples with their 3D coordinates
# (proposal_mode='3d'); no radar queries. 700 uniform + 10 proposals x 10 depths.
_base_ = ['../srcf_uav/srcf-uav-tiny_r50_4f_320x832_36e_uav.py']

model = dict(pts_bbox_head=dict(
    query_init=dict(num_uniform={{_base_.num_uniform_wo_radar}}, num_radar=0,
                    num_proposal={{_base_.num_proposal}}, proposal_mode='3d')))

_table_row = dict(method='SRCF-UAV-tiny 2D image proposal initialization (T.VI)',
                  modality='Img+Rad', backbone='R-50')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
