# uav_sim_small.py with eight times the training recordings (128 x 12 s, recordings 0-63
# being uav_sim_small_x4's: recording i draws from SeedSequence([seed, i])); val and test
# are uav_sim_small's to the byte, so scores compare with the main job's and the x4 runs'.
# The data of configs/srcf_uav/srcf-uav-cpu_r18_4f_192x512_3e_uav-x8.py:
#   SIM_CONFIG=configs/simulator/uav_sim_small_x8.py STOP_AFTER_CONVERT=1 \
#     bash tools/main_job.sh work_dirs/uav_x8
_base_ = ['./uav_sim_small_x4.py']

split_sizes = dict(train=dict(num_recordings=128))
