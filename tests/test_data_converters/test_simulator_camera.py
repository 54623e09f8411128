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


# ----------------------------------------------------------------------------- camera v2
def lum_ring(img, mask, ring_px=9):
    """Mean luminance of the drone pixels and of a ring of surrounding pixels."""
    lum = img.astype(float).mean(2)
    ring = cv2.dilate(mask.astype(np.uint8), np.ones((ring_px, ring_px), np.uint8)).astype(
        bool) & ~mask
    return lum[mask].mean(), lum[ring].mean()


def test_night_darker_than_dusk_darker_than_cloudy():
    means = {}
    for light in ('cloudy', 'dusk', 'night'):
        for scene in ('playground', 'rooftop'):
            img = model('mavic3e', light, scene=scene, noise=True).render(
                static((0.5, 8.0, 0.8)), 0.0, np.random.default_rng(0))
            means[light, scene] = img.mean()
        assert means[light, 'playground'] > 0  # rendered
    for scene in ('playground', 'rooftop'):
        assert means['night', scene] < 0.5 * means['dusk', scene] < 0.5 * means['cloudy', scene]


def test_exposure_cap_follows_the_sensor_frame_rate():
    """A 10 fps dataset is every third frame of the Kinect's 30 fps stream: exposure capped at
    1/30 s, not 1/10 s; the sensor's other modes (15 fps) cap at theirs; no 10 fps mode."""
    night = CAMERA_CFG['lighting']['night']
    ten = Exposure(night, dict(CAMERA_CFG, fps=10.0))
    assert ten.exposure_s == pytest.approx(1 / 30)
    assert Exposure(night, dict(CAMERA_CFG, fps=10.0, sensor_fps=15.0)).exposure_s == \
        pytest.approx(1 / 15)
    # under-exposed at night: signal of a white surface well below the daylight one
    sunny = Exposure(CAMERA_CFG['lighting']['sunny'], dict(CAMERA_CFG, fps=10.0))
    assert ten.refl_scale < 0.35 * sunny.refl_scale
    with pytest.raises(ValueError, match='sensor_fps'):
        Exposure(night, dict(CAMERA_CFG, sensor_fps=10.0))


def _led_pixels(cam, state):
    """Projected pixels (M, 2) of the drone's LEDs and which are front (M,)."""
    dr = cam.drone_renderer
    uv, _, ok = cam.project(state.position + dr._leds_body @ state.body_to_platform().T)
    assert ok.all()
    return uv, dr._led_front


def _night_leds(t):
    cam = model('m350rtk', 'night', size=(640, 360))
    # nose east (+x, image right), seen from below: all four LEDs under the arms in view
    st = DroneState(t, np.array([0.0, 6.0, 1.5]), np.zeros(3), 0.0)
    img = cam.render(lambda _: st, t, np.random.default_rng(0))
    uv, front = _led_pixels(cam, st)
    # mean colour of a 5 x 5 window: the LED cores saturate, their glow keeps the colour
    px = np.stack([img[int(round(v)) - 2:int(round(v)) + 3, int(round(u)) - 2:int(round(u)) + 3]
                   .reshape(-1, 3).mean(0) for u, v in uv])
    return cam, px, front


def test_leds_front_red_rear_green():
    cam, _, _ = _night_leds(0.0)
    on = cam.drone_renderer.led_on
    t = next(t for t in np.arange(0, 2, 0.05) if on(t).all())  # rear lit
    _, px, front = _night_leds(float(t))
    assert front.sum() == 2 and (~front).sum() == 2
    assert np.all(px[front, 0] > 100) and np.all(px[front, 0] > px[front, 1] + 40)  # red
    assert np.all(px[~front, 1] > 100) and np.all(px[~front, 1] > px[~front, 0] + 40)  # green


def test_leds_blink():
    """The rear (status) LEDs blink: frames where they are off; the front ones stay lit."""
    cam, _, _ = _night_leds(0.0)
    on = cam.drone_renderer.led_on
    ts = np.arange(0, 2, 0.05)
    t_on = next(t for t in ts if on(t).all())
    t_off = next(t for t in ts if not on(t).all())
    _, px_on, front = _night_leds(float(t_on))
    _, px_off, _ = _night_leds(float(t_off))
    assert np.all(px_off[~front, 1] < 0.3 * px_on[~front, 1])  # rear off
    assert np.allclose(px_off[front], px_on[front], atol=3)  # front solid


