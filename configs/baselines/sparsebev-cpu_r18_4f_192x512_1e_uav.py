# SparseBEV image-only baseline at the CPU size of srcf-uav-cpu_* (ResNet-18 with the same
# GroupNorm, 192x512, 4 frames, 3 layers, the same schedule, optimiser, bf16 and test-time
# NMS): no radar encoder, no proposal network, no radar self-attention, no fusion; its
# query boxes are learnt as SparseBEV's are (centres and sizes start on the BEV grid and
# the size prior, then move). 90 queries = 1.5x SRCF-UAV-cpu's 60, the ratio of the
# paper-size baselines (900 vs 600).
# Trained by the main job next to SRCF-UAV-cpu with the same budget (Table I's two rows).
_base_ = ['../srcf_uav/srcf-uav-cpu_r18_4f_192x512_1e_uav.py']

model = dict(
    radar_encoder=None,
    pts_bbox_head=dict(
        query_init=dict(num_uniform=90, num_radar=0, num_proposal=0, proposal_head=None,
                        learn_uniform_boxes=True),
        decoder=dict(layer_cfg=dict(radar_attn=None, fusion=None)),
        # no proposal heatmap to refine with (SRCF-UAV-cpu's ray_refine)
        test_cfg=dict(ray_refine=None)))

_table_row = dict(method='SparseBEV-cpu', modality='Img', backbone='R-18')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
