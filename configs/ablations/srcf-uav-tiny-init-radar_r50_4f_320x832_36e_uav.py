# Table VI "Radar-based initialization": radar-point queries, no proposal queries (the
# proposal head and its 2D auxiliary loss stay); their share goes to uniform queries
# (same Q).
_base_ = ['../srcf_uav/srcf-uav-tiny_r50_4f_320x832_36e_uav.py']

model = dict(pts_bbox_head=dict(
    query_init=dict(num_uniform={{_base_.num_uniform_wo_proposal}}, num_radar={{_base_.num_radar}},
                    num_proposal=0)))   # head kept: its 2D auxiliary loss stays

_table_row = dict(method='SRCF-UAV-tiny Radar-based initialization (T.VI)',
                  modality='Img+Rad', backbone='R-50')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
