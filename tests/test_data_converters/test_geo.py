import numpy as np

from srcf_uav_converters.geo import PlatformFrame, utm_epsg


def test_utm_zone():
    assert utm_epsg(48.1, 11.5) == 32632
    assert utm_epsg(-33.9, 151.2) == 32756


def test_platform_frame_round_trip_and_axes():
    f = PlatformFrame(48.1, 11.5, 520.0)
    np.testing.assert_allclose(f.to_platform([48.1], [11.5], [520.0]), [[0, 0, 0]], atol=1e-6)
    xyz = np.array([[30.0, -12.0, 8.0], [-5.0, 35.0, 0.5]])
    back = f.to_platform(*f.to_wgs84(xyz).T)
    np.testing.assert_allclose(back, xyz, atol=1e-6)
    # UTM grid axes: true north is turned from grid north by the meridian convergence
    # gamma ~ (lon - lon0) sin(lat), lon0 = 9 deg for zone 32; 1e-4 deg of latitude ~ 11.12 m
    p = f.to_platform([48.1001], [11.5], [520.0])[0]
    gamma = np.radians(11.5 - 9.0) * np.sin(np.radians(48.1))
    np.testing.assert_allclose(p[:2], 11.12 * np.array([-np.sin(gamma), np.cos(gamma)]),
                               atol=0.02)
