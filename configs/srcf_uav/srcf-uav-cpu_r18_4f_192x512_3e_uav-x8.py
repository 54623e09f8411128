# The 3-epoch x4 schedule (srcf-uav-cpu_r18_4f_192x512_3e_uav-x4.py: model, input, batch,
# optimiser, denoising, ray refinement, cosine over 3 epochs, validations after epochs 2
# and 3) on eight times the main job's training recordings
# (configs/simulator/uav_sim_small_x8.py: 128 recordings; val and test are the main job's).
# Why: 16 -> 64 recordings took the 3-epoch test mAP from 46.2 % (8 epochs of 16) to
# 62.98 %, while 5 epochs of the 64 did worse than 3 (49.74 %), so more flights rather
# than more passes.
# Data:  SIM_CONFIG=configs/simulator/uav_sim_small_x8.py STOP_AFTER_CONVERT=1 \
#          bash tools/main_job.sh work_dirs/uav_x8
# Train: mim train mmdet3d THIS_CONFIG --cfg-options \
#          train_dataloader.dataset.data_root=work_dirs/uav_x8/data/ (val / test alike)
# Measured (seed 0, bf16 on avx512_bf16, 2 threads; 8187 iterations, 90.3 min of training
# wall time with the two validations): val 68.43 % mAP after epoch 3 without the heatmap
# score fusion, 71.11 % with w = 0.2, so this config sets it back on (the x4 base turns it
# off: no gain on its val). Test: 64.18 % mAP, ATE 0.386 m, AHE 0.189 m with it; 67.23 /
# 0.384 / 0.192 without it (seen first, not chosen: the fusion costs the far Mavic 3Es, of
# which test has more than val). Issue #12's >= 70 % / ATE <= 0.3 m: not reached
# (projects/SRCF_UAV/README.md, "Eight times the training recordings, 3 epochs").
_base_ = ['./srcf-uav-cpu_r18_4f_192x512_3e_uav-x4.py']

# the heatmap score fusion on again (val above)
model = dict(pts_bbox_head=dict(test_cfg=dict(ray_refine=dict(score_weight=0.2))))
