# The long CPU schedule on four times the training recordings: the model, input, batch,
# optimiser, query denoising and test-time ray refinement of
# srcf-uav-cpu_r18_4f_192x512_1e_uav.py, 3 epochs over the 64 training recordings of
# configs/simulator/uav_sim_small_x4.py (val and test are the main job's), cosine decay over
# the 3 epochs, a validation after epochs 2 and 3 (tools/learning_curve.py reads them).
# Data:  SIM_CONFIG=configs/simulator/uav_sim_small_x4.py STOP_AFTER_CONVERT=1 \
#          bash tools/main_job.sh work_dirs/uav_x4
# Train: mim train mmdet3d THIS_CONFIG --cfg-options \
#          train_dataloader.dataset.data_root=work_dirs/uav_x4/data/ (val / test alike)
# Why more recordings rather than more epochs: 8 epochs over the main job's 16 training
# recordings gave 46.22 % test mAP against 44.54 for 4 (before denoising and the ray
# refinement), i.e. the passes over the same flights had stopped paying.
# Measured (seed 0, 2 threads, no AVX-512 so fp32; 3972 iterations, 73.5 min of iteration
# time, ~77 min of training wall time with the validation): val 65.10 % mAP after epoch 3;
# test 59.21 % mAP, ATE 0.425 m, AHE 0.254 m (without the ray refinement, the same
# checkpoint: 50.74 / 0.592 / 0.371). Again in a later session (avx512_bf16: bf16 training,
# 3972 iterations, 46.9 min of training wall time with the two validations): val 66.61 %
# after epoch 3 without the heatmap score fusion, 66.55 % with the base's w = 0.2, so the
# fusion is not kept here (score_weight 0 below; it is on the 1- and 5-epoch configs,
# where val said it helps); test 62.98 % mAP, ATE 0.372 m, AHE 0.231 m (59.02 / 0.372 /
# 0.227 with w = 0.2). Issue #12's >= 70 % / ATE <= 0.3 / AHE <= 0.2 m: not reached
# (projects/SRCF_UAV/README.md, "Four times the training recordings, 3 epochs").
_base_ = ['./srcf-uav-cpu_r18_4f_192x512_1e_uav.py']

max_epochs = 3
val_begin = 2
# the base's schedulers, the cosine decay stretched over max_epochs
param_scheduler = [dict(s, T_max=max_epochs, end=max_epochs)
                   if s['type'] == 'CosineAnnealingLR' else s
                   for s in _base_.param_scheduler]
train_cfg = dict(max_epochs=max_epochs, val_begin=val_begin, val_interval=1)
default_hooks = dict(checkpoint=dict(interval=1, max_keep_ckpts=1))
# the ray refinement kept, its score fusion off (val, above)
model = dict(pts_bbox_head=dict(test_cfg=dict(ray_refine=dict(score_weight=0.0))))
