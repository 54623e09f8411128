# RCM-Fusion-small image + radar baseline (paper Table I): rcm-fusion-tiny_*'s modules on
# the bevformer-small_* BEV (212 x 106 at 0.34 m, BEVFormer-small's cell count; RCM r101:
# 200 x 200), decoder (6 layers, 900 queries), backbone and input (ResNet-101, 640x1664),
# here through RCM's 4-level FPN (C2..C5, 256 ch). Radar pillars of one BEV cell (0.34 m:
# no resize), PFN 32, dense 3x3 convs 64-128-256 (RCM: spconv). Refinement, gating,
# one frame, losses as rcm-fusion-tiny_*.
_base_ = ['./bevformer-small_r101_3f_640x1664_36e_uav.py']

embed_dims = 256
num_levels = 4
num_frames = 1
point_cloud_range = {{_base_.point_cloud_range}}
radar_in_channels = {{_base_.radar_in_channels}}
pillar_size = (72.0 / 212, 36.0 / 106)      # one BEV cell of the 72 x 36 m range

model = dict(
    img_backbone=dict(out_indices=(0, 1, 2, 3)),
    img_neck=dict(in_channels=[256, 512, 1024, 2048], out_channels=embed_dims,
                  num_outs=num_levels),
    radar_encoder=dict(
        _delete_=True, type='RadarPillarBEVEncoder', in_channels=radar_in_channels,
        pc_range=point_cloud_range, pillar_size=pillar_size, max_points_per_pillar=10,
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

# one frame (the dataset config loads 4): the loaders below, the rest as the base's
train_pipeline = [
    dict(type='LoadUAVMultiFrameImages', num_frames=num_frames, undistort='deferred',
         to_float32=False, color_type='color', pad_missing=None, backend_args=None),
    dict(type='LoadUAVRadarPoints', use_dim={{_base_.radar_use_dim}}, backend_args=None),
    dict(type='LoadAnnotations3D', with_bbox_3d=True, with_label_3d=True, with_bbox=True,
         with_label=True, with_bbox_depth=True),
    {{_base_.img_aug_train}},
    dict(type='Pack3DDetInputs',
         keys=['img', 'points', 'gt_bboxes_3d', 'gt_labels_3d', 'gt_bboxes',
               'gt_bboxes_labels', 'centers_2d', 'depths'],
         meta_keys={{_base_.meta_keys}}),
]
test_pipeline = [
    dict(type='LoadUAVMultiFrameImages', num_frames=num_frames, undistort='deferred',
         to_float32=False, color_type='color', pad_missing=None, backend_args=None),
    dict(type='LoadUAVRadarPoints', use_dim={{_base_.radar_use_dim}}, backend_args=None),
    {{_base_.img_aug_test}},
    dict(type='Pack3DDetInputs', keys=['img', 'points'], meta_keys={{_base_.meta_keys}}),
]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
val_dataloader = dict(dataset=dict(pipeline=test_pipeline))
test_dataloader = dict(dataset=dict(pipeline=test_pipeline))

_table_row = dict(method='RCM-Fusion-small', modality='Img+Rad', backbone='R-101')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
