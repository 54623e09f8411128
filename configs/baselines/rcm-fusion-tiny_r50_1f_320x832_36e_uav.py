# RCM-Fusion-tiny image + radar baseline (paper Table I; ICRA 2024,
# shared/reference/baselines.md section 3, mjseong0414/RCM-Fusion rcm-fusion_r50.py) on the
# bevformer-tiny_* BEV (72 x 36 at 1 m over our range), decoder (6 layers, 900 queries),
# data and schedule. As RCM-Fusion r50: ResNet-50 C2..C5 through a 4-level FPN (256 ch), the
# SCA on the 4 levels, 2 encoder layers (RadarGuidedBEVAttention: TSA 8 heads x 4 points
# with value [radar BEV, BEV query]; SCA 8 heads; RadarCameraGating, Conv1d k = 7, BN1d
# radar adaptation; FFN 512), one image frame, InstanceLevelFusion on the top 300 boxes
# (16 points, 7 grid copies, radii 1.6 / 3.2 m with 16 neighbours, 32 / 256 channels,
# polar margins <= 5 m / <= 0.05 rad), its L1 0.25 on the refined boxes.
# Changed for one camera / our radar: radar pillars over our range (0.5 m, PFN 32 on x, y,
# z, rcs, v_r, 3 dense 3x3 convs 64-128-256 instead of the spconv PillarRes18 + BEV
# backbone; the 144 x 72 map bilinearly resized to the 72 x 36 BEV), 8 z anchors with 2 SCA
# points each (bevformer-tiny_*'s; RCM 4 x 2 over its 8 m), the refinement's image term
# from FPN level 0 (stride 4) of the one camera. Losses, matching, decoding: SRCF-UAV's.
_base_ = ['./bevformer-tiny_r50_3f_320x832_36e_uav.py']

embed_dims = 256
num_levels = 4
num_frames = 1
point_cloud_range = {{_base_.point_cloud_range}}
radar_in_channels = {{_base_.radar_in_channels}}

model = dict(
    img_backbone=dict(out_indices=(0, 1, 2, 3)),
    img_neck=dict(in_channels=[256, 512, 1024, 2048], out_channels=embed_dims,
                  num_outs=num_levels),
    radar_encoder=dict(
        _delete_=True, type='RadarPillarBEVEncoder', in_channels=radar_in_channels,
        pc_range=point_cloud_range, pillar_size=(0.5, 0.5), max_points_per_pillar=10,
        max_pillars=4000, pfn_channels=(32, ), bev_channels=(64, 128, embed_dims),
        input_offsets=(0.0, 0.0), input_scales=(20.0, 5.0),
        pfn_norm_cfg=dict(type='BN1d', eps=1e-3, momentum=0.01),
        norm_cfg=dict(type='BN2d', eps=1e-3, momentum=0.01)),
    pts_bbox_head=dict(
        type='RCMFusionHead',
        num_frames=num_frames,
        radar_channels=embed_dims,
        encoder=dict(
            type='RCMFusionEncoder', num_layers=2, num_levels=num_levels,
            layer_cfg=dict(gating_kernel=7, radar_norm_cfg=dict(type='BN1d'))),
        num_refine=300,
        refine_img_level=0,
        refine=dict(
            type='InstanceLevelFusion', pc_range=point_cloud_range, embed_dims=embed_dims,
            img_channels=embed_dims, num_points=16, grid_size=7, grid_velocity_scale=0.5,
            grid_step_range=(1.0, 5.0), margin_ratio=1.05, max_range_margin=5.0,
            max_azimuth_margin=0.05, point_channels=32, radii=(1.6, 3.2), num_neighbours=16,
            sa_channels=32, fuse_channels=256, rcs_scale=20.0, vr_scale=5.0),
        loss_refine=dict(type='mmdet.L1Loss', loss_weight=0.25)))

# one frame (the dataset config loads 4): the base's pipelines with this loader
train_pipeline = [dict(t, num_frames=num_frames) if t['type'] == 'LoadUAVMultiFrameImages' else t
                  for t in _base_.train_pipeline]
test_pipeline = [dict(t, num_frames=num_frames) if t['type'] == 'LoadUAVMultiFrameImages' else t
                 for t in _base_.test_pipeline]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
val_dataloader = dict(dataset=dict(pipeline=test_pipeline))
test_dataloader = dict(dataset=dict(pipeline=test_pipeline))

_table_row = dict(method='RCM-Fusion-tiny', modality='Img+Rad', backbone='R-50')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
