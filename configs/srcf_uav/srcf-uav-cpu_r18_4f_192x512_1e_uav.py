# SRCF-UAV sized for CPU development (2 cores, the small simulated dataset, ~650-750 train
# samples): ResNet-18 (GroupNorm) + a 128-channel FPN on 3 levels, 192x512 input, 4 frames,
# 60 queries, 3 decoder layers, batch 2, 1 epoch (the main job's budget), bf16 autocast;
# history frames without gradients. Not a paper configuration; see srcf-uav-tiny_* for that.
# Queries: 40 uniform + 10 radar + 1 proposal x 10 depths (on benchmark v1's val split 120
# queries gave 0.98 % mAP, 60 gave 5.07 %, 40 gave 3.24 %).
# The recipe, measured step by step on benchmark v2's val split (main job data, seed 0,
# `work_dirs/exp/run.sh`: `mim train` then `mim test` on uav_infos_val.pkl):
#   BatchNorm, lr 2e-4, fp32, no NMS (the previous config)           1.47 % mAP
#   GroupNorm + lr 1e-3 + bf16 (measured together; 1.3 -> 1.0 s/it)  2.71 %
#   + circle NMS 2 m at test (duplicates had capped the precision)  25.41 %
#   + one-to-many matching k = 4 (not kept)                         23.50 %
#   + radar queries from movers only (0.5 m/s < |v_r| < v_max), ranked
#     by SNR instead of rcs, Doppler wrapped in DVA (the base model)   36.76 %
# then on the benchmark v2 data with the drone-median clock fallback (723 training samples,
# `tools/run_tables.py --split val`, seed 0, the whole-frame test):
#   the recipe above                                                25.15 %
#   + query denoising, 10 groups (as SparseBEV / RaCFormer)          30.56 %
#   + test-time ray refinement (HeatmapRayRefiner, window 2), the
#     same checkpoint (seed 1: 44.52 -> 48.31; window 1 / 3: 34.18 /
#     34.22, score_thr 0.2: 33.89; max_shift 1 / 2 m: 32.21 / 35.35)   35.38 %
#   test split, seeds 0-2, the same checkpoints: 35.13 +- 5.14 -> 40.45 +- 5.33 % mAP
#   (+5.31 +- 0.32 paired), ATE 0.74 -> 0.52 m, AHE 0.42 -> 0.33 m
# (one seed each; tools/run_tables.py gives the spread.) Then, not kept (val, seeds 0 / 1):
#   lr 1e-3 (kept) / 2e-3 / 3e-3: 30.56, 44.52 / 45.37, 31.70 / 34.51 % mAP, i.e. five runs
#   of nearly one recipe span 30.6-45.4 % (std 7.1): no lr effect can be told from that
#   EMA of the weights (mmengine EMAHook, momentum 0.02 from iteration 100), the same
#   run's raw weights against its EMA: 30.56 -> 30.93 (lr 1e-3), 45.37 -> 44.86 (2e-3)
#   RadarImageQueryInit(radar_objectness=..., radar_rank='learned'): 28.63 / 28.49
_base_ = ['./srcf-uav-tiny_r50_4f_320x832_36e_uav.py']

embed_dims = 128
num_levels = 3
num_heads = 4
point_cloud_range = {{_base_.point_cloud_range}}
# Q = 60 queries; the ablation rows (configs/ablations/srcf-uav-cpu-*) keep Q and give a
# dropped source's share to uniform. These are parse-time values: from the command line
# set model.pts_bbox_head.query_init.num_uniform / num_radar / num_proposal instead.
num_queries = 60
num_radar = 10
num_proposals = 1
num_proposal_depths = 10
num_proposal = num_proposals * num_proposal_depths
num_uniform = num_queries - num_radar - num_proposal
num_uniform_wo_radar = num_queries - num_proposal
num_uniform_wo_proposal = num_queries - num_radar

