"""End to end: simulator -> raw recording -> converter -> info files -> dataset sample.

One small simulated recording (M350, sunny, noise-free radar so that points can be traced)
goes through the same path as real data; the checks compare what comes out of the dataset
with the simulator's truth (``sim_truth.npz``).
"""
from pathlib import Path

import cv2
import mmengine
import numpy as np
import pytest
from mmengine import Config
from mmengine.registry import init_default_scope

from srcf_uav.recording import Recording, list_recordings
from srcf_uav_converters import simulate, uav_converter
from srcf_uav_converters.converter_config import load_config
from srcf_uav_converters.drones import get_drone
from srcf_uav_converters.sample_geometry import points_in_box
from srcf_uav_converters.simulator.camera import CameraModel
from srcf_uav_converters.simulator.scene import build_scene
from srcf_uav_converters.simulator.state import DroneState

ROOT = Path(__file__).resolve().parents[2]
SIM_CONFIG = ROOT / 'configs/simulator/uav_sim_small.py'
DATA_CONFIG = ROOT / 'configs/_base_/datasets/uav_radar_camera.py'
WIDTH, HEIGHT = 480, 270


@pytest.fixture(scope='module')
def converted(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('e2e')
    simulate.main(['--config', str(SIM_CONFIG), '--out-dir', str(tmp / 'recordings'),
                   '--seed', '3', '--num-recordings', '1', '--duration-s', '6',
                   '--cfg-options', f'image_size=({WIDTH},{HEIGHT})', 'camera_fps=10.0',
                   "drone_list=['m350rtk']", 'radar.noise=False',
                   'hide_clock_offset=False'])   # the clock is tests/.../test_clock_align.py's
    # the drivers' latencies of the simulator (stamp = capture + latency + jitter; the
    # truth and the content are at the capture time) compensated by the converter
    sim = Config.fromfile(str(SIM_CONFIG))
    cfg = load_config(options=dict(
        show_progress=False, split_ratios=dict(train=1.0, val=0.0, test=0.0),
        sensor_latency_s=dict(camera=sim.camera_latency_s, radar=sim.radar_latency_s)))
    uav_converter.convert(tmp / 'recordings', tmp, 'uav', cfg, verbose=False)
    rec = Recording(list_recordings(tmp / 'recordings')[0])
    truth = np.load(rec.root / 'sim_truth.npz')
    infos = mmengine.load(str(tmp / 'uav_infos_train.pkl'))
    assert len(infos['data_list']) > 10
    return tmp, rec, truth, infos


def _truth_at(truth, key_ns):
    i = int(np.flatnonzero(truth['camera_stamp_ns'] == key_ns)[0])
    return i, truth['position'][i], truth['velocity'][i], float(truth['yaw'][i])


def _conv_dt(infos, sample, sweep):
    """dt of a stacked sweep as the converter computes it (stamps less the latencies)."""
    lat = infos['metainfo']['converter_cfg']['sensor_latency_s']
    return ((sweep['timestamp_ns'] - sample['timestamp_ns']) / 1e9
            - lat['radar'] + lat['camera'])


def _dataset(tmp):
    """The config's training dataset over ``tmp`` with GT loaded and the deterministic test
    augmentation (resize + centred crop), as the browse tool builds it."""
    from mmdet3d.registry import DATASETS

    import srcf_uav  # noqa: F401  (registers the dataset and transforms)
    cfg = Config.fromfile(str(DATA_CONFIG))
    init_default_scope('mmdet3d')
    pipeline = [cfg.img_aug_test if t['type'] == 'UAVImageAug3D' else t
                for t in cfg.train_pipeline]
    ds = dict(cfg.train_dataloader.dataset, data_root=str(tmp) + '/', pipeline=pipeline,
              filter_empty_gt=False)
    return DATASETS.build(ds)


def test_gt_box_matches_simulated_truth(converted):
    """recording -> infos -> dataset sample gives back the simulated drone within RTK
    precision (1 cm horizontal, 1.5 cm vertical per fix; 3 sigma plus interpolation)."""
    tmp, rec, truth, infos = converted
    dataset = _dataset(tmp)
    spec = get_drone('m350rtk')
    errs_h, errs_v, errs_yaw, errs_v_xy = [], [], [], []
    for idx in range(len(dataset)):
        sample = dataset[idx]['data_samples']
        key_ns = int(sample.metainfo['token'].rsplit('_', 1)[1])
        _, pos, vel, yaw = _truth_at(truth, key_ns)
        box = sample.gt_instances_3d.bboxes_3d.tensor.numpy()
        assert box.shape == (1, 9)
        centre = box[0, :3] + [0, 0, box[0, 5] / 2]       # bottom centre -> body centre
        errs_h.append(np.linalg.norm(centre[:2] - pos[:2]))
        errs_v.append(abs(centre[2] - pos[2]))
        errs_yaw.append(abs(np.angle(np.exp(1j * (box[0, 6] - yaw)))))
        errs_v_xy.append(np.linalg.norm(box[0, 7:9] - vel[:2]))
        np.testing.assert_allclose(box[0, 3:6], spec.size_lwh, atol=1e-6)
    # GPSLevel drop-outs degrade some fixes; the converter drops rows below level 5, so
    # every kept sample must be at RTK precision
    assert np.percentile(errs_h, 95) < 0.04 and max(errs_h) < 0.06, max(errs_h)
    assert np.percentile(errs_v, 95) < 0.05 and max(errs_v) < 0.08, max(errs_v)
    assert max(errs_yaw) < np.radians(2.0)
    assert np.median(errs_v_xy) < 0.1


def test_radar_point_on_drone_lands_in_box(converted):
    """A (noise-free) body return simulated in the radar frame comes out, after the
    radar -> platform change, at the drone's box moved back to that sweep's time."""
    tmp, rec, truth, infos = converted
    body = list(truth['radar_label_names']).index('body')
    sweep_ns = truth['radar_stamp_ns']
    hits = checked = 0
    for s in infos['data_list']:
        inst = s['instances'][0]
        pts = np.fromfile(tmp / s['radar']['points_path'], '<f4').reshape(-1, 6)
        newest = s['radar']['sweeps'][0]
        # the sweep's stamp, exact, from its file name (<utc_ns>.bin)
        j = int(np.flatnonzero(sweep_ns == int(Path(newest['data_path']).stem))[0])
        if truth['radar_label_counts'][j, body] == 0:
            continue
        checked += 1
        # the converter's dt: stamps less the configured latencies (the jitter remains)
        sweep_pts = pts[np.abs(pts[:, 5] - _conv_dt(infos, s, newest)) < 1e-4]
        # the true dt between the captures
        dt = float(truth['radar_t'][j] - truth['t'][_truth_at(truth, s['timestamp_ns'])[0]])
        # where the drone was at that sweep (truth), in the platform frame
        drone_at_sweep = truth['radar_position'][j]
        x, y, z, l, w, h, yaw = inst['bbox_3d']
        box_then = [drone_at_sweep[0], drone_at_sweep[1], drone_at_sweep[2] - h / 2, l, w, h,
                    yaw]
        # scatterers lie in the tilted body; the GT box is yaw-only, so allow for the tilt
        i = int(np.argmin(np.abs(truth['t'] - truth['radar_t'][j])))
        tilt = max(abs(float(truth['pitch'][i])), abs(float(truth['roll'][i])))
        margin = 0.05 + max(l, w) / 2 * np.sin(tilt)
        inside = points_in_box(sweep_pts[:, :3], box_then, margin=margin)
        hits += bool(inside.any())
        # and the key-time box is that position carried on by the velocity for -dt
        v = np.array(inst['velocity'] + [inst['velocity_z']])
        assert np.linalg.norm(np.array([x, y, z + h / 2]) - (drone_at_sweep - v * dt)) < 0.05
    assert checked > 5 and hits == checked


def test_projected_box_lands_on_rendered_drone(converted):
    """The info's 2D box (3D box projected with the pinhole K of the undistorted image) lands
    on the drone's pixels in the rendered (distorted) frame once undistorted, and in the
    dataset's augmented 320x832 key image it frames a patch darker than the sunny sky."""
    tmp, rec, truth, infos = converted
    sim_cfg = Config.fromfile(str(SIM_CONFIG))
    cam = rec.calib.camera
    spec = get_drone(rec.meta.drone_model)
    model = CameraModel(cam, rec.calib.cam2platform, build_scene(rec.meta.scene,
                                                                 sim_cfg.scenes),
                        rec.meta.lighting, spec, dict(sim_cfg.camera, fps=rec.meta.camera_fps))
    map1, map2 = cv2.initUndistortRectifyMap(cam.K, cam.dist_coeffs, None, cam.K,
                                             (cam.width, cam.height), cv2.CV_32FC1)
    ious = []
    for s in infos['data_list']:
        key_ns = int(s['token'].rsplit('_', 1)[1])
        i, pos, vel, yaw = _truth_at(truth, key_ns)
        state = DroneState(t=key_ns * 1e-9, position=pos, velocity=np.zeros(3), yaw=yaw,
                           pitch=float(truth['pitch'][i]), roll=float(truth['roll'][i]))
        _, mask = model.render(lambda t: state, key_ns * 1e-9, np.random.default_rng(0),
                               return_mask=True)
        und = cv2.remap(mask.astype(np.uint8) * 255, map1, map2, cv2.INTER_LINEAR) > 127
        if und.sum() < 30:
            continue
        ys, xs = np.nonzero(und)
        m = np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], float)
        b = np.array(s['instances'][0]['bbox'])
        inter = np.prod(np.clip(np.minimum(m[2:], b[2:]) - np.maximum(m[:2], b[:2]), 0, None))
        ious.append(inter / (np.prod(m[2:] - m[:2]) + np.prod(b[2:] - b[:2]) - inter))
    assert len(ious) > 5
    assert np.median(ious) > 0.6 and min(ious) > 0.4, ious

    dataset = _dataset(tmp)
    darker = 0
    n = 0
    for idx in range(len(dataset)):
        out = dataset[idx]
        sample = out['data_samples']
        img = out['inputs']['img'][0].numpy().astype(np.float32).mean(0)    # key frame, (H, W)
        x1, y1, x2, y2 = sample.gt_instances.bboxes.numpy()[0]
        if (x2 - x1) * (y2 - y1) < 16 or x1 < 4 or y1 < 4 or x2 > img.shape[1] - 4 \
                or y2 > img.shape[0] - 4:
            continue
        n += 1
        xi1, yi1, xi2, yi2 = int(x1), int(y1), int(np.ceil(x2)), int(np.ceil(y2))
        inside = img[yi1:yi2, xi1:xi2].mean()
        ring = img[yi1 - 4:yi2 + 4, xi1 - 4:xi2 + 4]
        ring_mean = (ring.sum() - img[yi1:yi2, xi1:xi2].sum()) / (ring.size - (yi2 - yi1)
                                                                  * (xi2 - xi1))
        darker += inside < ring_mean - 5
    assert n > 5 and darker >= 0.8 * n, (darker, n)


