"""The simulator's camera model: geometry agrees with cv2.projectPoints through the distorted
lens, sizes scale with the drone and the range, lighting, motion blur, determinism, and
drones outside the view; mostly through ``CameraModel``, which composes the parts (lens,
exposure, background, drone_render, sensor, colour), and a few checks of the parts."""
import copy
import runpy
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np
import pytest

from srcf_uav.recording import CameraCalib
from srcf_uav_converters.drones import get_drone
from srcf_uav_converters.simulator.camera import CameraModel
from srcf_uav_converters.simulator.colour import linear_to_srgb, srgb_to_linear
from srcf_uav_converters.simulator.exposure import Exposure
from srcf_uav_converters.simulator.lens import Lens
from srcf_uav_converters.simulator.scene import build_scene
from srcf_uav_converters.simulator.sensor import Sensor
from srcf_uav_converters.simulator.state import DroneState

_CFG_DIR = Path(__file__).resolve().parents[2] / 'configs' / 'simulator' / '_base_'
CAMERA_CFG = runpy.run_path(str(_CFG_DIR / 'camera.py'))['camera']
SCENES = runpy.run_path(str(_CFG_DIR / 'scenes.py'))['scenes']
# the published Azure Kinect 1080p calibration (shared/reference/sensors.md)
FULL = CameraCalib(1920, 1080, 904.1, 903.5, 953.3, 555.1, 'rational_polynomial',
                   [0.7227, -2.8856, 7.8e-4, -1.4e-4, 1.6327, 0.6022, -2.7196, 1.5651])
# camera facing north (+y), level: x right = east, y down = -up, z forward = north
C2P = np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1]], np.float64)


def clean_cfg(blur=False, noise=False):
    cfg = copy.deepcopy(CAMERA_CFG)
    cfg['motion_blur']['enabled'] = blur
    cfg['noise']['enabled'] = noise
    return cfg


@lru_cache(maxsize=None)
def model(drone='mavic3e', lighting='sunny', size=(320, 180), scene='playground',
          blur=False, noise=False) -> CameraModel:
    return CameraModel(FULL.scaled(*size), C2P, build_scene(scene, SCENES), lighting,
                       get_drone(drone), clean_cfg(blur, noise))


def static(pos, yaw=0.0):
    pos = np.asarray(pos, np.float64)
    return lambda t: DroneState(t, pos, np.zeros(3), yaw)


def moving(pos, vel, yaw=0.0):
    pos, vel = np.asarray(pos, np.float64), np.asarray(vel, np.float64)
    return lambda t: DroneState(t, pos + vel * t, vel, yaw)


def project(cam, pts):
    pts = np.asarray(pts, np.float64).reshape(-1, 3)
    rvec = cv2.Rodrigues(C2P[:3, :3].T)[0]
    tvec = -C2P[:3, :3].T @ C2P[:3, 3]
    return cv2.projectPoints(pts, rvec, tvec, cam.K, cam.D)[0].reshape(-1, 2)


def box_corners(drone, pos, yaw):
    d = get_drone(drone)
    s = np.array([[(i >> k) & 1 for k in range(3)] for i in range(8)]) * 2 - 1.0
    c = s * np.array([d.length, d.width, d.height]) / 2
    cy, sy = np.cos(yaw), np.sin(yaw)
    R = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return np.asarray(pos) + c @ R.T


def mask_of(cam, state_fn, seed=0):
    img, mask = cam.render(state_fn, 0.0, np.random.default_rng(seed), return_mask=True)
    assert img.shape == (cam.H, cam.W, 3) and img.dtype == np.uint8
    assert mask.shape == (cam.H, cam.W) and mask.dtype == bool
    return img, mask


def bbox(mask):
    ys, xs = np.nonzero(mask)
    return np.array([xs.min() - 0.5, ys.min() - 0.5, xs.max() + 0.5, ys.max() + 0.5])


def iou(a, b):
    w = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    h = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = w * h
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


@pytest.mark.parametrize('pos', [(0.3, 8.0, 0.5), (5.5, 8.0, 3.5), (-6.0, 7.0, -1.0)])
def test_mask_centroid_matches_projected_centre(pos):
    """Also off-axis, where the lens distortion moves the drone by pixels."""
    cam = model()
    _, mask = mask_of(cam, static(pos))
    ys, xs = np.nonzero(mask)
    uv = project(cam, pos)[0]
    assert np.hypot(xs.mean() - uv[0], ys.mean() - uv[1]) < 1.0
    if abs(pos[0]) > 5:  # the distorted position is not the pinhole one: the test bites
        p = np.asarray(pos)
        pin = cam.K @ np.array([p[0], -p[2], p[1]])
        assert np.hypot(*(pin[:2] / pin[2] - uv)) > 2.0