# GroupNorm in the backbone: the same normalisation for the key frame (trained) and the
# history frames (no_grad, eval mode) and at test time, where BatchNorm used batch
# statistics of 2 key images in training and lagging running statistics for the history
# and at test. A local checkpoint: --cfg-options model.backbone_checkpoint=PATH (a
# BatchNorm ResNet-18's also needs model.img_backbone.norm_cfg.type=BN).
model = dict(
    stop_prev_grad=True,
    img_backbone=dict(
        depth=18, out_indices=(1, 2, 3),
        norm_cfg=dict(type='GN', num_groups=32, requires_grad=True)),
    img_neck=dict(in_channels=[128, 256, 512], out_channels=embed_dims,
                  num_outs=num_levels),
    radar_encoder=dict(embed_dims=embed_dims, hidden_dims=[32, 64]),
    pts_bbox_head=dict(
        query_init=dict(
            num_uniform=num_uniform, num_radar=num_radar, num_proposal=num_proposal,
            proposal_depths=dict(depth_min=3.0, depth_max=40.0,
                                 num_depths=num_proposal_depths),
            embed_dims=embed_dims,
            proposal_head=dict(num_proposals=num_proposals,
                               head=dict(in_channels=embed_dims, feat_channels=32))),
        decoder=dict(
            num_layers=3,
            layer_cfg=dict(
                embed_dims=embed_dims, num_heads=num_heads, num_levels=num_levels,
                num_groups=4, num_points=4, out_points=32, ffn_hidden=256,
                # full-rank mixing generators: at C = 128, Q = 60 the mixing is ~2 % of
                # the R18 encoder's MACs, nothing to gain from the low rank here
                generator_dims=None,
                radar_attn=dict(embed_dims=embed_dims, num_heads=num_heads),
                fusion=dict(embed_dims=embed_dims, num_heads=num_heads))),
        # query denoising (QueryDenoising): 10 noisy copies of every GT box (centre +-1 m
        # per axis, log size +-0.2) trained on their GT beside the matching queries;
        # SparseBEV's and RaCFormer's extra, here +5.4 points of val mAP (above)
        denoising=dict(num_groups=10, centre_noise=1.0, size_noise=0.2),
        # CenterPoint's circle NMS in BEV (2 m, the metric's middle threshold): after one
        # CPU epoch several near-equal boxes sit on each drone (1.47 -> 25.41 % above)
        # our addition, test time only (HeatmapRayRefiner): each box takes its bearing
        # from the proposal heatmap's peak within WINDOW cells of its projection (the
        # camera's angle), keeping its distance from the camera (the radar's range);
        # after 1 epoch the error across the line of sight was twice the error along it;
        # score_weight W: each score becomes score^(1-W) * peak^W, the heatmap's peak in
        # that window (the radar queries' errors are in which radar point is the drone);
        # chosen on val over 2 checkpoints: W = 0 / 0.2 / 0.3 / 0.4 / 0.5 -> mean 39.1 /
        # 53.8 / 53.5 / 49.0 / 41.2 % mAP (README, "Heatmap score fusion")
        test_cfg=dict(max_num=100, score_threshold=0.05, circle_nms_radius=2.0,
                      ray_refine=dict(window=2, score_thr=0.05, score_weight=0.2))))

# 192x512: ratio 1 = the source width (1920) fitted to 512 px (-> 512x288), 192 rows kept.
img_size = (192, 512)
img_aug_train = dict(_base_.img_aug_train, final_size=img_size)
# Test on the whole frame (512x288, nothing cropped): the 192-row centre crop cut out 66 %
# of the test split's drones at 0-10 m (they sit high above a near camera) and 12 % of all.
# Same checkpoint (train crop 192 rows at random heights), val: 36.76 -> 37.16 % mAP.
test_img_size = (288, 512)
img_aug_test = dict(_base_.img_aug_test, final_size=test_img_size)
# the base's pipelines with these aug steps (`_base_`: the parsed base config)
train_pipeline = [img_aug_train if t['type'] == img_aug_train['type'] else t
                  for t in _base_.train_pipeline]
test_pipeline = [img_aug_test if t['type'] == img_aug_test['type'] else t
                 for t in _base_.test_pipeline]
train_dataloader = dict(batch_size=2, num_workers=1,   # leave the 2 cores to the model
                        dataset=dict(pipeline=train_pipeline))

val_dataloader = dict(num_workers=1, persistent_workers=False,
                      dataset=dict(pipeline=test_pipeline))
test_dataloader = dict(num_workers=1, persistent_workers=False,
                       dataset=dict(pipeline=test_pipeline))
_table_row = dict(method='SRCF-UAV-cpu', modality='Img+Rad', backbone='R-18')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)

# Random-init backbone (no ImageNet weights offline): it trains at the full lr here
# (the paper's x 0.1 backbone multiplier assumes a pretrained backbone). lr 1e-3 for a
# one-epoch schedule from scratch; bf16 autocast on the CPU's AMX / avx512_bf16 units
# (UAVBf16OptimWrapper; fp32 where the CPU lacks them; the losses stay fp32).
max_epochs = 1   # ~330-370 iterations on the main job's training samples, ~6 min
warmup_iters = 100
optim_wrapper = dict(
    type='UAVBf16OptimWrapper',
    optimizer=dict(lr=1e-3),
    paramwise_cfg=dict(custom_keys={'img_backbone': dict(lr_mult=1.0),
                                    'sampling_offset': dict(lr_mult=0.1)}))
param_scheduler = [
    dict(type='LinearLR', start_factor=1.0 / 3, by_epoch=False, begin=0, end=warmup_iters),
    dict(type='CosineAnnealingLR', T_max=max_epochs, eta_min_ratio=1e-3, by_epoch=True,
         begin=0, end=max_epochs, convert_to_iter_based=True),
]
# mmengine validates at the last epoch whatever val_interval is; val_begin past the end
# leaves validation to `mim test` (the main job tests right after training)
train_cfg = dict(type='UAVEpochBasedTrainLoop', max_epochs=max_epochs, val_begin=max_epochs + 1,
                 val_interval=1)
default_hooks = dict(logger=dict(interval=10))