def test_doppler_carries_the_drone_velocity(converted):
    """Velocity from Doppler: a body return's v_r in the converted points equals the GT
    velocity projected on the line of sight from the radar, aliased at v_max."""
    from srcf_uav_converters.simulator.radar import v_max_mps, wrap_doppler
    tmp, rec, truth, infos = converted
    vmax = v_max_mps(Config.fromfile(str(SIM_CONFIG)).radar)
    radar_origin = rec.calib.radar2platform[:3, 3]
    body = list(truth['radar_label_names']).index('body')
    matched = checked = 0
    for s in infos['data_list']:
        newest = s['radar']['sweeps'][0]
        j = int(np.flatnonzero(truth['radar_stamp_ns'] == int(Path(newest['data_path']).stem))[0])
        if truth['radar_label_counts'][j, body] == 0:
            continue
        checked += 1
        pts = np.fromfile(tmp / s['radar']['points_path'], '<f4').reshape(-1, 6)
        pts = pts[np.abs(pts[:, 5] - _conv_dt(infos, s, newest)) < 1e-4]
        los = pts[:, :3] - radar_origin
        los /= np.linalg.norm(los, axis=1, keepdims=True)
        expect = wrap_doppler(los @ truth['radar_velocity'][j], vmax)
        # body points (not micro-Doppler, not ghosts) have exactly the aliased radial velocity
        matched += bool(np.any(np.abs(pts[:, 4] - expect) < 1e-3))
    assert checked > 5 and matched == checked


