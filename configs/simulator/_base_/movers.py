# Movers that are not the drone (data_converters/simulator/movers.py): read by the radar
# model (returns with their own Doppler) and the camera renderer. shared/reference/sensors.md
# has no figures for them: every number below is an (estimate).
# Regions are platform-frame boxes ((xmin, ymin, zmin), (xmax, ymax, zmax)) in metres, z as
# height above the scene's ground; ground movers keep their centre h / 2 above the ground.
movers = dict(
    enable=True,
    time_pad_s=2.0,               # paths cover the recording +- this (as flight.time_pad_s)
    kinds=dict(
        bird=dict(                # pigeon / crow class
            count_mean=1.0,       # Poisson mean per recording (estimate)
            speed_mps=(5.0, 15.0),            # cruise flight (estimate)
            size_m=(0.35, 0.65, 0.15),        # length, wingspan, height (estimate)
            size_jitter=0.2,      # +- fraction per axis (estimate)
            rcs_dbsm=(-20.0, 5.0),            # mean, sigma at 60 GHz (estimate)
            region=((-40.0, 3.0, 1.0), (40.0, 45.0, 20.0)),
            on_ground=False,
            pause_prob=0.0,
            pause_s=(0.0, 0.0),
        ),
        person=dict(
            count_mean=1.5,       # walkers crossing the playground (estimate)
            speed_mps=(0.8, 1.8),             # walking (estimate)
            size_m=(0.3, 0.5, 1.75),          # depth, shoulder width, height (estimate)
            size_jitter=0.1,
            rcs_dbsm=(-5.0, 3.0),             # pedestrian at mmWave (estimate)
            region=((-30.0, 3.0, 0.0), (30.0, 40.0, 0.0)),
            on_ground=True,
            pause_prob=0.15,      # stands still at a waypoint (zero Doppler) (estimate)
            pause_s=(1.0, 5.0),
        ),
        vehicle=dict(
            count_mean=0.0,       # none by default; kept for scenes with a road (estimate)
            speed_mps=(2.0, 8.0),
            size_m=(4.5, 1.8, 1.5),
            size_jitter=0.1,
            rcs_dbsm=(10.0, 3.0),             # passenger car (estimate)
            region=((-40.0, 35.0, 0.0), (40.0, 45.0, 0.0)),
            on_ground=True,
            pause_prob=0.1,
            pause_s=(2.0, 8.0),
        ),
    ),
    # per-scene changes of the kinds' fields
    scene_overrides=dict(
        rooftop=dict(
            bird=dict(count_mean=1.5),        # pigeons around the buildings (estimate)
            person=dict(count_mean=0.5,       # the odd walker on the roof (estimate)
                        region=((-15.0, 2.0, 0.0), (15.0, 20.0, 0.0))),
        ),
    ),
)
