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
    assert m.clock_offset_s == m.extra['true_clock_offset_s']
    cam = rec.camera_stamps()
    rad = rec.radar_stamps()
    assert len(cam) == 6 and len(rad) == 30  # 1.5 s at 4 fps / 20 Hz
    assert cam[0] % 10 ** 9 == 0  # the recording starts on a whole second
    img = rec.read_image(cam[0])
    assert img.shape == (54, 96, 3)
    assert rec.calib.camera.width == 96
    for s in rad:
        pts = rec.read_radar(s)
        assert pts.shape[1] == 6 and len(pts) <= 500
    jit = np.diff(rad) * 1e-9
    assert np.all(np.abs(jit - 1 / 20) < 0.02)

    truth = np.load(rec.root / 'sim_truth.npz')
    assert np.allclose(truth['t'], cam * 1e-9)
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


def test_hidden_clock_offset(tmp_path):
    run(tmp_path, extra=['hide_clock_offset=True', 'log.clock_offset_range_s=(0.1,0.2)'])
    rec = Recording(list_recordings(tmp_path)[0])
    assert rec.meta.clock_offset_s is None
    assert 0.1 <= rec.meta.extra['true_clock_offset_s'] <= 0.2
