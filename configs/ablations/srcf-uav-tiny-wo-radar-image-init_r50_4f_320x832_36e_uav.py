# Table IV "w/o Radar+Image Init" (= Table VI "Uniform initialization"): the full model
# with uniform BEV queries only (same total count, num_queries), no proposal network.
_base_ = ['../srcf_uav/srcf-uav-tiny_r50_4f_320x832_36e_uav.py']

model = dict(pts_bbox_head=dict(
    query_init=dict(num_uniform={{_base_.num_queries}}, num_radar=0, num_proposal=0,
                    proposal_head=None)))

_table_row = dict(method='SRCF-UAV-tiny w/o Radar+Image Init (T.IV)',
                  modality='Img+Rad', backbone='R-50')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
