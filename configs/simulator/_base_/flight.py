# Drone flights (trajectory.py), the DJI log (flight_log.py) and the tripod rig (rig.py).
# Envelope: the paper's (sec. IV-B): <= 35 m horizontal, <= 15 m vertical, 0-15 m/s.
flight = dict(
    max_horizontal_m=35.0,
    max_vertical_m=15.0,
    min_range_m=4.0,
    waypoint_range_margin=1.25,   # waypoints and chords keep 1.25 x min range
    min_height_above_ground_m=1.0,
    ground_z=-1.5,                # platform-frame ground height (scenes' ground_z)
    speed_cap_mps=15.0,
    speed_min_mps=2.0,            # cruise speed of a move segment ~ U(min, cap)
    # (estimate) a 30-35 deg tilt (DJI sport mode) gives g tan(tilt) ~ 6-7 m/s^2
    accel_max_mps2=6.0,
    brake_decel_mps2=5.0,         # approach speed <= sqrt(2 a d)
    jerk_max_mps3=30.0,
    # tracking controller: target lag -> position gain -> velocity lag -> acceleration lag
    target_tau_s=0.5,
    pos_gain_per_s=1.2,
    speed_tau_s=0.8,
    vel_tau_s=0.35,
    acc_tau_s=0.15,
    integration_hz=100.0,
    time_pad_s=2.0,               # flight truth beyond the recording (log lead, exposure)
    # segments: hover with probability hover_prob, dash with dash_prob (the farthest
    # waypoint of a batch at dash_speed_mps: passes near the paper's 15 m/s top), else
    # cruise to a new waypoint; all (estimate)
    hover_prob=0.15,
    hover_s=(1.5, 4.0),
    dash_prob=0.3,
    dash_speed_mps=(12.0, 15.0),  # capped at speed_cap_mps
    # dash waypoints within this horizontal range (sensors.md: the Mavic class's radar Pd
    # falls past ~25 m)
    dash_max_range_m=25.0,
    # a move lasts its estimated travel time times U(move_time_frac) (< 1: turns into
    # the next leg before the waypoint), clipped to segment_s
    move_time_frac=(0.5, 1.0),
    segment_s=(1.5, 8.0),
    # yaw, decoupled from the heading per segment; mode weights (estimate): follow the
    # velocity heading (with lag; free slow turn when hovering), offset = heading plus one
    # of yaw_offsets_deg (sideways, backward), hold a random fixed yaw, spin at
    # +-spin_rate_dps (paper: yaw -180..180 deg)
    yaw_modes=dict(follow=0.45, offset=0.25, hold=0.15, spin=0.15),
    yaw_offsets_deg=(90.0, -90.0, 180.0),
    spin_rate_dps=(30.0, 90.0),
    yaw_follow_speed_mps=1.5,     # full heading-follow above this speed
    yaw_gain_per_s=1.2,
    yaw_tau_s=0.4,
    yaw_rate_max_dps=120.0,       # (estimate) DJI's max yaw rate is 200 deg/s
    hover_yaw_rate_dps=(-40.0, 40.0),
    # attitude: thrust tilts with acceleration plus linear drag
    gravity_mps2=9.80665,
    drag_per_s=0.12,
    rotor_rpm=6000.0,             # rotor phase for the renderer
    # field of view: waypoints mostly inside the camera FoV with a margin
    camera_pitch_deg=0.0,         # overridden per recording
    camera_fov_deg=(90.0, 59.0),
    fov_margin_deg=(8.0, 6.0),
    outside_fov_prob=0.1,         # waypoints drawn anywhere in front within the envelope
    max_tries=50,
)

log = dict(
    # CSV export layout written (data_converters/dji_log_layouts.py LAYOUTS): airdata |
    # dji-log-parser | flightreader
    csv_layout='airdata',
    units='imperial',             # imperial | metric (airdata, flightreader; dji-log-parser SI)
    csv_sep=',',                  # flightreader: , | ; | tab (not ',' -> decimal commas)
    csv_rtk_columns=False,        # flightreader: add RTK.aircraft* columns (same positions)
    rtk_noise=True,               # False: exact positions (tests)
    velocity_sigma_mps=0.02,
    attitude_sigma_deg=0.1,
    gps_level_nominal=5,
    dropout_per_min=0.6,          # GPSLevel 3-4 segments
    dropout_s=(2.0, 6.0),
    dropout_levels=(3, 4),
    dropout_sigma_h_m=0.4,        # float solution while degraded
    dropout_sigma_v_m=0.6,
    gap_per_min=0.5,              # missing rows
    gap_s=(0.3, 1.5),
    clock_offset_s=0.0,           # drone clock - sensor clock
    clock_offset_range_s=None,    # (lo, hi): random per recording instead
    origin=dict(lat=31.0245, lon=121.4339, alt=12.0),   # platform WGS84 origin
)

rig = dict(
    # sensor heights are measured from the platform origin (the mount head)
    camera_xyz=(-0.06, 0.0, 0.0),
    radar_xyz=(0.06, 0.0, -0.04),
    radar_pitch_deg=0.0,
    camera_intrinsics=dict(   # Azure Kinect DK colour, published 1080p calibration
        width=1920, height=1080, fx=904.1, fy=903.5, cx=953.3, cy=555.1,
        distortion_model='rational_polynomial',
        distortion=[0.7227, -2.8856, 7.8e-4, -1.4e-4, 1.6327, 0.6022, -2.7196, 1.5651]),
)
