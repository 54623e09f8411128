# TI IWR6843AOP point-cloud model (data_converters/simulator/radar.py).
# Figures: shared/reference/sensors.md. The link budget gives the radar constant
# C = 86.0 dB (SNR = C + RCS_dBsm - 40 log10 R: 26/14/7/4 dB at 10/20/30/35 m for -20 dBsm),
# which the converter inverts (rcs = snr - C + 40 log10 R).
radar = dict(
    # link budget (TI mmWave sensing estimator defaults)
    tx_power_dbm=12.0,
    tx_gain_dbi=5.2,
    rx_gain_dbi=5.2,
    wavelength_m=4.96e-3,
    noise_figure_db=14.0,
    temperature_k=290.0,
    num_tx=3,
    num_rx=4,
    num_loops=32,             # chirps per Tx per frame = Doppler bins
    num_adc_samples=256,
    adc_rate_sps=5.0e6,       # noise bandwidth; coherent time = samples * loops * virt / fs
    chirp_period_s=60e-6,     # ramp + idle; sets v_max = lambda / (4 Tc N_tx)
    system_loss_db=0.25,      # implementation loss closing the budget to C = 86.0 dB
    # resolution / coverage
    range_res_m=0.18,         # ~0.15-0.2 m for 30-40 m coverage (sensors.md, calc)
    # R_max = if_bandwidth_fraction * fs * c / (2 slope) = 0.8 N_s dR = 36.9 m (sensors.md);
    # the slope follows from range_res_m. An explicit max_range_m may only lower it.
    if_bandwidth_fraction=0.8,
    max_range_m=None,
    min_range_m=0.3,
    v_max_mps=None,           # None: from the chirp (lambda / (4 Tc N_tx) ~ 6.9 m/s)
    angle_res_deg=(30.0, 30.0),   # azimuth, elevation (sensors.md)
    angle_noise_factor=1.6,       # sigma = res / (factor * sqrt(2 SNR)) (sensors.md)
    angle_noise_floor_deg=(1.0, 1.0),   # calibration / coupling residual (estimate)
    angle_fft_size=(64, 64),      # azimuth / elevation FFT: direction-cosine grid 2 / N
    # (TI mmWave SDK AoA default of 64 angle bins; estimate for elevation)
    range_interp_factor=1,        # the demo reports rangeIdx * dR: no interpolation
    doppler_interp_factor=1,      # the demo reports dopplerIdx * dv: no interpolation
    quantise=True,                # False: no bin / grid quantisation
    fov_deg=(120.0, 120.0),       # full azimuth x elevation field of view (sensors.md)
    # antenna gain relative to boresight: Gaussian beam per axis, two-way (estimate: the
    # ~120 deg field of view taken as the one-way 3 dB width)
    gain_pattern=dict(enable=True, beamwidth_3db_deg=(120.0, 120.0), num_ways=2),
    max_points=500,           # sensors.md
    noise=True,               # False: ideal measurement, no noise nor quantisation
    # detection
    cfar_threshold_db=15.0,
    false_alarm_prob=1e-4,    # per range-Doppler cell
    static_clutter_removal=True,
    clutter_removal_halfwidth_bins=0.5,   # the zero-Doppler bin: |v_meas| < this * dv
    # static returns survive removal only as residue in the neighbouring Doppler bins
    # (platform vibration, wind load): this much below their power (estimate)
    static_leak_db=-28.0,
    # the drone body: resolvable scattering centres along its extent
    body_points_max=3,
    body_rcs_spread_db=None,  # None: the drone model's rcs_dbsm_std (log-normal per sweep)
    body_cell_spread_db=2.0,  # extra per-scattering-centre spread
    # propeller micro-Doppler (estimate)
    micro_doppler=dict(
        enable=True,
        candidates=2,             # blade returns tried per sweep
        rel_rcs_db=-15.0,         # blade return relative to the body
        rotor_rpm=dict(mavic3e=7000.0, m350rtk=4200.0),
        default_rpm=6000.0,
        radial_spread_m=None,     # None: the rotor radius
    ),
    # specular multipath ghosts at the mirror image across the ground / walls
    multipath=dict(
        ground=True,
        walls=True,
        extra_loss_db=3.0,        # besides the reflection coefficient (20 log10 rho)
    ),
    # static scene scatterers (scene.clutter_points: poles, goal posts, roof fixtures)
    clutter=dict(enable=True),
    # ground cells (constant gamma; scenes' ground_gamma_db overrides gamma_db) (estimate)
    ground=dict(
        enable=True,
        gamma_db=-15.0,
        range_step_m=0.72,        # 4 range bins: CFAR peak grouping merges neighbours
        azimuth_step_deg=7.5,
        min_range_m=2.0,
        texture_db=3.0,           # fixed per-cell spread (log-normal)
        seed=0,                   # fixed texture and vegetation layout per scene
    ),
    # building walls facing the radar (estimate: concrete / glass at 60 GHz)
    building=dict(
        enable=True,
        sigma0_db=-3.0,
        patch_m=1.0,
        incidence_exp=2.0,        # sigma0 + 10 * exp * log10(cos incidence)
        offset_m=0.01,
    ),
    # swaying vegetation (scenes' vegetation spheres): radial velocity N(0, sigma) (estimate)
    vegetation=dict(enable=True, sway_sigma_mps=0.15),
    # movers (configs/simulator/_base_/movers.py): scattering centres and micro-motion
    # (limbs, wing beats, wheels) (estimate)
    mover_returns=dict(
        person=dict(points=3, micro_sigma_mps=0.6),
        bird=dict(points=1, micro_sigma_mps=1.0),
        vehicle=dict(points=4, micro_sigma_mps=0.2),
    ),
    # sidelobes of strong returns: range (window) and azimuth (array) sidelobes
    sidelobes=dict(
        enable=True,
        range_level_db=-31.0,     # Hann window first sidelobe (estimate: window of the demo)
        range_offset_bins=2.0,
        angle_level_db=-13.0,     # uniform array first sidelobe (estimate)
        angle_offset_cells=1.5,   # in angle_res units
        margin_db=6.0,            # candidates down to threshold - margin (cost only)
    ),
    # Tx-Rx coupling peak at very short range
    leakage=dict(
        prob=0.3,
        range_m=(0.3, 0.8),
        snr_db=(12.0, 24.0),
    ),
    # reported noise column (CFAR noise estimate)
    noise_floor_db=62.0,
    noise_floor_jitter_db=1.0,
    near_range_noise_db=6.0,      # raised floor inside leakage range
)
