"""Radar v2: chirp range limit, FFT-bin quantisation, angle grid and noise floor, antenna
gain pattern, Doppler wrap on the bins, static clutter removal, scene clutter (ground,
buildings, vegetation), movers and sidelobes."""
from pathlib import Path

import numpy as np
import pytest
from _radar_factory import only_drone, radar_model
from mmengine import Config

from srcf_uav_converters.simulator import rig
from srcf_uav_converters.simulator.movers import MoverState
from srcf_uav_converters.simulator.radar import LABEL_IDS
from srcf_uav_converters.simulator.radar_measurement import (Measurement, chirp_max_range_m,
                                                             doppler_res_mps, gain_pattern_db,
                                                             max_range_m, v_max_mps, wrap_doppler)
from srcf_uav_converters.simulator.state import DroneState

ROOT = Path(__file__).resolve().parents[2]
R_MAX_SENSORS_MD = 36.9   # 0.8 fs c / (2 slope) for 256 samples, 5 Msps, 0.18 m


@pytest.fixture(scope='module')
def cfg():
    return Config.fromfile(str(ROOT / 'configs/simulator/uav_sim_small.py')).to_dict()


def model(cfg, rc, scene='playground', drone='m350rtk'):
    return radar_model(cfg, rc, scene, drone)


def state(pos, vel=(0.0, 0.0, 0.0)):
    return DroneState(0.0, np.asarray(pos, float), np.asarray(vel, float), 0.0)


def radar_to_platform(cfg, p):
    T = rig.radar2platform(cfg['rig'])
    return T[:3, :3] @ np.asarray(p, float) + T[:3, 3]


def sweeps(m, st, n, seed=0, movers=None):
    rng = np.random.default_rng(seed)
    out = [m.sweep(st, rng, True, movers=movers) for _ in range(n)]
    return np.concatenate([o[0] for o in out]), np.concatenate([o[1] for o in out])


def test_r_max_from_chirp(cfg):
    rc = cfg['radar']
    assert chirp_max_range_m(rc) == pytest.approx(R_MAX_SENSORS_MD, abs=0.1)
    assert max_range_m(rc) == pytest.approx(chirp_max_range_m(rc))
    assert max_range_m(dict(rc, max_range_m=30.0)) == 30.0
    with pytest.raises(ValueError, match='R_max'):
        max_range_m(dict(rc, max_range_m=42.0))
    with pytest.raises(ValueError, match='R_max'):
        model(cfg, dict(rc, max_range_m=42.0))


def test_no_point_beyond_r_max(cfg):
    rc = dict(cfg['radar'], false_alarm_prob=0.01, static_clutter_removal=False)
    m = model(cfg, rc, scene='rooftop')
    # a drone just inside R_max: its ghosts lie beyond and must not appear
    pts, lab = sweeps(m, state(radar_to_platform(cfg, [0, 36.0, 2.0]), (0, 3, 0)), 20)
    r = np.linalg.norm(pts[:, :3], axis=1)
    assert len(r) > 100 and r.max() <= max_range_m(rc) + 1e-4


def test_range_and_doppler_on_bins(cfg):
    rc = dict(cfg['radar'], static_clutter_removal=False, false_alarm_prob=0.01)
    dr, dv = rc['range_res_m'], doppler_res_mps(rc)
    for factor in (1, 4):
        m = model(cfg, dict(rc, range_interp_factor=factor, doppler_interp_factor=factor))
        pts, _ = sweeps(m, state([3.0, 14.0, 2.0], (1.0, 2.3, 0.4)), 10)
        kr = np.linalg.norm(pts[:, :3].astype(np.float64), axis=1) / (dr / factor)
        kv = pts[:, 3] / (dv / factor)
        assert len(pts) > 50
        assert np.abs(kr - np.round(kr)).max() < 2e-3
        assert np.abs(kv - np.round(kv)).max() < 2e-3
        assert np.all(np.abs(pts[:, 3]) <= v_max_mps(rc) + 1e-4)


def test_angles_on_fft_grid(cfg):
    rc = dict(cfg['radar'], static_clutter_removal=False)
    m = model(cfg, rc, scene='rooftop')
    pts, _ = sweeps(m, state([3.0, 14.0, 2.0], (1.0, 2.3, 0.4)), 5)
    p = pts[:, :3].astype(np.float64)
    r = np.linalg.norm(p, axis=1)
    for col, n in ((0, rc['angle_fft_size'][0]), (2, rc['angle_fft_size'][1])):
        k = p[:, col] / r / (2.0 / n)
        assert np.abs(k - np.round(k)).max() < 5e-3


def test_doppler_wraps_on_bins(cfg):
    rc = only_drone(cfg['radar'], static_clutter_removal=False)
    vmax, dv = v_max_mps(rc), doppler_res_mps(rc)
    m = model(cfg, rc)
    pos = radar_to_platform(cfg, [0.0, 10.0, 0.0])
    u = (pos - m.origin) / np.linalg.norm(pos - m.origin)
    pts, _ = sweeps(m, state(pos, u * (vmax + 1.0)), 20)
    want = wrap_doppler(np.round(wrap_doppler(vmax + 1.0, vmax) / dv) * dv, vmax)
    assert len(pts) and want < 0 and np.allclose(pts[:, 3], want, atol=1e-4)


def test_angle_noise_has_floor(cfg):
    rc = dict(cfg['radar'], quantise=False)
    meas = Measurement(rc)
    floor = np.radians(rc['angle_noise_floor_deg'][0])
    # very high SNR: the SNR term vanishes, the floor remains
    sig = meas.angle_sigma(np.array([1e9, 10 ** 1.5]))
    assert sig[0, 0] == pytest.approx(floor) and sig[0, 1] > floor
    n = 4000
    rng = np.random.default_rng(0)
    z = np.zeros(n)
    _, az, el, _ = meas(np.full(n, 10.0), z, z, z, np.full(n, 1e9), rng)
    assert np.std(az) == pytest.approx(floor, rel=0.1)
    assert np.std(el) == pytest.approx(np.radians(rc['angle_noise_floor_deg'][1]), rel=0.1)


