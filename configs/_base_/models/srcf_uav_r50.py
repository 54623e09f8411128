# SRCF-UAV-tiny model (paper III, V-C): ResNet-50 + FPN shared over the 4 frames, radar MLP
# encoder, radar + 2D-proposal + uniform query initialisation, L = 5 decoder layers with
# scale-adaptive self-attention, radar self-attention, spatial-temporal sampling,
# distance-velocity-aware fusion (K = 32, alpha = beta = 0.5), adaptive mixing, FFN.
# Loss / matching / decoding as SparseBEV (shared/reference/sparsebev.md).

# Platform frame (x east, y north = camera boresight, z up): the paper's envelope is
# <= 35 m horizontal and <= 15 m vertical, ground at z = -1.5 (simulator).
point_cloud_range = [-36.0, 0.0, -2.0, 36.0, 36.0, 16.0]
num_classes = 1
embed_dims = 256
num_levels = 4
num_decoder_layers = 5
num_radar_points_k = 32       # K nearest radar points of the DVA fusion
dva_alpha = 0.5
dva_beta = 0.5
num_images = 4               # 4 frames x 1 camera, key first
num_sampling_points = 4       # per group and frame, as SparseBEV (4 groups x 4 points)
mixing_out_points = 32        # AdaptiveMixing Pout (SparseBEV: 128)
mixing_generator_dims = 64    # low-rank mixing generators (SparseBEV: None, full rank)
radar_in_channels = 5         # x, y, z, rcs, v_r (the dataset's radar_use_dim)

# Query initialisation: Q = uniform + radar + proposals x depths (fixed). The radar and
# proposal queries start where drones are, so SRCF-UAV needs fewer queries than SparseBEV's
# uniform 900 (paper III-B: fewer refinement steps and less cost); every ablation row keeps
# Q = num_queries, filling the sources it drops with uniform queries.
num_queries = 600
num_radar = 100
num_proposals = 10
num_proposal_depths = 10
num_proposal = num_proposals * num_proposal_depths
num_uniform = num_queries - num_radar - num_proposal
num_uniform_wo_radar = num_queries - num_proposal
num_uniform_wo_proposal = num_queries - num_radar
uniform_height = 4.0          # m, centre z of the uniform queries (mid-envelope)
size_prior = (0.4, 0.4, 0.15)  # (w, l, h) m: small multirotor
# Radar queries from movers only: |v_r| above one Doppler bin of the v2 radar (0.43 m/s;
# the out-of-box demo's static clutter removal already drops the zero bin, swaying
# vegetation fills the first) up to v_max, the unambiguous Doppler velocity
# lambda / (4 Tc N_tx) = 4.96 mm / (4 x 60 us x 3) = 6.89 m/s (sensors.md, calc): a drone
# faster than that is measured wrapped into [-v_max, v_max), which DVA's velocity term
# compares modulo 2 v_max. Ranked by SNR, not rcs (which favours large structures).
radar_v_max = 6.89
radar_velocity_range = (0.5, radar_v_max)
radar_rank = 'snr'

