# RaCFormer baseline (image + radar, CVPR 2025; shared/reference/baselines.md section 4) at
# the CPU size of srcf-uav-cpu_* (ResNet-18 GroupNorm, 128 channels, 192x512, 4 frames, 3
# layers, the same schedule, optimiser, bf16 wrapper and test-time circle NMS). One camera,
# static platform, TI radar (x, y, z, rcs, v_r):
# - polar queries on rays from the camera centre across its FOV (RaCFormer: 360 degrees
#   around the ego car), polar refinement; 12 rays x 5 rings = 60 queries, SRCF-UAV-cpu's
#   count (the step then costs about as much);
# - ray-distributed sampling: 4 groups x 2 points x 3 ray points per image (RaCFormer 4 x 4
#   x 3), BEV sampling 4 heads x 2 points x 3 ray points (RaCFormer 4 x 4 x 5); the ray
#   radius shrinks over the layers as RaCFormer's 0.08 .. 0.03 of its range (here of 40 m);
# - radar-aware LSS BEV on the stride-16 level: 32 depth bins (RaCFormer 96) over 1..45 m,
#   the radar depth / rcs one-hot painted at each point's projected cell;
# - radar pillar BEV (1.0 m pillars, PFN 32, convs 32-32-64; RaCFormer 0.8 m, 64-64-256);
#   both BEVs 72 x 36 cells over the range at 1.0 m, 64 channels;
# - loss as SRCF-UAV's + the LSS depth loss at the GT drone centres (no LiDAR here).
# - RaCFormer's ConvGRU over the radar BEVs of the 4 sweeps stacked in each sample (the
#   points carry dt: radar_use_dim 6), its ThetaL1 matching cost and query denoising (10
#   groups).
_base_ = ['../srcf_uav/srcf-uav-cpu_r18_4f_192x512_1e_uav.py']

embed_dims = 128
num_levels = 3
point_cloud_range = {{_base_.point_cloud_range}}
num_layers = 3
bev_channels = 64
bev_cell = 1.0
max_distance = 50.0                 # m, the polar distance normalisation (> ring range)
ray_range = 40.0                    # RaCFormer's r = [0.08 .. 0.03] x its 65 m range
ray_radius = [0.08 * ray_range, 0.055 * ray_range, 0.03 * ray_range]

model = dict(
    radar_encoder=dict(
        _delete_=True, type='RadarPillarBEVEncoder', in_channels=6,
        pc_range=point_cloud_range, pillar_size=(bev_cell, bev_cell),
        max_points_per_pillar=10, max_pillars=2000, pfn_channels=(32,),
        bev_channels=(32, 32, bev_channels), input_offsets=(0.0, 0.0),
        input_scales=(20.0, 5.0), pfn_norm_cfg=dict(type='GN', num_groups=8),
        norm_cfg=dict(type='GN', num_groups=8),
        # RaCFormer's ConvGRU over the 4 sweeps stacked per sample (20 Hz radar)
        num_sweeps=4, sweep_period=0.05,
        temporal=dict(type='RadarConvGRU', channels=bev_channels)),
    pts_bbox_head=dict(
        type='RaCFormerHead',
        query_init=dict(
            _delete_=True, type='PolarQueryInit', num_rays=12, num_rings=5,
            ring_range=(3.0, 35.0),     # the envelope: <= 35 m horizontal
            height={{_base_.uniform_height}}, max_distance=max_distance,
            size_prior={{_base_.size_prior}}, embed_dims=embed_dims,
            pc_range=point_cloud_range, learn_polar=True),
        view_transform=dict(
            type='LSSViewTransform', in_channels=embed_dims, bev_channels=bev_channels,
            num_depth_bins=32, depth_range=(1.0, 45.0), pc_range=point_cloud_range,
            bev_cell=(bev_cell, bev_cell), level=1,    # FPN level 1 = stride 16
            mid_channels=64, radar_channels=16, num_rcs_bins=16, rcs_range=(-20.0, 20.0),
            norm_cfg=dict(type='GN', num_groups=8)),
        loss_depth=dict(type='mmdet.CrossEntropyLoss', use_sigmoid=False, loss_weight=2.0),
        # RaCFormer's query denoising, 10 groups; the noise is ours (m / log size: a drone
        # is ~0.4 m, a box-relative noise would be centimetres)
        denoising=dict(num_groups=10, centre_noise=1.0, size_noise=0.2),
        test_cfg=dict(ray_refine=None),   # the base's: no proposal heatmap here
        decoder=dict(
            _delete_=True, type='RaCFormerDecoder', num_layers=num_layers,
            ray_radius=ray_radius, pc_range=point_cloud_range, share_weights=True,
            layer_cfg=dict(
                type='RaCFormerDecoderLayer', embed_dims=embed_dims, num_classes=1,
                num_images={{_base_.num_images}}, num_heads=4, dropout=0.1,
                num_groups=4, num_points=2, num_ray_points=3, num_levels=num_levels,
                out_points=32, ffn_hidden=256, ffn_drop=0.1,
                bev_channels=bev_channels, bev_heads=4, bev_points=2, bev_ray_points=3,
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
train_pipeline = [dict(t, use_dim=radar_use_dim) if t['type'] == 'LoadUAVRadarPoints' else t
                  for t in _base_.train_pipeline]
test_pipeline = [dict(t, use_dim=radar_use_dim) if t['type'] == 'LoadUAVRadarPoints' else t
                 for t in _base_.test_pipeline]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
val_dataloader = dict(dataset=dict(pipeline=test_pipeline))
test_dataloader = dict(dataset=dict(pipeline=test_pipeline))

_table_row = dict(method='RaCFormer-cpu', modality='Img+Rad', backbone='R-18')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
