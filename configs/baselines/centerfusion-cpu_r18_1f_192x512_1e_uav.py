# CenterFusion image + radar baseline (Nabati & Qi, WACV 2021; shared/reference/baselines.md
# section 2) at the CPU size of srcf-uav-cpu_* (ResNet-18 with the same GroupNorm, 192x512,
# 128 FPN channels, batch 2, the same one-epoch schedule, optimiser, bf16 wrapper and 2 m
# test-time circle NMS). What differs from SRCF-UAV-cpu and why:
# - one frame (CenterFusion is single-frame): num_frames = 1 in both pipelines;
# - a CenterNet head on ONE stride-4 level (CenterFusion's output stride): the backbone
#   gives C2..C5 (out_indices 0-3) and the head reads FPN level 0 (192x512 -> 48x128);
# - radar: the raw points (RadarPointsEncoder, no learnt features) for the frustum
#   association; pillars centred on the points (the drone flies), v_r for vx / vz.
_base_ = ['../srcf_uav/srcf-uav-cpu_r18_4f_192x512_1e_uav.py']

num_frames = 1
embed_dims = 128
num_classes = {{_base_.num_classes}}
radar_in_channels = {{_base_.radar_in_channels}}
# depth normalisation of the painted radar channel: CenterFusion divides by its 60 m radar
# cut-off; ours is the data's range envelope (the proposal depths' 40 m)
radar_depth_norm = 40.0

model = dict(
    img_backbone=dict(out_indices=(0, 1, 2, 3)),
    img_neck=dict(in_channels=[64, 128, 256, 512], out_channels=embed_dims, num_outs=4),
    radar_encoder=dict(_delete_=True, type='RadarPointsEncoder',
                       in_channels=radar_in_channels),
    pts_bbox_head=dict(
        _delete_=True,
        type='CenterFusionHead',
        num_classes=num_classes,
        in_channels=embed_dims,
        feat_level=0,                    # stride 4
        depth_init=20.0,   # m, mid-envelope (CenterNet's bias 0 = 1 m; see the head)
        head_channels=64, sec_head_channels=64, num_sec_convs=3,   # CenterFusion: 256
        association=dict(
            type='FrustumRadarAssociation',
            pillar_size=(0.2, 0.2, 1.5),    # (x, y, z) m; CenterFusion's (w, l, h)
            box_ratio=0.3, depth_norm=radar_depth_norm, frustum_expansion_ratio=0.0),
        loss_heatmap=dict(type='mmdet.GaussianFocalLoss', loss_weight=1.0),
        loss_offset=dict(type='mmdet.L1Loss', loss_weight=1.0),
        loss_wh=dict(type='mmdet.L1Loss', loss_weight=0.1),
        loss_depth=dict(type='mmdet.L1Loss', loss_weight=1.0),
        loss_dims=dict(type='mmdet.L1Loss', loss_weight=1.0),
        loss_amodal=dict(type='mmdet.L1Loss', loss_weight=1.0),
        loss_velocity=dict(type='mmdet.L1Loss', loss_weight=1.0),
        loss_rot_weight=1.0,
        # top-100 detections are associated and decoded (CenterFusion's K); the heatmap's
        # 3x3 local maximum is its NMS; the circle NMS as every CPU row is scored
        test_cfg=dict(topk=100, local_maximum_kernel=3, max_num=100, score_threshold=0.05,
                      circle_nms_radius=2.0)))

# one frame (CenterFusion is single-frame): the base's pipelines with this loader
train_pipeline = [dict(t, num_frames=num_frames) if t['type'] == 'LoadUAVMultiFrameImages' else t
                  for t in _base_.train_pipeline]
test_pipeline = [dict(t, num_frames=num_frames) if t['type'] == 'LoadUAVMultiFrameImages' else t
                 for t in _base_.test_pipeline]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
val_dataloader = dict(dataset=dict(pipeline=test_pipeline))
test_dataloader = dict(dataset=dict(pipeline=test_pipeline))

_table_row = dict(method='CenterFusion-cpu', modality='Img+Rad', backbone='R-18')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
