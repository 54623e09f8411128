# CenterFusion-tiny image + radar baseline (paper Table I's "CenterFusion"; Nabati & Qi,
# WACV 2021; shared/reference/baselines.md section 2) at SRCF-UAV-tiny's size: ResNet-50 +
# FPN, 320x832, the same 36-epoch AdamW schedule and batch. The SRCF paper's "R-50" is
# probably CenterFusion's `--arch res_50` (PoseResNet + 3 deconvolutions to stride 4,
# 64 channels) [unverified]; here the stride-4 map is FPN level 0 (256 channels) of the
# shared ResNet-50 + FPN encoder. What differs from SRCF-UAV-tiny and why:
# - one frame (CenterFusion is single-frame): num_frames = 1 in both pipelines;
# - a CenterNet head on that one level instead of the sparse query decoder;
# - radar: the raw points (RadarPointsEncoder, no learnt features) for the frustum
#   association; pillars centred on the points (the drone flies), v_r for vx / vz.
_base_ = ['../srcf_uav/srcf-uav-tiny_r50_4f_320x832_36e_uav.py']

num_frames = 1
embed_dims = {{_base_.embed_dims}}
num_classes = {{_base_.num_classes}}
radar_in_channels = {{_base_.radar_in_channels}}
# depth normalisation of the painted radar channel: CenterFusion divides by its 60 m radar
# cut-off; ours is the data's range envelope (the proposal depths' 40 m)
radar_depth_norm = 40.0

model = dict(
    radar_encoder=dict(_delete_=True, type='RadarPointsEncoder',
                       in_channels=radar_in_channels),
    pts_bbox_head=dict(
        _delete_=True,
        type='CenterFusionHead',
        num_classes=num_classes,
        in_channels=embed_dims,
        feat_level=0,                    # FPN level 0: stride 4, CenterFusion's
        depth_init=20.0,   # m, mid-envelope (CenterNet's bias 0 = 1 m; see the head)
        head_channels=256, sec_head_channels=256, num_sec_convs=3,   # CenterFusion's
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
        # 3x3 local maximum is its NMS (no circle NMS, as the paper-size rows)
        test_cfg=dict(topk=100, local_maximum_kernel=3, max_num=100,
                      score_threshold=0.05)))

# one frame (CenterFusion is single-frame): the base's pipelines with this loader
train_pipeline = [dict(t, num_frames=num_frames) if t['type'] == 'LoadUAVMultiFrameImages' else t
                  for t in _base_.train_pipeline]
test_pipeline = [dict(t, num_frames=num_frames) if t['type'] == 'LoadUAVMultiFrameImages' else t
                 for t in _base_.test_pipeline]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
val_dataloader = dict(dataset=dict(pipeline=test_pipeline))
test_dataloader = dict(dataset=dict(pipeline=test_pipeline))

_table_row = dict(method='CenterFusion-tiny', modality='Img+Rad', backbone='R-50')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
