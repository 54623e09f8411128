# Table VI "Uniform initialization": uniform BEV queries only (num_queries), fixed height.
_base_ = ['../srcf_uav/srcf-uav-tiny_r50_4f_320x832_36e_uav.py']

model = dict(pts_bbox_head=dict(
    query_init=dict(num_uniform={{_base_.num_queries}}, num_radar=0, num_proposal=0)))
# the proposal head is kept without proposal queries: its 2D auxiliary loss trains the
# image features as in the full model, so the row differs in the initialisation only

_table_row = dict(method='SRCF-UAV-tiny Uniform initialization (T.VI)',
                  modality='Img+Rad', backbone='R-50')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
