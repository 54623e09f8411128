# RaCFormer-tiny baseline (image + radar, paper Table I; shared/reference/baselines.md
# section 4): SRCF-UAV-tiny's ResNet-50 + FPN (4 levels, 256 ch), 320x832, 4 frames and
# schedule, with RaCFormer's head for one camera, a static platform and the TI radar:
# - 900 = 150 rays x 6 rings polar queries (RaCFormer's count) on rays from the camera
#   centre across its FOV (RaCFormer: 360 degrees around the ego car; keeping the 900
#   queries makes the rays ~4x denser in angle than the original's 2.4 deg, where scaling
#   the count to a ~90 deg FOV would leave 228, fewer than SRCF-UAV's 600), rings over
#   3..35 m (the envelope; RaCFormer 9.3..55.7 m of 65), polar refinement, 6 layers
#   sharing one layer's weights;
# - image sampling 4 groups x 4 points x 3 ray points, BEV sampling 4 heads x 4 points x 5
#   ray points, ray radius 0.08 .. 0.03 x 40 m over the layers (RaCFormer x 65 m);
# - radar-aware LSS on the stride-16 level, 96 LID depth bins over 1..45 m, depth / rcs
#   one-hot (64 bins) painted at each radar point's projected cell (RaCFormer: the whole
#   column); radar pillar BEV with mmdet3d's PillarFeatureNet (64) + 3 convs (64, 64, 256);
#   both BEVs 0.5 m cells over the range (144 x 72; RaCFormer 0.8 m, 128 x 128: a drone is
#   ~0.4 m);
# - losses: SRCF-UAV's (focal 2.0 + L1 0.25, code weights [2, 2, 1, ...]) with RaCFormer's
#   ThetaL1 3.0 matching cost, + the LSS depth loss 2.0 at the GT drone centres (RaCFormer
#   supervises the depth with LiDAR, which the platform does not have).
# - RaCFormer's ConvGRU over the radar BEVs of the 4 sweeps stacked in each sample (its
#   radar has sweeps per image frame; ours only per key sample).
# - query denoising (10 groups) as RaCFormer's.
_base_ = ['../srcf_uav/srcf-uav-tiny_r50_4f_320x832_36e_uav.py']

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
train_pipeline = [dict(t, use_dim=radar_use_dim) if t['type'] == 'LoadUAVRadarPoints' else t
                  for t in _base_.train_pipeline]
test_pipeline = [dict(t, use_dim=radar_use_dim) if t['type'] == 'LoadUAVRadarPoints' else t
                 for t in _base_.test_pipeline]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
val_dataloader = dict(dataset=dict(pipeline=test_pipeline))
test_dataloader = dict(dataset=dict(pipeline=test_pipeline))

_table_row = dict(method='RaCFormer-tiny', modality='Img+Rad', backbone='R-50')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
