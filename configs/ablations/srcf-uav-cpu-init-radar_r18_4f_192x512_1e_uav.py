# Table VI "Radar-based initialization" at the CPU size: radar-point queries, no proposal
# queries (their share goes to uniform, same Q); the proposal head and its 2D auxiliary
# loss stay.
_base_ = ['../srcf_uav/srcf-uav-cpu_r18_4f_192x512_1e_uav.py']

model = dict(pts_bbox_head=dict(
    query_init=dict(num_uniform={{_base_.num_uniform_wo_proposal}},
                    num_radar={{_base_.num_radar}}, num_proposal=0)))

_table_row = dict(method='SRCF-UAV-cpu Radar-based initialization (T.VI)',
                  modality='Img+Rad', backbone='R-18')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