@pytest.mark.parametrize('drone,pos,yaw', [('mavic3e', (0.5, 5.0, 0.4), 0.0),
                                           ('m350rtk', (-1.0, 10.0, 1.0), 0.7),
                                           ('m350rtk', (6.0, 9.0, -1.0), 2.0)])
def test_mask_bbox_agrees_with_projected_box(drone, pos, yaw):
    cam = model(drone, size=(640, 360))
    _, mask = mask_of(cam, static(pos, yaw))
    uv = project(cam, box_corners(drone, pos, yaw))
    proj = np.array([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()])
    assert iou(bbox(mask), proj) > 0.7


def test_size_scales_with_drone_and_range():
    big, small = model('m350rtk', size=(640, 360)), model('mavic3e', size=(640, 360))
    pos = (0.0, 10.0, 0.5)
    w_big = np.ptp(np.nonzero(mask_of(big, static(pos))[1])[1]) + 1
    w_small = np.ptp(np.nonzero(mask_of(small, static(pos))[1])[1]) + 1
    ratio = get_drone('m350rtk').length / get_drone('mavic3e').length
    assert 0.75 * ratio < w_big / w_small < 1.25 * ratio
    near = mask_of(small, static((0.0, 5.0, 0.5)))[1].sum()
    far = mask_of(small, static(pos))[1].sum()
    assert near > 2.5 * far  # area ~ 1 / range^2


def test_night_darker_with_bright_leds():
    pos = (0.5, 8.0, 0.8)
    sunny = model('mavic3e', 'sunny', noise=True).render(
        static(pos), 0.0, np.random.default_rng(0))
    cam = model('mavic3e', 'night', noise=True)
    night, mask = cam.render(static(pos), 0.0, np.random.default_rng(0), return_mask=True)
    assert night.mean() < 0.3 * sunny.mean()
    x0, y0, x1, y1 = bbox(mask).astype(int) + np.array([0, 0, 1, 1])
    led = np.argmax(get_drone('mavic3e').led_color)
    assert night[y0:y1 + 1, x0:x1 + 1, led].max() > 200  # saturated LED blobs
    assert cam.exposure_s == pytest.approx(1 / CAMERA_CFG['fps'])  # pushed to the cap
    assert cam.gain > 1


def test_dusk_silhouette_darker_than_sky():
    cam = model('m350rtk', 'dusk')
    img, mask = mask_of(cam, static((0.0, 10.0, 2.5)))
    lum = img.astype(float).mean(2)
    ring = cv2.dilate(mask.astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool) & ~mask
    assert lum[mask].mean() < 0.5 * lum[ring].mean()


def test_motion_blur_elongates_along_motion():
    pos, vel = (0.0, 10.0, 1.0), np.array([15.0, 0.0, 0.0])
    cam = model('m350rtk', 'dusk', blur=True)  # dusk: exposure at the frame-period cap
    _, still = mask_of(cam, static(pos))
    _, blurred = mask_of(cam, moving(pos, vel))
    expected_px = cam.calib.fx * vel[0] / pos[1] * cam.exposure_s
    (bx0, by0, bx1, by1), (sx0, sy0, sx1, sy1) = bbox(blurred), bbox(still)
    assert (bx1 - bx0) - (sx1 - sx0) > 0.7 * expected_px
    assert abs((by1 - by0) - (sy1 - sy0)) <= 1.0
    ys, xs = np.nonzero(blurred)  # centred on the mid-exposure position
    assert abs(xs.mean() - project(cam, pos)[0, 0]) < 1.5


def test_deterministic_given_seed():
    cam = model('mavic3e', 'cloudy', blur=True, noise=True)
    fn = moving((1.0, 9.0, 1.0), (4.0, -1.0, 0.5))
    a = cam.render(fn, 0.3, np.random.default_rng(7))
    b = cam.render(fn, 0.3, np.random.default_rng(7))
    c = cam.render(fn, 0.3, np.random.default_rng(8))
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    fresh = CameraModel(cam.calib, C2P, build_scene('playground', SCENES), 'cloudy',
                        get_drone('mavic3e'), clean_cfg(True, True))
    assert np.array_equal(a, fresh.render(fn, 0.3, np.random.default_rng(7)))


@pytest.mark.parametrize('pos', [(0.0, -8.0, 0.0),  # behind the camera
                                 (40.0, 3.0, 0.0),  # far outside the field of view
                                 (0.0, 0.02, 0.0),  # straddling the camera plane: no error
                                 (0.0, 20.0, 60.0)])  # above the image
