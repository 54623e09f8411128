# Table VI "2D image proposal initialization" at the CPU size: ray samples with their 3D
# coordinates (proposal_mode='3d'); no radar queries (their share goes to uniform).
_base_ = ['../srcf_uav/srcf-uav-cpu_r18_4f_192x512_1e_uav.py']

model = dict(pts_bbox_head=dict(
    query_init=dict(num_uniform={{_base_.num_uniform_wo_radar}}, num_radar=0,
                    num_proposal={{_base_.num_proposal}}, proposal_mode='3d')))

_table_row = dict(method='SRCF-UAV-cpu 2D image proposal initialization (T.VI)',
                  modality='Img+Rad', backbone='R-18')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
