# The main job's small simulated dataset: train / val / test recordings simulated from
# separate seeds (tools/main_job.sh), each tagged with its split in meta.json `extra.split`;
# the recording split (the default) sends each recording whole to its tagged split.
_base_ = ['./uav_default.py']

split_mode = 'recording'
use_split_tags = True
# the simulator's driver latencies (configs/simulator/uav_sim_default.py camera_latency_s,
# radar_latency_s): known for the simulated rig, as a measured latency would be for a real one
sensor_latency_s = dict(camera=0.06, radar=0.04)
# the main job's 8-12 s recordings: the clock alignment's motion / association minimums
# lowered from 5 s (measured on the main job's 48 recordings, seeds 0 / 1000 / 2000: 40
# estimated within 0.025 s of the true 0.25 s, 8 refused and counted; 21 / 27 with 5 s)
# a benchmark keeps no sample whose labels are shifted by an unknown clock offset; the
# Doppler check's tolerance above the v2 radar's Doppler bin (0.43 m/s) plus its noise (a
# 0.5 m/s tolerance refused 3 of 48 recordings whose offsets were right within 0.003 s)
# A refused recording takes the median of the same drone's accepted estimates (one drone
# clock per session; uav_sim_small.py gives every recording the same 0.25 s): on the main job's 48
# recordings 7 were refused and skipping them left 7 of the 48 (split x condition) cells
# empty, the median keeps every condition in every split.
clock_align = dict(min_motion_s=2.0, min_associated_s=1.0, doppler_tol_mps=0.75,
                   on_failure='drone_median')
