"""The simulator CLI: a tiny run writes valid recordings, deterministic by seed."""
import hashlib
from pathlib import Path

import numpy as np

from srcf_uav.recording import Recording, list_recordings
from srcf_uav_converters import simulate
from srcf_uav_converters.dji_log_reader import read_flight_log
from srcf_uav_converters.geo import PlatformFrame

ROOT = Path(__file__).resolve().parents[2]
CONFIG = str(ROOT / 'configs/simulator/uav_sim_small.py')
TINY = ['--num-recordings', '1', '--duration-s', '1.5',
        '--cfg-options', 'image_size=(96,54)', 'camera_fps=4.0']


def run(out, seed=0, extra=()):
    return simulate.main(['--config', CONFIG, '--out-dir', str(out), '--seed', str(seed),
                          *TINY, *extra])


def digest(root: Path):
    h = {}
    for p in sorted(root.rglob('*')):
        if p.is_file():
            h[str(p.relative_to(root))] = hashlib.sha256(p.read_bytes()).hexdigest()
    return h


def test_tiny_run_valid_and_deterministic(tmp_path):
    res = run(tmp_path / 'a')
    run(tmp_path / 'b')
    run(tmp_path / 'c', seed=1)
    assert digest(tmp_path / 'a') == digest(tmp_path / 'b')
    assert digest(tmp_path / 'a') != digest(tmp_path / 'c')

    recs = list_recordings(tmp_path / 'a')
    assert len(recs) == 1 and res[0]['name'] == recs[0].name
    rec = Recording(recs[0])
    m = rec.meta
    assert (m.scene, m.lighting, m.drone_model, m.camera_pitch_deg) == (
        'playground', 'sunny', 'mavic3e', 0.0)
    # the small config hides a non-zero offset (the converter estimates it)
    assert m.clock_offset_s is None and m.extra['true_clock_offset_s'] != 0
    cam = rec.camera_stamps()
    rad = rec.radar_stamps()
    truth = np.load(rec.root / 'sim_truth.npz')
    assert len(cam) == 6 and len(rad) == 30 - int(np.sum(~truth['radar_written']))
    assert len(truth['radar_stamp_ns']) == 30  # 1.5 s at 4 fps / 20 Hz
    # the camera captures from a whole second; its stamps arrive a latency later
    cap = truth['camera_capture_ns']
    assert cap[0] % 10 ** 9 == 0 and np.all(cam > cap)
    img = rec.read_image(cam[0])
    assert img.shape == (54, 96, 3)
    assert rec.calib.camera.width == 96
    for s in rad:
        pts = rec.read_radar(s)
        assert pts.shape[1] == 6 and len(pts) <= 500
    jit = np.diff(truth['radar_stamp_ns']) * 1e-9
    assert np.all(np.abs(jit - 1 / 20) < 0.02)

    assert np.allclose(truth['t'], cap * 1e-9, rtol=0, atol=1e-6)   # truth at the captures
    assert np.array_equal(truth['camera_stamp_ns'], cam)
    assert truth['position'].shape == (6, 3) and truth['radar_position'].shape == (30, 3)
    # the log, read back, agrees with the truth (RTK noise only)
    log = read_flight_log(rec.flight_log_path)
    o = rec.calib
    xyz = PlatformFrame(o.origin_lat, o.origin_lon, o.origin_alt).to_platform(
        log.lat, log.lon, log.alt)
    t_sensor = log.t - float(truth['clock_offset_s'])
    inside = (t_sensor >= truth['t'][0]) & (t_sensor <= truth['t'][-1])
    assert inside.sum() >= 2
    ref = np.stack([np.interp(t_sensor[inside], truth['radar_t'], truth['radar_position'][:, i])
                    for i in range(3)], axis=1)
    assert np.abs(xyz[inside] - ref).max() < 0.2


def test_combinations_cover_all():
    cfg = dict(scene_list=['playground', 'rooftop'],
               lighting_list=['sunny', 'cloudy', 'dusk', 'night'],
               drone_list=['mavic3e', 'm350rtk'], pitch_list=[0.0, 30.0])
    combos = [simulate.combination(cfg, i) for i in range(16)]
    assert len({(c['scene'], c['lighting'], c['drone']) for c in combos}) == 16
    for key in ('scene', 'lighting', 'drone'):
        for v in {c[key] for c in combos}:
            assert {c['pitch'] for c in combos if c[key] == v} == {0.0, 30.0}


