# Camera model of the simulator: the Azure Kinect DK colour camera (1920 x 1080, 30 fps,
# rational-polynomial lens; shared/reference/sensors.md). Read by
# data_converters/simulator/camera.py (CameraModel) and its parts in the same folder:
# lens.py, exposure.py, background.py, drone_render.py, sensor.py (each section below names
# its module). Radiances are linear, relative to a white diffuse surface under full sun
# (= 1); colours given as sRGB 0-255 are converted to linear albedo / radiance
# (colour.py). Figures marked (estimate) have no direct source.
camera = dict(
    fps=30.0,  # the dataset's frame rate (simulate.py sets it from camera_fps)
    # The sensor's own frame rate caps the exposure at 1 / sensor_fps (sensors.md: 33.3 ms at
    # 30 fps): the Azure Kinect colour camera runs at 5, 15 or 30 fps, so a 10 fps dataset is
    # every third frame of the 30 fps stream and keeps the 30 fps exposure cap.
    sensor_fps=30.0,
    sensor_fps_modes=(5.0, 15.0, 30.0),  # Azure Kinect DK colour frame rates
    # Auto exposure (exposure.py): t_exp * gain = reference_exposure_s / light_level, the
    # exposure capped at the frame period, then analog gain up to max_gain; what is left
    # under-exposes.
    exposure=dict(
        reference_exposure_s=0.0015,  # sunny exposure (sensors.md: ~1-2 ms)
        min_exposure_s=0.0001,
        max_gain=4.0,  # (estimate) analog gain cap, night images stay dark
        exposure_scale=1.0,  # signal of a white diffuse surface at full compensation
    ),
    # Lens (lens.py): projection, view rays, PSF.
    near_clip_m=0.05,  # drone parts closer than this to the camera plane are not drawn
    # Projections are only trusted inside the lens model's monotonic region: the undistorted
    # radius of the image border times this margin.
    lens_valid_margin=1.25,
    optics_blur_sigma_px=0.5,  # lens PSF (Gaussian sigma, px at 1920 wide; scaled)
    reference_width_px=1920,  # the resolution pixel-sized figures refer to
    # --------------------------------------------------------------- drone rendering
    # (drone_render.py)
    drone=dict(
        supersample=4,  # anti-aliasing factor of the local patch
        # cap of supersampled patch area * sub-frames (near / blurred drones: lower factor)
        max_patch_pixels=1_500_000,
        patch_margin_px=3,
        mask_threshold=0.5,  # mask = opaque coverage above this at some instant of exposure
        # DJI arm lights (Mavic 3E, M350 RTK): front LEDs solid red (they show the nose),
        # rear status LEDs green, blinking slowly in normal GNSS flight (DJI manuals:
        # "blinks green slowly"); the rate and duty cycle are (estimate)s. Blink rate 0 =
        # solid; a blinking LED is lit over the first duty of each period.
        leds=dict(front_color=(255, 30, 20), rear_color=(40, 255, 60),
                  front_blink_hz=0.0, front_duty=1.0,
                  rear_blink_hz=1.0, rear_duty=0.5),
        # shape as fractions of the model's length / width / height (DroneSpec), body frame
        # x forward, y left, z up, origin = body centre = the box centre
        default=dict(
            body_length_frac=0.62, body_width_frac=0.40, body_height_frac=0.72,
            body_z_frac=-0.13,  # body centre height / height
            arm_thickness_frac=0.18,  # arm square section / height
            arm_z_frac=0.10,
            motor_radius_frac=0.085,  # motor radius / rotor diameter
            rotor_z_frac=0.46,  # rotor disc height / height (top of the box = 0.5)
            rotor_alpha=0.30,  # blurred spinning blades: semi-transparent disc
            rotor_color=(30, 30, 32),
            rotor_samples=20,  # points on a disc outline
            motor_samples=10,
            landing_gear=False,
            gear_leg_frac=0.06,  # leg section / height
            gear_spread_frac=0.28,  # leg offset from the centre / width
            led_radius_m=0.005,
            led_radiance=3.0,  # emitter, relative to sunny white (estimate)
            gear_x_frac=0.6,  # leg offset along x / half the body length
            # arms, motors, legs are drawn flat: irradiance = ambient + sun * this (mean
            # cosine of a small convex part); the body box faces are shaded per face
            hull_sun_factor=0.35,
        ),
        # per drone model overrides (keys of data_converters/drone_models.json)
        m350rtk=dict(
            body_height_frac=0.35, body_z_frac=0.12, arm_z_frac=0.22,
            arm_thickness_frac=0.10, rotor_z_frac=0.42,
            landing_gear=True,
        ),
        mavic3e=dict(),
    ),
    # Movers (mover_render.py; their paths: movers.py and _base_/movers.py): birds as a
    # body and two beating wings, people and vehicles as boxes. All (estimate)s.
    movers=dict(
        supersample=4,
        max_patch_pixels=1_000_000,
        patch_margin_px=2,
        depth_threshold=0.5,  # coverage above which a mover's distance enters the depth
        hull_sun_factor=0.35,  # as the drone's small convex parts
        bird=dict(wing_beat_hz=5.0,  # pigeon / crow class flapping flight (estimate)
                  flap_deg=45.0,  # wing-tip angle above / below the body plane (estimate)
                  wing_root_frac=0.5,  # wing chord at the root / body length
                  body_width_frac=0.2),  # body width / wingspan
        colors=dict(bird=(50, 48, 46), person=(85, 80, 90), vehicle=(120, 122, 130),
                    default=(100, 100, 100)),
    ),
    # LED glow (lens.py): core = optics PSF, bloom = wide veiling glare around bright
    # emitters (LEDs, stars, far lights)
    bloom=dict(core_sigma_px=0.7, bloom_sigma_px=3.0, bloom_fraction=0.08),
    motion_blur=dict(  # sub-frame instants over the exposure (exposure.py)
        enabled=True,
        px_per_sample=1.5,  # one sub-frame render per this many px of image motion
        max_samples=12,
    ),
    # Sensor noise (sensor.py): the "unprocessing" model (Brooks et al. 2019) in linear space,
    # variance = shot * x + read with shot ~ logU(shot_min, shot_max),
    # ln(read) = read_slope ln(shot) + read_intercept + N(0, read_sigma); drawn per frame;
    # shot scales with the analog gain, read with gain^2.
    noise=dict(
        enabled=True,
        shot_min=1e-4, shot_max=0.012,
        read_slope=2.18, read_intercept=1.20, read_sigma=0.26,
        adc_bits=12,  # quantisation before the sRGB tone curve (a LUT)
        # > 0: per frame a random window of a fixed bank of (1 + extra) * frame-size normals
        # (cheap; frames' noise are shifted copies); 0: fresh normals every frame (slower)
        normal_bank_extra=0.25,
    ),
    # --------------------------------------------------------------- background
    # (background.py)
    background=dict(
        seed=1234,  # procedural textures are static per recording; this fixes them
        texture_size=256,  # periodic noise tile (px)
        texture_beta=2.2,  # 1/f^beta spectrum of the noise
        sky_gradient_elev_deg=40.0,  # horizon -> zenith colour over this elevation
        sky_gradient_power=0.6,
        cloud_height_m=1500.0,
        cloud_scale_m=2500.0,  # size of one texture tile on the cloud plane
        cloud_beta=3.2,  # smoother spectrum than ground textures
        cloud_softness=0.2,
        cloud_detail_fade_m=6000.0,  # slant distance over which cloud detail averages out
        cloud_horizon_fade_deg=8.0,  # clouds fade into the haze near the horizon
        ground_scale_m=40.0,  # size of one texture tile on the ground
        ground_fine_scale_m=4.0,
        ground_fine_weight=0.4,  # share of the fine texture in the ground mix
        ground_contrast=0.45,
        ground_texture_fade_m=150.0,  # texture fades with distance (no aliasing)
        haze_distance_m=900.0,  # aerial perspective: ground/buildings fade to the horizon
        # per scene (default for others): the playground's 'building' is a tree line
        wall_texture_contrast=dict(default=0.12, playground=0.6),
        wall_texture_scale_m=11.0,  # size of one texture tile on walls
        window=dict(floor_height_m=3.2, spacing_m=2.8, width_frac=0.5, height_frac=0.5,
                    glass_color=(60, 75, 90), lit_color=(255, 200, 120),
                    scenes=('rooftop',)),  # scenes whose buildings have windows
        num_stars=40,
        star_radiance=0.01,  # point emitter energy (px * radiance at 1920 wide)
        star_min_frac=0.2,  # stars' energies spread uniformly over [min_frac, 1] * that
        num_far_lights=30,  # distant street lights on the ground at night
        far_light_distance_m=(150.0, 900.0),
        far_light_intensity=0.05,  # radiance * area (m^2), relative to sunny white
        far_light_color=(255, 190, 110),
    ),
    # --------------------------------------------------------------- lighting
    # (exposure.py: exposure, shading; background.py: sky, clouds, windows, lights)
    # light_level: light relative to sunny (sensors.md estimates); ambient / sun: irradiance
    # terms of diffuse shading (sun along sun_azimuth_deg compass / sun_elevation_deg);
    # sky colours are radiances relative to the light level; window_lit_frac: share of lit
    # windows (emitters, window_radiance absolute).
    lighting=dict(
        sunny=dict(
            light_level=1.0, ambient=0.35, sun=0.85,
            sun_azimuth_deg=160.0, sun_elevation_deg=45.0,
            sky_zenith=(95, 150, 225), sky_horizon=(185, 210, 235),
            sun_glow=(255, 245, 225), sun_glow_strength=0.25, sun_glow_width_deg=25.0,
            cloud_cover=0.25, cloud_color=(245, 245, 245), cloud_shadow=(175, 180, 190),
            window_lit_frac=0.0, window_radiance=0.0, stars=False, far_lights=False),
        cloudy=dict(
            light_level=0.3, ambient=0.9, sun=0.05,
            sun_azimuth_deg=160.0, sun_elevation_deg=40.0,
            sky_zenith=(150, 160, 175), sky_horizon=(200, 205, 210),
            sun_glow=(235, 235, 235), sun_glow_strength=0.05, sun_glow_width_deg=40.0,
            cloud_cover=0.85, cloud_color=(215, 218, 222), cloud_shadow=(160, 165, 172),
            window_lit_frac=0.05, window_radiance=0.1, stars=False, far_lights=False),
        dusk=dict(
            light_level=0.03, ambient=0.18, sun=0.10,
            sun_azimuth_deg=290.0, sun_elevation_deg=-2.0,
            sky_zenith=(70, 95, 160), sky_horizon=(250, 175, 110),
            sun_glow=(255, 140, 60), sun_glow_strength=1.0, sun_glow_width_deg=35.0,
            cloud_cover=0.35, cloud_color=(240, 150, 110), cloud_shadow=(110, 80, 100),
            window_lit_frac=0.3, window_radiance=0.02, stars=False, far_lights=True),
        night=dict(
            # ambient: a diffuse surface under a sky of radiance L shows albedo * L (calc):
            # the night sky here is ~0.005-0.025 (zenith-horizon, linear), so a dark drone
            # body is darker than the sky and only its LEDs stand out (sensors.md)
            light_level=0.003, ambient=0.03, sun=0.0,
            sun_azimuth_deg=0.0, sun_elevation_deg=-30.0,
            sky_zenith=(8, 10, 22), sky_horizon=(40, 35, 45),  # city glow at the horizon
            sun_glow=(0, 0, 0), sun_glow_strength=0.0, sun_glow_width_deg=30.0,
            cloud_cover=0.2, cloud_color=(45, 40, 45), cloud_shadow=(20, 20, 25),
            window_lit_frac=0.35, window_radiance=0.008, stars=True, far_lights=True),
    ),
)