def test_gain_pattern_lowers_snr_off_boresight(cfg):
    rc = cfg['radar']
    g = gain_pattern_db(rc, np.radians([0.0, 20.0, 40.0, 55.0]), np.zeros(4))
    assert g[0] == 0.0 and np.all(np.diff(g) < 0)
    assert gain_pattern_db(rc, 0.0, np.radians(40.0)) < 0
    # end to end: the same drone at the same range, boresight vs 50 deg azimuth
    m = model(cfg, only_drone(rc, noise=False, static_clutter_removal=False))
    snr = []
    for az in (0.0, np.radians(50.0)):
        p = radar_to_platform(cfg, [10.0 * np.sin(az), 10.0 * np.cos(az), 0.0])
        pts, _ = sweeps(m, state(p, (0, 2, 0)), 300, seed=1)
        snr.append(pts[:, 4].mean())
    loss = -float(gain_pattern_db(rc, np.radians(50.0), 0.0))
    assert snr[0] - snr[1] == pytest.approx(loss, abs=1.0)


def test_static_clutter_removal_drops_zero_doppler(cfg):
    rc = dict(cfg['radar'], false_alarm_prob=0.0, leakage=dict(cfg['radar']['leakage'],
                                                               prob=0.0))
    hover = state([2.0, 10.0, 2.0])
    on_pts, on_lab = sweeps(model(cfg, rc), hover, 30)
    off_pts, off_lab = sweeps(model(cfg, dict(rc, static_clutter_removal=False)), hover, 30)
    dv = doppler_res_mps(rc)
    assert np.all(np.abs(on_pts[:, 3]) >= 0.5 * dv - 1e-4)   # the zero-Doppler bin is empty
    assert (on_lab == LABEL_IDS['body']).sum() == 0          # the hovering body too
    assert (off_lab == LABEL_IDS['body']).sum() > 20
    assert (off_lab == LABEL_IDS['ground']).sum() > 10 * (on_lab == LABEL_IDS['ground']).sum()
    assert (np.abs(off_pts[:, 3]) < 0.5 * dv).mean() > 0.5


def test_person_shows_with_its_doppler(cfg):
    rc = only_drone(cfg['radar'], noise=False)
    m = model(cfg, rc)
    speed = 1.5
    pos = radar_to_platform(cfg, [0.0, 12.0, 0.0])
    pos[2] = m.scene.ground_z + 0.9
    u = (pos - m.origin) / np.linalg.norm(pos - m.origin)
    person = MoverState('person', pos, u * speed, np.array([0.3, 0.5, 1.8]), 0.0, 0.0)
    far = state(radar_to_platform(cfg, [0.0, -10.0, 0.0]), (0, 2, 0))  # behind: unseen
    pts, lab = sweeps(m, far, 60, movers=[person])
    v = pts[lab == LABEL_IDS['person'], 3]
    assert len(v) > 60 and np.median(v) == pytest.approx(speed, abs=0.25)
    assert not np.isin(lab, [LABEL_IDS['body']]).any()
    # no movers: no person points
    _, lab0 = sweeps(m, far, 10)
    assert not (lab0 == LABEL_IDS['person']).any()


def test_rooftop_has_more_building_returns(cfg):
    for removal in (False, True):
        rc = dict(cfg['radar'], static_clutter_removal=removal)
        n = {}
        for scene in ('playground', 'rooftop'):
            _, lab = sweeps(model(cfg, rc, scene=scene), state([3.0, 14.0, 2.0], (1, 2, 0)), 20)
            n[scene] = (lab == LABEL_IDS['building']).sum()
        assert n['rooftop'] >= n['playground']
        if not removal:   # the playground's mast and scoreboard against the roof's walls
            assert n['rooftop'] > 20 * 20 and n['rooftop'] > 10 * n['playground']


def test_sidelobes_of_strong_returns(cfg):
    rc = dict(only_drone(cfg['radar'], static_clutter_removal=False),
              sidelobes=dict(cfg['radar']['sidelobes'], enable=True))
    m = model(cfg, rc)
    pts, lab = sweeps(m, state(radar_to_platform(cfg, [0.0, 3.0, 0.0]), (0, 2, 0)), 50)
    side, body = pts[lab == LABEL_IDS['sidelobe']], pts[lab == LABEL_IDS['body']]
    assert len(side) > 0 and np.median(side[:, 4]) < np.median(body[:, 4])
    # weak drone far away (about 1 dB less 13 dB): no sidelobe
    m = model(cfg, rc, drone='mavic3e')
    _, lab = sweeps(m, state(radar_to_platform(cfg, [0.0, 30.0, 0.0]), (0, 2, 0)), 50)
    assert not (lab == LABEL_IDS['sidelobe']).any()


def test_vegetation_sways_out_of_the_zero_bin(cfg):
    rc = dict(cfg['radar'], false_alarm_prob=0.0)
    m = model(cfg, rc)
    assert (m.static_lab == LABEL_IDS['vegetation']).sum() > 0
    pts, lab = sweeps(m, state([3.0, 14.0, 2.0], (1, 2, 0)), 100)
    veg = pts[lab == LABEL_IDS['vegetation']]
    assert len(veg) > 0 and np.all(np.abs(veg[:, 3]) >= 0.5 * doppler_res_mps(rc) - 1e-4)