def test_split_tag_and_name(tmp_path):
    res = simulate.main(['--config', CONFIG, '--out-dir', str(tmp_path), '--seed', '5',
                         '--split', 'val', *TINY])
    rec = Recording(list_recordings(tmp_path)[0])
    assert rec.meta.extra['split'] == 'val' and rec.root.name.startswith('val_sim000_')
    assert res[0]['name'] == rec.root.name


def test_hidden_clock_offset(tmp_path):
    run(tmp_path, extra=['hide_clock_offset=True', 'log.clock_offset_range_s=(0.1,0.2)'])
    rec = Recording(list_recordings(tmp_path)[0])
    assert rec.meta.clock_offset_s is None
    assert 0.1 <= rec.meta.extra['true_clock_offset_s'] <= 0.2


def test_stamps_are_capture_plus_latency_and_content_at_capture(tmp_path):
    """A ROS driver stamps on arrival: stamp = capture + latency + jitter (sigma); the
    truth (hence the rendered image and the radar returns) is at the capture time."""
    lat_c, lat_r, jit_r = 0.07, 0.03, 2e-3
    run(tmp_path, extra=[f'camera_latency_s={lat_c}', f'radar_latency_s={lat_r}',
                         'camera_jitter_s=0.0', f'radar_jitter_s={jit_r}'])
    rec = Recording(list_recordings(tmp_path)[0])
    truth = np.load(rec.root / 'sim_truth.npz')
    assert rec.meta.extra['camera_latency_s'] == lat_c
    d_cam = (truth['camera_stamp_ns'] - truth['camera_capture_ns']) * 1e-9
    assert np.allclose(d_cam, lat_c, atol=1e-9)
    d_rad = (truth['radar_stamp_ns'] - truth['radar_capture_ns']) * 1e-9
    assert abs(d_rad.mean() - lat_r) < 3 * jit_r and 0 < d_rad.std() < 3 * jit_r
    assert np.all(d_rad >= 0)
    # captures on a regular clock, the truth evaluated there
    assert np.allclose(np.diff(truth['camera_capture_ns']) * 1e-9, 1 / 4.0, atol=1e-9)
    assert np.allclose(truth['t'], truth['camera_capture_ns'] * 1e-9, rtol=0, atol=1e-6)
    assert np.allclose(truth['radar_t'], truth['radar_capture_ns'] * 1e-9, rtol=0, atol=1e-6)
    assert np.array_equal(rec.camera_stamps(), truth['camera_stamp_ns'])


def test_empty_sweeps_are_not_written(tmp_path, monkeypatch):
    """The TI ROS 2 driver publishes only non-empty clouds: a sweep without points leaves
    no file (sim_truth.npz radar_written marks it) unless write_empty_sweeps. The radar and
    the camera are asked for the content at the capture times."""
    from srcf_uav_converters.simulator import camera as camera_mod
    asked = dict(radar=[], camera=[])

    class EveryThirdEmpty(simulate.RadarModel):
        def sweep(self, state, *args, **kwargs):
            asked['radar'].append(state.t)
            pts, lab = super().sweep(state, *args, **kwargs)
            if len(asked['radar']) % 3 == 0:
                return pts[:0], lab[:0]
            return pts, lab

    class Recorded(camera_mod.CameraModel):
        def render(self, state_at, t, *args, **kwargs):
            asked['camera'].append(t)
            return super().render(state_at, t, *args, **kwargs)

    monkeypatch.setattr(simulate, 'RadarModel', EveryThirdEmpty)
    monkeypatch.setattr(camera_mod, 'CameraModel', Recorded)
    run(tmp_path / 'a')
    ra = Recording(list_recordings(tmp_path / 'a')[0])
    ta = np.load(ra.root / 'sim_truth.npz')
    written = ta['radar_written']
    assert np.array_equal(np.flatnonzero(~written), np.arange(2, len(written), 3))
    assert np.array_equal(ra.radar_stamps(), ta['radar_stamp_ns'][written])
    assert np.allclose(asked['radar'], ta['radar_capture_ns'] * 1e-9, rtol=0, atol=1e-6)
    assert np.allclose(asked['camera'], ta['camera_capture_ns'] * 1e-9, rtol=0, atol=1e-6)
    assert not np.allclose(asked['camera'], ta['camera_stamp_ns'] * 1e-9, rtol=0, atol=1e-3)
    asked['radar'].clear()
    run(tmp_path / 'b', extra=['write_empty_sweeps=True'])
    rb = Recording(list_recordings(tmp_path / 'b')[0])
    assert len(rb.radar_stamps()) == len(ta['radar_stamp_ns'])
    assert len(rb.read_radar(int(ta['radar_stamp_ns'][2]))) == 0
