# Converter parameters: raw recordings -> mmdet3d v2-style info files (docs/data_format.md).
# Every number the converter uses lives here; override with --cfg-options key=value.

# ---------------------------------------------------------------- flight log -> pose
# keep log rows with GPSLevel >= this (paper: RTK fix)
min_gps_level = 5
# a sensor time needs a valid log row within this (s) on BOTH sides, else the sample is
# `no_valid_pose` (a 5 Hz log has rows 0.2 s apart)
max_log_gap_s = 0.25
# log and sensor stamps this close (s) count as the same instant (float rounding of the
# log's millisecond clock)
pose_time_eps_s = 1e-6
# True: rotate/scale the true-north NED velocities and compass heading of the log into the
# UTM grid of the platform frame (meridian convergence and scale factor at the platform
# origin), as real DJI logs and the simulator's logs need; the two differ by the
# convergence (~0.8 deg at the simulator's origin, up to ~3 deg in general).
# False: literal vx = v_east, vy = v_north, yaw = pi/2 - radians(heading).
grid_correction = True
# geodesic step (m) used to measure the grid directions of true north / east
grid_probe_m = 1.0

# ---------------------------------------------------------------- sensor latency
# capture -> stamp latency (s) of each driver (a ROS driver stamps on arrival), subtracted
# from the stamps before the drone pose, the radar sweeps' age (dt) and the clock alignment
# are computed; the file names / info timestamps stay the stamps. 0: stamps = capture times
# (unknown latency). With an estimated clock offset an unset radar latency is absorbed by the
# estimate (the labels are then off by the camera - radar latency difference).
sensor_latency_s = dict(camera=0.0, radar=0.0)

# ---------------------------------------------------------------- clock alignment
# When meta.json's clock_offset_s is null, estimate it from the recording: the drone's radar
# range against the RTK range (data_converters/clock_align.py; docs/data_format.md "Time").
# An explicit clock_offset_s in meta.json always wins. On failure the converter assumes 0 s,
# warns and reports the reason (on_failure='assume_zero'), or skips the recording, counted
# as bad_recording with the reason (on_failure='skip_recording'), or takes the median of the
# accepted estimates of the recordings of the same drone_model in this conversion
# (on_failure='drone_median': one drone, one session, one log clock; skipped when there are
# fewer than median_min_estimates or they spread more than median_max_spread_s).
clock_align = dict(
    enabled=True,
    on_failure='assume_zero',
    median_min_estimates=3,
    median_max_spread_s=0.02,     # s, median absolute deviation of the drone's estimates
    search_s=5.0,                 # candidate offsets within +- this (s)
    coarse_step_s=0.02,           # coarse grid (s): << range_sigma_m / the fastest range rate
    fine_step_s=0.002,            # refinement grid (s), then a parabola through the minimum
    refine_halfwidth_s=0.1,       # refinement within +- this (s) of the coarse peak
    refine_iterations=2,          # associate -> refine rounds
    range_sigma_m=0.3,            # coarse score: Gaussian range agreement width (m)
    gate_m=3.0,                   # position gate around the predicted drone: at least this (m)
    gate_angle_deg=15.0,          # ... or this angle times the range (radar angle noise)
    assoc_range_gate_m=1.0,       # associated points: within this (m) of the predicted range
    min_point_range_m=1.0,        # ignore nearer points (Tx-Rx leakage)
    max_range_bias_m=0.5,         # radar range bias absorbed by the fit (scattering centre)
    huber_m=0.2,                  # Huber threshold of the range residual (m)
    min_overlap=0.5,              # a candidate offset needs log rows for this share of sweeps
    min_range_std_m=0.5,          # RTK range spread below this (m): `hovering`
    min_range_rate_mps=0.5,       # "motion" = |range rate| >= this (m/s) ...
    min_motion_s=5.0,             # ... for at least this long (s), else `too_little_motion`
    min_associated_s=5.0,         # sweeps with a drone return: at least this long (s)
    peak_exclusion_s=0.5,         # the second peak is sought farther than this (s)
    max_peak_ratio=0.8,           # second / best coarse score above this: `ambiguous_peak`
    doppler_v_max_mps=None,       # radar's unambiguous |v_r| (wrap); None: unknown, then ...
    doppler_check_max_mps=4.0,    # ... only sweeps with |range rate| <= this are checked
    doppler_tol_mps=0.5,          # v_r agrees with the RTK range rate within this (m/s)
    min_doppler_agreement=0.5,    # agreeing share of checked sweeps, else `doppler_mismatch`
    min_doppler_checked=10,       # fewer checked sweeps: the offset is not Doppler-checked
    require_doppler_check=False,  # True: not checked -> refusal `doppler_unchecked`;
    # False: status ok with the warning `doppler_unchecked` (reported, counted in the
    # summary) and the confidence times this factor
    doppler_unchecked_confidence_factor=0.5,
    max_chunk_elements=2_000_000,  # memory cap of the coarse search (offsets x points)
)

