# Table VI "RayFormer initialization": 2D proposals lifted to rays, only the (x, y) of the
# ray samples kept (z at the uniform height, proposal_mode='bev'); no radar queries.
# Same total query count (the radar share goes to uniform queries).
_base_ = ['../srcf_uav/srcf-uav-tiny_r50_4f_320x832_36e_uav.py']

model = dict(pts_bbox_head=dict(
    query_init=dict(num_uniform={{_base_.num_uniform_wo_radar}}, num_radar=0,
                    num_proposal={{_base_.num_proposal}}, proposal_mode='bev')))

_table_row = dict(method='SRCF-UAV-tiny RayFormer initialization (T.VI)',
                  modality='Img+Rad', backbone='R-50')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