def test_night_hides_the_drone_body_from_the_camera():
    """The camera half of 'radar helps at night': the same drone at the same place stands
    out from the background far less at night (contrast-to-noise of its pixels)."""
    from srcf_uav_converters.simulator import rig
    sim_cfg = Config.fromfile(str(SIM_CONFIG))
    cam = rig.camera_calib(sim_cfg.rig, 320, 180)
    c2p = rig.cam2platform(sim_cfg.rig, 0.0)
    scene = build_scene('playground', sim_cfg.scenes)
    drone = get_drone('m350rtk')
    here = DroneState(t=0.0, position=np.array([1.0, 12.0, 1.0]), velocity=np.zeros(3), yaw=0.3)
    away = DroneState(t=0.0, position=np.array([0.0, -50.0, 1.0]), velocity=np.zeros(3), yaw=0.3)

    def cnr(lighting):
        model = CameraModel(cam, c2p, scene, lighting, drone,
                            dict(sim_cfg.camera, fps=10.0), seed=1)
        img, mask = model.render(lambda t: here, 0.0, np.random.default_rng(5), return_mask=True)
        bg = model.render(lambda t: away, 0.0, np.random.default_rng(5))
        bg2 = model.render(lambda t: away, 0.0, np.random.default_rng(6))
        diff = img.astype(np.float32) - bg.astype(np.float32)
        noise = (bg.astype(np.float32) - bg2.astype(np.float32)).std() / np.sqrt(2)
        assert mask.sum() > 20
        return np.abs(diff[mask]).mean() / max(noise, 1e-3)

    assert cnr('sunny') > 3.0 * cnr('night')
