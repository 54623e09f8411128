# Scene geometry (platform frame: x east, y north, z up; the sensors face north).
# playground: the tripod stands on open ground; rooftop: on a roof with neighbouring
# buildings whose walls give strong multipath ghosts (paper, sec. IV-B).
scenes = dict(
    playground=dict(
        ground_z=-1.5, ground_reflectivity=0.35, ground_color=(96, 128, 72),
        buildings=[
            dict(box=(-80.0, 120.0, -1.5, 80.0, 130.0, 6.0), color=(70, 95, 60),
                 reflectivity=0.15),  # tree line far behind the flight area
            # in the flight area, so that drones pass partly behind scene structure: a
            # floodlight mast and a scoreboard on legs (positions, sizes: estimate)
            dict(box=(2.5, 16.0, -1.5, 2.8, 16.3, 9.0), color=(150, 150, 150),
                 reflectivity=0.3),
            dict(box=(-9.0, 24.0, 1.0, -5.0, 24.3, 3.5), color=(40, 60, 90),
                 reflectivity=0.3),
        ],
        # static scatterers: goal posts, light poles (x, y, z, rcs dBsm)
        clutter_points=[(-12.0, 30.0, 0.0, 5.0), (14.0, 42.0, 1.0, 3.0),
                        (3.0, 8.0, -1.2, -5.0)],
        # radar clutter: grass (constant-gamma, estimate) and trees / bushes at the field's
        # edge (centre x, y, height above ground; radar only, the camera does not draw them)
        ground_gamma_db=-15.0,
        vegetation=[
            dict(centre=(-20.0, 24.0, 3.0), radius_m=2.5, num_points=25, rcs_dbsm=-12.0),
            dict(centre=(24.0, 30.0, 3.5), radius_m=3.0, num_points=30, rcs_dbsm=-12.0),
            dict(centre=(-9.0, 33.0, 1.0), radius_m=1.0, num_points=10, rcs_dbsm=-15.0),
        ],
    ),
    rooftop=dict(
        ground_z=-1.5, ground_reflectivity=0.5, ground_color=(120, 118, 112),
        buildings=[
            dict(box=(-60.0, 45.0, -25.0, -10.0, 65.0, 22.0), color=(165, 150, 135),
                 reflectivity=0.7),
            dict(box=(15.0, 50.0, -25.0, 55.0, 70.0, 30.0), color=(140, 150, 160),
                 reflectivity=0.7),
            # Side buildings close to the flight area: their inner walls (|x| = 22 m) mirror
            # drones into ghosts within the radar's range. They stay outside the camera's
            # FoV cone (|x| < y) where the flights are, so no flight enters them.
            # radar_sigma0_db: glass / metal facades, strong backscatter (estimate)
            dict(box=(22.0, -5.0, -25.0, 45.0, 20.0, 12.0), color=(175, 165, 150),
                 reflectivity=0.6, radar_sigma0_db=3.0),
            dict(box=(-45.0, -5.0, -25.0, -22.0, 20.0, 9.0), color=(150, 155, 150),
                 reflectivity=0.6, radar_sigma0_db=3.0),
            # on the roof, in the flight area (partial occlusion of low passes): a stairwell
            # housing and an antenna mast (positions, sizes: estimate)
            dict(box=(-6.0, 12.0, -1.5, -4.0, 14.0, 0.5), color=(135, 130, 125),
                 reflectivity=0.5),
            dict(box=(5.0, 20.0, -1.5, 5.25, 20.25, 7.0), color=(110, 110, 115),
                 reflectivity=0.4),
        ],
        clutter_points=[(-6.0, 4.0, -0.5, 0.0), (8.0, 12.0, 0.5, 2.0),
                        (-15.0, 25.0, 1.5, 6.0), (20.0, 30.0, 2.0, 4.0)],
        # radar clutter: roof gravel / concrete (estimate) and two planters (estimate)
        ground_gamma_db=-12.0,
        vegetation=[
            dict(centre=(6.0, 6.0, 0.5), radius_m=0.6, num_points=6, rcs_dbsm=-15.0),
            dict(centre=(-8.0, 14.0, 0.5), radius_m=0.6, num_points=6, rcs_dbsm=-15.0),
        ],
    ),
)