model = dict(
    type='SRCFUAV',
    # data_preprocessor: set by the leaf configs from the dataset config's
    # `img_data_preprocessor` (Det3DDataPreprocessor, ImageNet mean / std, BGR -> RGB).
    stop_prev_grad=True,
    num_cams=1,
    # ImageNet weights: `--cfg-options model.backbone_checkpoint=/path/resnet50.pth` (a local
    # file; nothing is downloaded). Without one the backbone trains from scratch with every
    # stage and BatchNorm trainable (the paper's frozen stem and frozen BN statistics
    # assume ImageNet weights: on random weights they would freeze noise).
    backbone_checkpoint=None,
    scratch_backbone=dict(frozen_stages=-1, norm_eval=False),
    # outside training, keep the FPN levels of the last 2 x 4 frames: consecutive test
    # samples of a recording share history frames (FrameFeatureCache; 0 = off)
    frame_cache_size=8,
    img_backbone=dict(
        type='mmdet.ResNet', depth=50, num_stages=4, out_indices=(0, 1, 2, 3),
        frozen_stages=1, norm_cfg=dict(type='BN', requires_grad=True), norm_eval=True,
        style='pytorch', with_cp=False,
        init_cfg=None),   # set from model.backbone_checkpoint at build time
    img_neck=dict(
        type='mmdet.FPN', in_channels=[256, 512, 1024, 2048], out_channels=embed_dims,
        num_outs=num_levels),
    radar_encoder=dict(
        type='RadarMLPEncoder', in_channels=radar_in_channels, embed_dims=embed_dims,
        hidden_dims=[64, 128], norm_cfg=dict(type='LN'), pc_range=point_cloud_range,
        # rcs (dBsm), v_r (m/s)
        input_offsets=[0.0, 0.0], input_scales=[20.0, 5.0]),
    pts_bbox_head=dict(
        type='SRCFUAVHead',
        num_classes=num_classes,
        pc_range=point_cloud_range,
        query_init=dict(
            type='RadarImageQueryInit',
            num_uniform=num_uniform, num_radar=num_radar,
            num_proposal=num_proposal,
            proposal_depths=dict(depth_min=3.0, depth_max=40.0,
                                 num_depths=num_proposal_depths),
            proposal_mode='3d', uniform_height=uniform_height,
            radar_velocity_range=radar_velocity_range, radar_rank=radar_rank,
            size_prior=size_prior,
            embed_dims=embed_dims, pc_range=point_cloud_range,
            proposal_head=dict(
                type='UAVProposalHead', level=0, num_proposals=num_proposals,
                head=dict(type='mmdet.CenterNetHead', in_channels=embed_dims,
                          feat_channels=64, num_classes=num_classes,
                          loss_center_heatmap=dict(type='mmdet.GaussianFocalLoss',
                                                   loss_weight=1.0),
                          loss_wh=dict(type='mmdet.L1Loss', loss_weight=0.1),
                          loss_offset=dict(type='mmdet.L1Loss', loss_weight=1.0)))),
        decoder=dict(
            type='SRCFUAVDecoder',
            num_layers=num_decoder_layers,
            pc_range=point_cloud_range,
            share_weights=True,                  # SparseBEV: one layer applied L times
            layer_cfg=dict(
                type='SRCFUAVDecoderLayer',
                embed_dims=embed_dims, num_classes=num_classes,
                num_images=num_images,          # V = frames x cameras
                num_heads=8, dropout=0.1,
                num_groups=4, num_points=num_sampling_points, num_levels=num_levels,
                # the leaner decoder: SparseBEV's mixing (Pout = 128, full-rank
                # generators, Pin = 32) was 18.4 M MAC per query, ~90 % of the decoder;
                # Pin = 16, Pout = 32 and rank-64 generators are 3.7 M
                # (AdaptiveMixing.flops_per_query)
                out_points=mixing_out_points, generator_dims=mixing_generator_dims,
                ffn_hidden=512, ffn_drop=0.1,
                radar_attn=dict(type='RadarSelfAttention', embed_dims=embed_dims,
                                num_heads=8, dropout=0.1, pc_range=point_cloud_range),
                fusion=dict(type='DVAFusion', embed_dims=embed_dims, num_heads=8,
                            num_points=num_radar_points_k, alpha=dva_alpha,
                            beta=dva_beta, wrap_vmax=radar_v_max, dropout=0.1),
                velocity_time_norm=True)),
        loss_cls=dict(type='mmdet.FocalLoss', use_sigmoid=True, gamma=2.0, alpha=0.25,
                      loss_weight=2.0),
        loss_bbox=dict(type='mmdet.L1Loss', loss_weight=0.25),
        # query-space order: cx, cy, cz, log w, log l, log h, sin, cos, vx, vy
        code_weights=[2.0, 2.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0],
        metric_centre=True,
        bbox_coder=dict(type='NMSFreeBBoxCoder', pc_range=point_cloud_range,
                        num_classes=num_classes),
        train_cfg=dict(
            assigner=dict(type='UAVHungarianAssigner3D',
                          cls_cost=dict(type='mmdet.FocalLossCost', weight=2.0),
                          reg_cost_weight=0.25)),
        test_cfg=dict(max_num=300, score_threshold=0.05)))
