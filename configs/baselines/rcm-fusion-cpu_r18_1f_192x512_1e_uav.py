# RCM-Fusion image + radar baseline (ICRA 2024; shared/reference/baselines.md section 3) at
# the CPU size of srcf-uav-cpu_*: bevformer-cpu_* (ResNet-18 GroupNorm, the same 3 FPN
# levels of 128 ch, 192x512, BEV 36 x 18 at 2 m, 3 decoder layers, 90 queries, 4 heads,
# FFN 256, the same schedule, optimiser, bf16 wrapper and 2 m circle NMS) plus RCM's two
# stages. What differs from bevformer-cpu_* and why:
# - one image frame (RCM has no temporal history): num_frames = 1 in the loaders and head;
# - 2 encoder layers as RCM, each RadarGuidedBEVAttention (TSA with value [radar BEV, BEV
#   query]) -> SCA -> RadarCameraGating (Conv1d k = 7) -> FFN;
# - radar BEV: RadarPillarBEVEncoder (RaCFormer's; PFN 32 on x, y, z, rcs, v_r, 1 m
#   pillars, 3 dense 3x3 convs 32-64-128 instead of RCM's spconv PillarRes18 + BEV
#   backbone), bilinearly resized to the 36 x 18 BEV (RCM: 0.064 m pillars, stride 8);
# - InstanceLevelFusion on the top 30 of the 90 queries (RCM: 300 of 900), 16 points per box
#   and 7 grid copies each, radii 1.6 / 3.2 m with 16 neighbours (all as RCM), 32 / 128
#   channels (RCM 32 / 256), image features of FPN level 0 (stride 8); its L1 0.25.
# A training step (fp32, batch 2, 1 thread) costs 0.84 s, SRCF-UAV-cpu's 1.03 s, bevformer-cpu's
# 1.13 s (one frame: no history BEVs); a 54 x 27 BEV would cost 1.26 s.
_base_ = ['./bevformer-cpu_r18_3f_192x512_1e_uav.py']

embed_dims = 128
num_frames = 1
point_cloud_range = {{_base_.point_cloud_range}}
radar_in_channels = {{_base_.radar_in_channels}}

model = dict(
    radar_encoder=dict(
        _delete_=True, type='RadarPillarBEVEncoder', in_channels=radar_in_channels,
        pc_range=point_cloud_range, pillar_size=(1.0, 1.0), max_points_per_pillar=10,
        max_pillars=2000, pfn_channels=(32, ), bev_channels=(32, 64, embed_dims),
        input_offsets=(0.0, 0.0), input_scales=(20.0, 5.0),
        pfn_norm_cfg=dict(type='GN', num_groups=8), norm_cfg=dict(type='GN', num_groups=8)),
    pts_bbox_head=dict(
        type='RCMFusionHead',
        num_frames=num_frames,
        radar_channels=embed_dims,
        encoder=dict(
            type='RCMFusionEncoder', num_layers=2,
            layer_cfg=dict(gating_kernel=7, radar_norm_cfg=dict(type='GN', num_groups=8))),
        num_refine=30,
        refine_img_level=0,
        refine=dict(
            type='InstanceLevelFusion', pc_range=point_cloud_range, embed_dims=embed_dims,
            img_channels=embed_dims, num_points=16, grid_size=7, grid_velocity_scale=0.5,
            grid_step_range=(1.0, 5.0), margin_ratio=1.05, max_range_margin=5.0,
            max_azimuth_margin=0.05, point_channels=32, radii=(1.6, 3.2), num_neighbours=16,
            sa_channels=32, fuse_channels=embed_dims, rcs_scale=20.0, vr_scale=5.0),
        loss_refine=dict(type='mmdet.L1Loss', loss_weight=0.25)))

# one frame (the dataset config loads 4): the base's pipelines with this loader
train_pipeline = [dict(t, num_frames=num_frames) if t['type'] == 'LoadUAVMultiFrameImages' else t
                  for t in _base_.train_pipeline]
test_pipeline = [dict(t, num_frames=num_frames) if t['type'] == 'LoadUAVMultiFrameImages' else t
                 for t in _base_.test_pipeline]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
val_dataloader = dict(dataset=dict(pipeline=test_pipeline))
test_dataloader = dict(dataset=dict(pipeline=test_pipeline))

_table_row = dict(method='RCM-Fusion-cpu', modality='Img+Rad', backbone='R-18')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