# ---------------------------------------------------------------- key frames
# key frames on a UTC grid of this rate (paper: 5 Hz)
key_hz = 5.0
# grid point -> nearest camera frame within this many frame periods, else `missing_image`
key_tolerance_frames = 0.5
# previous camera frames per sample (paper: 3), `history_stride` camera frames apart
num_history = 3
history_stride = 1
# each history gap must be <= (stride + this) frame periods, else `missing_history`
# (< 1, so that one dropped frame is caught at any stride)
history_gap_tolerance = 0.5
# latest radar sweeps stacked per sample (paper: 4)
num_radar_sweeps = 4
# sweeps stamped up to this (s) after the key frame still count (dt = sweep - key is then
# <= this; 0 keeps dt <= 0)
radar_tolerance_s = 0.0
# the oldest stacked sweep may be at most (num_radar_sweeps - 1 + this) radar periods old
# (the rate from meta.json), else `missing_radar`: 1.5 lets one dropped sweep through
radar_age_tolerance_periods = 1.5
# drop samples whose drone centre projects outside the image or behind the camera
skip_outside_fov = True
# "in front of the camera" means beyond this depth (m); nearer box corners are clamped
# to it before projection
min_depth_m = 0.1

# ---------------------------------------------------------------- radar
# C of rcs = snr - C + 40 log10(range) (dB)
radar_constant_db = 86.0
# range floor (m) in the radar equation (avoids log10(0))
min_radar_range_m = 0.01
# num_radar_pts counts stacked points inside the box grown by this (m) on every side
box_margin_m = 0.3

# ---------------------------------------------------------------- splits
split_ratios = dict(train=0.7, val=0.15, test=0.15)
# 'recording': whole recordings, one split each (the default: simulated data; no sample of a
# test flight sits next to a training sample of the same flight). A recording whose meta.json
# `extra.split` names a split goes there (when use_split_tags); the others are dealt whole,
# per condition (scene, lighting, drone) by split_ratios, each split of positive ratio
# getting one recording of a condition before any gets a second (so a condition with at
# least as many recordings as splits reaches every split).
# 'block': contiguous time blocks within each recording, one split each (a few long real
# recordings); the split guard below keeps the splits apart in time.
split_mode = 'recording'
use_split_tags = True
# block mode: block length (s) ...
block_s = 20.0
# ... and every recording is cut into at least this many blocks per split (of positive
# ratio), so that every scene, lighting and drone appears in every split even for short
# recordings
min_blocks_per_split = 1
# block mode: a sample whose data window (oldest history frame / radar sweep .. key frame)
# comes within split_guard_s / 2 of a block of another split is dropped (`split_guard`), so
# the data of samples of two splits are at least split_guard_s apart (0: only samples whose
# window straddles two blocks are dropped)
split_guard_s = 2.0   # (estimate) a few radar and camera history windows
# block -> split (block mode) and recording -> split (recording mode) assignment seed
# (combined with the recording / condition name)
seed = 0

# ---------------------------------------------------------------- radar gaps
# consecutive radar stamps more than this many radar periods apart (the rate from
# meta.json) mark missing sweeps, round(gap * radar_hz) - 1 of them, counted per recording
# as `radar_missing_sweeps` (the TI ROS 2 driver publishes no empty point cloud, a busy host
# drops messages); key frames stack the latest sweeps present (radar_age_tolerance_periods)
radar_gap_periods = 1.5

# ---------------------------------------------------------------- run / report
# skip reasons raised as RecordingError with --strict (any of the converter's REASONS)
strict_reasons = ['bad_image', 'bad_radar', 'bad_recording']
# skipped samples listed per recording and reason in the summary
max_skip_examples = 20
# decoded radar sweeps kept in memory per recording
radar_cache_size = 16
show_progress = True
