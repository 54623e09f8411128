# The long CPU schedule for 5 epochs: srcf-uav-cpu_r18_4f_192x512_3e_uav-x4.py (the CPU
# config's model, input, batch, optimiser, query denoising and test-time ray refinement on
# the 64 training recordings of configs/simulator/uav_sim_small_x4.py) with the cosine
# decay over 5 epochs and validations after epochs 4 and 5 (6620 iterations).
# Data and training as the 3-epoch config's header says, with this config.
# Why: the 3-epoch run (59.21 % test mAP, ATE 0.425 m, AHE 0.254 m) left issue #12's long
# target (>= 70 % / 0.3 m / 0.2 m in <= 2 h) unmet with ~45 min of the budget unused.
# Measured (seed 0, 2 threads, bf16 on avx512_bf16, 0.66-0.69 s/iteration quiet; 94.4 min
# of training wall time with both validations, partly shared and paused): val 53.23 % mAP
# after epoch 4, 47.28 % after 5; test 49.74 % mAP, ATE 0.478 m, AHE 0.186 m: below the
# 3-epoch run's mAP (one seed each, fp32 there), the long target still not reached
# (projects/SRCF_UAV/README.md, "Four times the training recordings"). Those figures are
# without the heatmap score fusion; with it (w = 0.2, the 1-epoch config's) val 60.76 %,
# test 54.87 %, ATE 0.463 m, AHE 0.168 m, so this config keeps it (the 3-epoch base drops
# it: no gain on its val).
_base_ = ['./srcf-uav-cpu_r18_4f_192x512_3e_uav-x4.py']

max_epochs = 5
val_begin = 4
# the base's schedulers, the cosine decay stretched over max_epochs
param_scheduler = [dict(s, T_max=max_epochs, end=max_epochs)
                   if s['type'] == 'CosineAnnealingLR' else s
                   for s in _base_.param_scheduler]
train_cfg = dict(max_epochs=max_epochs, val_begin=val_begin, val_interval=1)
# the score fusion back on (val: 47.28 -> 60.76 % with it)
model = dict(pts_bbox_head=dict(test_cfg=dict(ray_refine=dict(score_weight=0.2))))
