# The 3-epoch x4 schedule (srcf-uav-cpu_r18_4f_192x512_3e_uav-x4.py: model, input, batch,
# optimiser, denoising, ray refinement without the score fusion, cosine over 3 epochs,
# validations after epochs 2 and 3) on eight times the main job's training recordings
# (configs/simulator/uav_sim_small_x8.py: 128 recordings; val and test are the main job's).
# Why: 16 -> 64 recordings took the 3-epoch test mAP from 46.2 % (8 epochs of 16) to
# 62.98 %, while 5 epochs of the 64 did worse than 3 (49.74 %), so more flights rather
# than more passes.
# Data:  SIM_CONFIG=configs/simulator/uav_sim_small_x8.py STOP_AFTER_CONVERT=1 \
#          bash tools/main_job.sh work_dirs/uav_x8
# Train: mim train mmdet3d THIS_CONFIG --cfg-options \
#          train_dataloader.dataset.data_root=work_dirs/uav_x8/data/ (val / test alike)
_base_ = ['./srcf-uav-cpu_r18_4f_192x512_3e_uav-x4.py']
