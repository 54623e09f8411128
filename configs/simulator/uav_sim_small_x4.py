# uav_sim_small.py with four times the training recordings (64 x 12 s, recordings 0-15 being
# uav_sim_small's own: recording i draws from SeedSequence([seed, i])); val and test are
# uav_sim_small's to the byte, so scores compare with the main job's. The data of the long
# CPU schedule (configs/srcf_uav/srcf-uav-cpu_r18_4f_192x512_3e_uav-x4.py):
#   SIM_CONFIG=configs/simulator/uav_sim_small_x4.py STOP_AFTER_CONVERT=1 \
#     bash tools/main_job.sh work_dirs/uav_x4
_base_ = ['./uav_sim_small.py']

split_sizes = dict(train=dict(num_recordings=64))
