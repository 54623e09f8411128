# Table VI "RayFormer initialization" at the CPU size: 2D proposals lifted to rays, only
# the (x, y) of the ray samples kept (z at the uniform height, proposal_mode='bev'); no
# radar queries, their share goes to uniform queries (same Q).
_base_ = ['../srcf_uav/srcf-uav-cpu_r18_4f_192x512_1e_uav.py']

model = dict(pts_bbox_head=dict(
    query_init=dict(num_uniform={{_base_.num_uniform_wo_radar}}, num_radar=0,
                    num_proposal={{_base_.num_proposal}}, proposal_mode='bev')))

_table_row = dict(method='SRCF-UAV-cpu RayFormer initialization (T.VI)',
                  modality='Img+Rad', backbone='R-18')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