def test_out_of_view_is_empty(pos):
    cam = model('m350rtk')
    img, mask = mask_of(cam, static(pos))
    if pos[1] < 0.1:  # straddling: only what lies beyond the near plane may be drawn
        return
    assert not mask.any()
    if pos[1] < 0 or abs(pos[0]) > 20:  # nothing drawn at all
        empty = cam.render(static((0.0, -50.0, 0.0)), 0.0, np.random.default_rng(0))
        assert np.array_equal(img, empty)


def test_partly_outside_and_rooftop_walls():
    cam = model('m350rtk', scene='rooftop')
    # the drone cut by the left image border: rendered, mask touches the border
    uv_left = np.array([[0.0, cam.calib.cy]])
    ray = cv2.undistortPoints(uv_left.reshape(-1, 1, 2), cam.K, cam.D).reshape(2)
    pos = (ray[0] * 8.0, 8.0, 0.0)
    _, mask = mask_of(cam, static(pos))
    assert mask.any() and mask[:, 0].any()
    # building walls are visible from the roof: pixels at finite depth above the horizon
    up = cam.rays[..., 2] > 0
    assert (np.isfinite(cam.bg_depth) & up).mean() > 0.05


# ----------------------------------------------------------------------------- parts
def test_lens_project_validity_and_rays():
    lens = Lens(FULL.scaled(320, 180), C2P, CAMERA_CFG)
    pts = np.array([[0.5, 8.0, 0.3], [-4.0, 6.0, -1.0], [0.0, -8.0, 0.0], [0.0, 0.01, 0.0],
                    [60.0, 1.0, 0.0]])
    uv, z, ok = lens.project(pts)
    assert ok.tolist() == [True, True, False, False, False]  # behind, near plane, off-lens
    assert np.allclose(uv[ok], project(lens, pts[ok]), atol=1e-9)
    assert np.allclose(z, pts[:, 1])  # level camera facing +y: depth = northing
    assert np.allclose(np.linalg.norm(lens.rays, axis=-1), 1.0)
    # the ray of a pixel projects back onto that pixel
    px = [(17, 33), (160, 90), (300, 170)]
    back = project(lens, np.stack([lens.rays[v, u] * 5.0 for u, v in px]))
    assert np.allclose(back, np.array(px, np.float64), atol=1e-3)


def test_exposure_auto_and_capped():
    sunny = Exposure(CAMERA_CFG['lighting']['sunny'], CAMERA_CFG)
    ref = CAMERA_CFG['exposure']['reference_exposure_s']
    assert sunny.exposure_s == pytest.approx(ref) and sunny.gain == 1.0
    night = Exposure(CAMERA_CFG['lighting']['night'], CAMERA_CFG)
    assert night.exposure_s == pytest.approx(1 / CAMERA_CFG['fps'])
    assert night.gain == CAMERA_CFG['exposure']['max_gain']  # under-exposed beyond the cap
    assert night.emit_scale > sunny.emit_scale and night.refl_scale < sunny.refl_scale
    up, down = sunny.irradiance(np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]))
    light = CAMERA_CFG['lighting']['sunny']
    assert down == pytest.approx(light['ambient'])  # facing away from the sun: ambient
    assert up == pytest.approx(light['ambient']
                               + light['sun'] * np.sin(np.radians(light['sun_elevation_deg'])))


def test_sensor_tone_curve_and_noise():
    noise = dict(CAMERA_CFG['noise'], enabled=False)
    sensor = Sensor(noise, 1.0, np.random.default_rng(0))
    lin = np.array([[[0.0, 0.5, 1.0], [2.0, -1.0, 0.18]]], np.float32)
    img = sensor.capture(lin.copy(), np.random.default_rng(0))
    assert img.dtype == np.uint8
    assert img.tolist() == [[[0, 188, 255], [255, 0, 118]]]  # saturation, sRGB tone curve
    noisy = Sensor(CAMERA_CFG['noise'], 4.0, np.random.default_rng(0))
    flat = np.full((40, 40, 3), 0.2, np.float32)
    a = noisy.capture(flat.copy(), np.random.default_rng(1)).astype(float)
    b = noisy.capture(flat.copy(), np.random.default_rng(1)).astype(float)
    assert np.array_equal(a, b) and a.std() > 1.0 and abs(a.mean() - 124) < 3
    c = srgb_to_linear(np.arange(256))
    assert np.allclose(linear_to_srgb(c) * 255, np.arange(256), atol=1e-6)
