# BEVFormer-tiny image-only baseline (paper Table I; shared/reference/baselines.md section 1)
# on the SRCF-UAV-tiny backbone, data and schedule. As BEVFormer-tiny: ResNet-50 C5 only
# through a 1-level FPN (256 ch, stride 32), 3 encoder layers (TSA 8 heads x 4 points with
# num_bev_queue 2, SCA 8 heads, FFN 512), 6 decoder layers (MHSA 8 + deformable attention
# 8 heads x 4 points on the BEV), 900 queries, per-layer branches with box refinement, 3
# frames (queue_length 3: key + 2 history frames, their BEVs built without gradients).
# Changed for one camera on a static platform: no CAN bus (no ego-motion MLP, no shift or
# rotation of the previous BEV); SCA into the one camera; the BEV covers our
# point_cloud_range (72 x 36 m): 72 x 36 = 2592 queries at 1 m, BEVFormer-tiny's count
# (50 x 50 = 2500, 2.048 m cells over its 102.4 m); 8 z anchors over the drones' heights
# (-1.5 .. 15.5 m, ~2.4 m apart as BEVFormer's 4 over -4.5 .. 2.5 m) with 2 SCA points
# each (its 8 points over 4 anchors). Losses, matching, decoding: SRCF-UAV's (every row of
# Table I scored the same; BEVFormer's code_weights [1 x 8, 0.2, 0.2] are not used).
_base_ = ['../srcf_uav/srcf-uav-tiny_r50_4f_320x832_36e_uav.py']

embed_dims = 256
num_levels = 1
num_frames = 3
point_cloud_range = {{_base_.point_cloud_range}}

model = dict(
    radar_encoder=None,
    img_backbone=dict(out_indices=(3, )),
    img_neck=dict(in_channels=[2048], out_channels=embed_dims, num_outs=num_levels),
    pts_bbox_head=dict(
        type='BEVFormerHead',
        query_init=None,
        num_frames=num_frames,
        encoder=dict(
            type='BEVFormerEncoder', pc_range=point_cloud_range, bev_h=36, bev_w=72,
            embed_dims=embed_dims, num_layers=3, num_levels=num_levels, num_z_anchors=8,
            z_anchor_margin=0.5,
            layer_cfg=dict(num_heads=8, tsa_points=4, sca_points=16, num_bev_queue=2,
                           ffn_hidden=512, dropout=0.1, ffn_drop=0.1)),
        decoder=dict(
            _delete_=True, type='BEVFormerDecoder', num_query=900, num_layers=6,
            embed_dims=embed_dims, num_classes={{_base_.num_classes}}, num_heads=8,
            num_points=4, ffn_hidden=512, dropout=0.1, ffn_drop=0.1)))

# 3 frames (the dataset config loads 4): the base's pipelines with this loader
train_pipeline = [dict(t, num_frames=num_frames) if t['type'] == 'LoadUAVMultiFrameImages' else t
                  for t in _base_.train_pipeline]
test_pipeline = [dict(t, num_frames=num_frames) if t['type'] == 'LoadUAVMultiFrameImages' else t
                 for t in _base_.test_pipeline]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
val_dataloader = dict(dataset=dict(pipeline=test_pipeline))
test_dataloader = dict(dataset=dict(pipeline=test_pipeline))

_table_row = dict(method='BEVFormer-tiny', modality='Img', backbone='R-50')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
