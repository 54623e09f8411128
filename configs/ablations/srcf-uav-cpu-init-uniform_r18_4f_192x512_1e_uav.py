# Table VI "Uniform initialization" at the CPU size: uniform BEV queries only (Q =
# num_queries), fixed height; the proposal head is kept without proposal queries, so its
# 2D auxiliary loss trains the image features as in the full model and the row differs
# in the initialisation only. Same schedule as the full CPU model (Tables IV / VI rows).
_base_ = ['../srcf_uav/srcf-uav-cpu_r18_4f_192x512_1e_uav.py']

model = dict(pts_bbox_head=dict(
    query_init=dict(num_uniform={{_base_.num_queries}}, num_radar=0, num_proposal=0)))

_table_row = dict(method='SRCF-UAV-cpu Uniform initialization (T.VI)',
                  modality='Img+Rad', backbone='R-18')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
