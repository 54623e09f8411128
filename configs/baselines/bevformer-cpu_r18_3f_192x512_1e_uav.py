# BEVFormer image-only baseline at the CPU size of srcf-uav-cpu_* (ResNet-18 with the same
# GroupNorm and the same 3 FPN levels of 128 ch, 192x512, the same schedule, optimiser, bf16
# wrapper and test-time circle NMS), 3 frames as BEVFormer-tiny (key + 2 history frames,
# their BEVs built without gradients). The image features are SRCF-UAV-cpu's 3 levels (not
# BEVFormer-tiny's C5 only: at 192x512 C5 is a 6 x 16 map of 32-px cells for drones of
# ~10 px), so Table I's cpu rows differ in the head only.
# Smaller than BEVFormer-tiny so that a training step costs about SRCF-UAV-cpu's: BEV 36 x 18
# (2 m cells, BEVFormer-tiny's 2.048 m), 2 encoder layers (3 cost ~1.25 x SRCF-UAV-cpu's
# step: fp32, batch 2, 1 thread, 2.5-2.7 s vs 1.8-2.2 s; 2 layers 1.8-2.4 s), 3 decoder
# layers, 90 queries (1.5 x SRCF-UAV-cpu's 60, as SparseBEV-cpu), 4 heads, FFN 256; 8 z
# anchors over the drones' heights with one SCA point each.
_base_ = ['../srcf_uav/srcf-uav-cpu_r18_4f_192x512_1e_uav.py']

embed_dims = 128
num_levels = 3
num_heads = 4
num_frames = 3
point_cloud_range = {{_base_.point_cloud_range}}

model = dict(
    radar_encoder=None,
    pts_bbox_head=dict(
        type='BEVFormerHead',
        query_init=None,
        denoising=None,      # the base's query denoising: the BEVFormer decoder has no mask
        test_cfg=dict(ray_refine=None),   # the base's: no proposal heatmap here
        num_frames=num_frames,
        encoder=dict(
            type='BEVFormerEncoder', pc_range=point_cloud_range, bev_h=18, bev_w=36,
            embed_dims=embed_dims, num_layers=2, num_levels=num_levels, num_z_anchors=8,
            z_anchor_margin=0.5,
            layer_cfg=dict(num_heads=num_heads, tsa_points=4, sca_points=8,
                           num_bev_queue=2, ffn_hidden=256, dropout=0.1, ffn_drop=0.1)),
        decoder=dict(
            _delete_=True, type='BEVFormerDecoder', num_query=90, num_layers=3,
            embed_dims=embed_dims, num_classes={{_base_.num_classes}},
            num_heads=num_heads, num_points=4, ffn_hidden=256, dropout=0.1,
            ffn_drop=0.1)))

# 3 frames (the dataset config loads 4): the base's pipelines with this loader
train_pipeline = [dict(t, num_frames=num_frames) if t['type'] == 'LoadUAVMultiFrameImages' else t
                  for t in _base_.train_pipeline]
test_pipeline = [dict(t, num_frames=num_frames) if t['type'] == 'LoadUAVMultiFrameImages' else t
                 for t in _base_.test_pipeline]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
val_dataloader = dict(dataset=dict(pipeline=test_pipeline))
test_dataloader = dict(dataset=dict(pipeline=test_pipeline))

_table_row = dict(method='BEVFormer-cpu', modality='Img', backbone='R-18')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
