# The main job's small simulated dataset: 16 recordings per split cover 2 scenes x 4
# lightings x 2 drones once (pitch alternating), at 960x540 and 10 fps. tools/main_job.sh
# simulates train, val and test from separate seeds (`--split`, sizes from split_sizes:
# train about as many samples as the 1-epoch CPU budget allows, val and test long enough for
# the clock alignment). The drone clock's offset is hidden from meta.json, so the converter
# estimates it (truth in meta.json extra.true_clock_offset_s).
_base_ = ['./uav_sim_default.py']

num_recordings = 16
duration_s = 20.0
camera_fps = 10.0
image_size = (960, 540)
hide_clock_offset = True
# a drone clock 0.25 s off the sensors' (within the default's +-0.3 s range; fixed, so that
# `log.clock_offset_s=<s>` still injects another one, as the clock-alignment tests and
# tools/benchmark_clock_align.py do)
log = dict(clock_offset_s=0.25, clock_offset_range_s=None)
split_sizes = dict(
    train=dict(num_recordings=16, duration_s=12.0),
    val=dict(num_recordings=16, duration_s=8.0),
    test=dict(num_recordings=16, duration_s=8.0),
)