@pytest.mark.parametrize('pos', [(0.5, 8.0, 1.5),  # against the night sky
                                 (0.5, 8.0, -0.8)])  # against the ground
def test_night_body_not_brighter_than_surroundings(pos):
    """Without its LEDs the drone at night is no brighter than what surrounds it (sensors.md:
    at night the drone shows mainly its LEDs)."""
    cfg = clean_cfg()
    for key in ('default', 'm350rtk', 'mavic3e'):
        cfg['drone'][key] = dict(cfg['drone'][key], led_radiance=0.0)
    for drone in ('mavic3e', 'm350rtk'):
        cam = CameraModel(FULL.scaled(640, 360), C2P, build_scene('playground', SCENES),
                          'night', get_drone(drone), cfg)
        img, mask = cam.render(static(pos), 0.0, np.random.default_rng(0), return_mask=True)
        body, ring = lum_ring(img, mask)
        assert mask.sum() > 20 and body <= ring + 1.0


def _mover(kind, pos, size, yaw=0.0, ident=0):
    from srcf_uav_converters.simulator.movers import MoverState
    return MoverState(kind, np.asarray(pos, np.float64), np.zeros(3),
                      np.asarray(size, np.float64), -10.0, yaw, ident)


def test_movers_render_into_the_image():
    """A bird (dark, wings beating: its outline changes) and a person (a box) change the
    frame where they project; a nearer person hides the drone behind it."""
    cam = model('mavic3e', 'sunny', size=(640, 360))
    far = static((0.0, -50.0, 0.0))  # the drone out of view
    base = cam.render(far, 0.0, np.random.default_rng(0)).astype(int)
    bird = _mover('bird', (-2.0, 12.0, 2.0), (0.35, 0.65, 0.15))
    person = _mover('person', (3.0, 12.0, -0.6), (0.3, 0.5, 1.75), yaw=0.3)
    diffs = []
    for t in (0.0, 0.05):
        img = cam.render(far, t, np.random.default_rng(0), movers=[bird, person]).astype(int)
        diffs.append(np.abs(img - base).sum(2) > 30)
    for m in (bird, person):
        u, v = np.round(cam.project(m.position[None])[0][0]).astype(int)
        assert diffs[0][v - 2:v + 3, u - 2:u + 3].all()
        lum = img[v - 1:v + 2, u - 1:u + 2].mean()
        assert lum < base[v - 1:v + 2, u - 1:u + 2].mean()  # dark against sky / grass
    assert (diffs[0] != diffs[1]).sum() > 3  # wing beat
    # a person between the camera and the drone (on the same ray) hides it
    near = _mover('person', (1.5, 6.0, -0.6), (0.3, 0.5, 1.75))
    _, mask = cam.render(static((3.0, 12.0, -1.2)), 0.0, np.random.default_rng(0),
                         return_mask=True)
    _, hidden = cam.render(static((3.0, 12.0, -1.2)), 0.0, np.random.default_rng(0),
                           return_mask=True, movers=[near])
    assert mask.sum() > 15 and hidden.sum() < 0.3 * mask.sum()


def test_building_occludes_the_drone():
    """A wall between the camera and the drone hides it, wholly or in part."""
    from srcf_uav_converters.simulator.scene import Building, Scene
    wall = Scene('rooftop', -1.5, 0.5, (120, 118, 112),
                 [Building((0.0, 10.0, -1.5, 5.0, 11.0, 5.0), (150, 140, 130), 0.6)])
    cam = CameraModel(FULL.scaled(640, 360), C2P, wall, 'sunny', get_drone('m350rtk'),
                      clean_cfg())
    free = model('m350rtk', 'sunny', size=(640, 360))
    for x, lo, hi in ((3.0, 0.0, 0.0),  # wholly behind the wall
                      (0.0, 0.3, 0.7),  # half behind its edge
                      (-3.0, 0.95, 1.0)):  # beside it
        pos = (x, 15.0, 0.5)
        n_free = mask_of(free, static(pos))[1].sum()
        n = mask_of(cam, static(pos))[1].sum()
        assert n_free > 50 and lo <= n / n_free <= hi, (x, n, n_free)
