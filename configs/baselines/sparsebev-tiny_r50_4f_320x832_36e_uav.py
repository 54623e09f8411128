# SparseBEV-tiny image-only baseline (paper Table I): the SRCF-UAV-tiny modules without
# radar: no radar encoder, uniform BEV query initialisation only (900 queries, SparseBEV's
# published setting; SRCF-UAV's radar and proposal queries let it use fewer), no
# proposal network, no radar self-attention, no radar-camera fusion.
_base_ = ['../srcf_uav/srcf-uav-tiny_r50_4f_320x832_36e_uav.py']

model = dict(
    radar_encoder=None,
    pts_bbox_head=dict(
        query_init=dict(num_uniform=900, num_radar=0, num_proposal=0, proposal_head=None,
                        learn_uniform_boxes=True),   # SparseBEV's learnt query boxes
        # SparseBEV's own adaptive mixing: Pout = 128, full-rank generators
        decoder=dict(layer_cfg=dict(radar_attn=None, fusion=None, out_points=128,
                                    generator_dims=None))))

_table_row = dict(method='SparseBEV-tiny', modality='Img', backbone='R-50')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
