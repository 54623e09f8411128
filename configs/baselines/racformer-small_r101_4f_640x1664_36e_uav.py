# RaCFormer-small baseline (image + radar, paper Table I): SRCF-UAV-small's ResNet-101 and
# 640x1664 input (its pipelines and schedule), with the RaCFormer head of
# racformer-tiny_r50_4f_320x832_36e_uav.py repeated below (configs inherit from one
# srcf-uav config each, as the sparsebev-* baselines do; see that file for what differs
# from the published RaCFormer and why). At 640x1664 the stride-16 LSS level has 40 x 104
# cells.
_base_ = ['../srcf_uav/srcf-uav-small_r101_4f_640x1664_36e_uav.py']

point_cloud_range = {{_base_.point_cloud_range}}
embed_dims = 256
bev_channels = 256
bev_cell = 0.5
num_layers = 6
max_distance = 50.0                 # m, the polar distance normalisation (> ring range)
ray_range = 40.0                    # RaCFormer's r = [0.08 .. 0.03] x its 65 m range
ray_radius = [round((0.08 - 0.01 * i) * ray_range, 3) for i in range(num_layers)]

model = dict(
    radar_encoder=dict(
        _delete_=True, type='RadarPillarBEVEncoder', in_channels=6,
        pc_range=point_cloud_range, pillar_size=(bev_cell, bev_cell),
        max_points_per_pillar=10, max_pillars=4000, pfn_channels=(64,),
        bev_channels=(64, 64, bev_channels), input_offsets=(0.0, 0.0),
        input_scales=(20.0, 5.0), pfn_norm_cfg=dict(type='GN', num_groups=8),
        norm_cfg=dict(type='GN', num_groups=32),
        # RaCFormer's ConvGRU over the 4 sweeps stacked per sample (20 Hz radar)
        num_sweeps=4, sweep_period=0.05,
        temporal=dict(type='RadarConvGRU', channels=bev_channels)),
    pts_bbox_head=dict(
        type='RaCFormerHead',
        query_init=dict(
            _delete_=True, type='PolarQueryInit', num_rays=150, num_rings=6,
            ring_range=(3.0, 35.0), height={{_base_.uniform_height}},
            max_distance=max_distance, size_prior={{_base_.size_prior}},
            embed_dims=embed_dims, pc_range=point_cloud_range, learn_polar=True),
        view_transform=dict(
            type='LSSViewTransform', in_channels=embed_dims, bev_channels=bev_channels,
            num_depth_bins=96, depth_range=(1.0, 45.0), pc_range=point_cloud_range,
            bev_cell=(bev_cell, bev_cell), level=2,    # FPN level 2 = stride 16
            mid_channels=256, radar_channels=32, num_rcs_bins=64, rcs_range=(-20.0, 20.0),
            norm_cfg=dict(type='GN', num_groups=32)),
        loss_depth=dict(type='mmdet.CrossEntropyLoss', use_sigmoid=False, loss_weight=2.0),
        # RaCFormer's query denoising, 10 groups; the noise is ours (m / log size: a drone
        # is ~0.4 m, a box-relative noise would be centimetres)
        denoising=dict(num_groups=10, centre_noise=1.0, size_noise=0.2),
        decoder=dict(
            _delete_=True, type='RaCFormerDecoder', num_layers=num_layers,
            ray_radius=ray_radius, pc_range=point_cloud_range, share_weights=True,
            layer_cfg=dict(
                type='RaCFormerDecoderLayer', embed_dims=embed_dims, num_classes=1,
                num_images={{_base_.num_images}}, num_heads=8, dropout=0.1,
                num_groups=4, num_points=4, num_ray_points=3, num_levels=4,
                out_points=128, ffn_hidden=512, ffn_drop=0.1,
                bev_channels=bev_channels, bev_heads=4, bev_points=4, bev_ray_points=5,
                bev_offset_range=2.0, polar_refine=True, max_distance=max_distance,
                radar_attn=None, fusion=None, velocity_time_norm=True)),
        train_cfg=dict(
            assigner=dict(
                _delete_=True, type='PolarHungarianAssigner3D',
                cls_cost=dict(type='mmdet.FocalLossCost', weight=2.0),
                reg_cost_weight=0.25, theta_cost_weight=3.0, pc_range=point_cloud_range,
                origin=(0.0, 0.0)))))   # the camera sits at the platform origin

# The radar points with their sweep time dt (radar_use_dim 6: x, y, z, rcs, v_r, dt): the
# pillar net's t channel and the split into the stacked sweeps for the ConvGRU. The
# pipelines are the base config's with use_dim 6.
radar_use_dim = 6
train_pipeline = [
    dict(type='LoadUAVMultiFrameImages', num_frames={{_base_.num_frames}},
         undistort='deferred', to_float32=False, color_type='color', pad_missing=None,
         backend_args=None),
    dict(type='LoadUAVRadarPoints', use_dim=radar_use_dim, backend_args=None),
    dict(type='LoadAnnotations3D', with_bbox_3d=True, with_label_3d=True, with_bbox=True,
         with_label=True, with_bbox_depth=True),
    {{_base_.img_aug_train}},
    dict(type='Pack3DDetInputs',
         keys=['img', 'points', 'gt_bboxes_3d', 'gt_labels_3d', 'gt_bboxes',
               'gt_bboxes_labels', 'centers_2d', 'depths'],
         meta_keys={{_base_.meta_keys}}),
]
test_pipeline = [
    dict(type='LoadUAVMultiFrameImages', num_frames={{_base_.num_frames}},
         undistort='deferred', to_float32=False, color_type='color', pad_missing=None,
         backend_args=None),
    dict(type='LoadUAVRadarPoints', use_dim=radar_use_dim, backend_args=None),
    {{_base_.img_aug_test}},
    dict(type='Pack3DDetInputs', keys=['img', 'points'], meta_keys={{_base_.meta_keys}}),
]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
val_dataloader = dict(dataset=dict(pipeline=test_pipeline))
test_dataloader = dict(dataset=dict(pipeline=test_pipeline))

_table_row = dict(method='RaCFormer-small', modality='Img+Rad', backbone='R-101')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
