"""The TI IWR6843AOP model: link budget, detection, noise-free geometry, Doppler wrap,
clutter removal, ghosts, point cap, output format."""
import dataclasses
from pathlib import Path

import numpy as np
import pytest
from _radar_factory import only_drone, radar_model
from mmengine import Config

from srcf_uav.recording import transform_points
from srcf_uav_converters.drones import get_drone
from srcf_uav_converters.simulator import rig
from srcf_uav_converters.simulator.radar import (LABEL_IDS, RadarModel, detection_prob, max_range_m,
                                                 mean_snr_db, radar_constant_db, v_max_mps,
                                                 wrap_doppler)
from srcf_uav_converters.simulator.scene import build_scene
from srcf_uav_converters.simulator.state import DroneState

ROOT = Path(__file__).resolve().parents[2]
CONVERTER_C_DB = 86.0  # the converter config's radar constant


@pytest.fixture(scope='module')
def cfg():
    return Config.fromfile(str(ROOT / 'configs/simulator/uav_sim_small.py')).to_dict()


def quiet(rc, **kw):
    """Only the drone body: no noise (nor bin quantisation), extras, scene or sidelobes."""
    return only_drone(rc, noise=False, **kw)


def model(cfg, rc, scene='playground', drone='mavic3e'):
    return radar_model(cfg, rc, scene, drone)


def state(pos, vel=(0.0, 0.0, 0.0), yaw=0.0):
    return DroneState(0.0, np.asarray(pos, float), np.asarray(vel, float), yaw)


def test_radar_constant_matches_converter(cfg):
    assert abs(radar_constant_db(cfg['radar']) - CONVERTER_C_DB) < 0.5


def test_snr_table(cfg):
    """sensors.md: -20 dBsm -> 26 / 14 / 7 / 4 dB at 10 / 20 / 30 / 35 m."""
    got = mean_snr_db(cfg['radar'], -20.0, np.array([10.0, 20.0, 30.0, 35.0]))
    assert np.all(np.abs(got - np.array([26.0, 14.0, 7.0, 4.0])) < 1.0)


def test_detection_rate_falls_with_range(cfg):
    rc = quiet(cfg['radar'])
    m = model(cfg, rc)
    m.drone = dataclasses.replace(get_drone('mavic3e'), rcs_dbsm_mean=-20.0)
    rng = np.random.default_rng(0)
    rates = []
    for r in (8.0, 16.0, 24.0, 32.0):
        n = sum(len(m.sweep(state([0, r, 0], (0, 2.0, 0)), rng)) for _ in range(400))
        rates.append(n / 400)
    assert all(a > b for a, b in zip(rates, rates[1:])), rates
    # Swerling-1 closed form at 8 m
    r8 = np.linalg.norm(np.array([0, 8.0, 0]) - m.origin)
    want = detection_prob(mean_snr_db(rc, -20.0, r8), rc['cfar_threshold_db'])
    assert rates[0] == pytest.approx(float(want), abs=0.08)


def test_noiseless_body_point_at_drone(cfg):
    rc = quiet(cfg['radar'])
    m = model(cfg, rc, drone='m350rtk')
    pos = np.array([3.0, 12.0, 2.5])
    vel = np.array([1.0, 2.0, -0.5])
    rng = np.random.default_rng(1)
    pts = np.zeros((0, 6))
    for _ in range(50):
        pts = m.sweep(state(pos, vel), rng)
        if len(pts):
            break
    assert pts.shape == (1, 6) and pts.dtype == np.float32
    r2p = rig.radar2platform(cfg['rig'])
    want = transform_points(np.linalg.inv(r2p), pos[None])[0]
    assert np.allclose(pts[0, :3], want, atol=1e-4)
    u = (pos - r2p[:3, 3]) / np.linalg.norm(pos - r2p[:3, 3])
    assert pts[0, 3] == pytest.approx(float(vel @ u), abs=1e-4)
    assert pts[0, 4] >= rc['cfar_threshold_db']


def test_doppler_wraps(cfg):
    vmax = v_max_mps(cfg['radar'])
    assert wrap_doppler(vmax + 1.0, vmax) == pytest.approx(-vmax + 1.0)
    assert wrap_doppler(-vmax - 0.5, vmax) == pytest.approx(vmax - 0.5)
    assert wrap_doppler(0.3, vmax) == pytest.approx(0.3)
    # end to end: a drone receding radially at v_max + 1 reads -v_max + 1
    rc = quiet(cfg['radar'], static_clutter_removal=False)
    m = model(cfg, rc, drone='m350rtk')
    o = rig.radar2platform(cfg['rig'])[:3, 3]
    pos = o + np.array([0.0, 10.0, 0.0])
    rng = np.random.default_rng(2)
    pts = [m.sweep(state(pos, (0, vmax + 1.0, 0)), rng) for _ in range(20)]
    v = np.concatenate(pts)[:, 3]
    assert len(v) and np.allclose(v, -vmax + 1.0, atol=1e-4)


def test_clutter_removal_kills_hovering_body(cfg):
    rc = dict(cfg['radar'], false_alarm_prob=0.0)
    rng = np.random.default_rng(3)
    on = model(cfg, rc, drone='m350rtk')
    off = model(cfg, dict(rc, static_clutter_removal=False), drone='m350rtk')
    hover = state([2.0, 10.0, 2.0])
    lab_on = np.concatenate([on.sweep(hover, rng, True)[1] for _ in range(100)])
    lab_off = np.concatenate([off.sweep(hover, rng, True)[1] for _ in range(100)])
    assert (lab_on == LABEL_IDS['body']).sum() == 0
    assert (lab_off == LABEL_IDS['body']).sum() > 100
    # blades still move: micro-Doppler survives
    assert (lab_on == LABEL_IDS['micro_doppler']).sum() > 0
    # moving: the body is back
    lab_mv = np.concatenate([on.sweep(state([2.0, 10.0, 2.0], (0, 3.0, 0)), rng, True)[1]
                             for _ in range(50)])
    assert (lab_mv == LABEL_IDS['body']).sum() > 50


def test_rooftop_ghosts_farther_than_drone(cfg):
    rc = dict(cfg['radar'], noise=False, false_alarm_prob=0.0)
    m = model(cfg, rc, scene='rooftop', drone='m350rtk')
    rng = np.random.default_rng(4)
    pos = np.array([1.0, 8.0, 1.0])
    r_drone = np.linalg.norm(pos - m.origin)
    ghosts = []
    for _ in range(100):
        pts, lab = m.sweep(state(pos, (1.0, 2.0, 0.5)), rng, True)
        ghosts.append(pts[lab == LABEL_IDS['ghost']])
    g = np.concatenate(ghosts)
    assert len(g) > 10
    assert np.all(np.linalg.norm(g[:, :3], axis=1) > r_drone + 0.5)
    assert np.all(g[:, 2] < 0)  # ground mirror: below the radar


def test_wall_ghost_geometry(cfg):
    """A drone between the radar and a near wall gets a ghost at its mirror image."""
    scene = build_scene('rooftop', cfg['scenes'])
    from srcf_uav_converters.simulator.scene import Building
    scene.buildings = [Building((-20.0, 20.0, -5.0, 20.0, 25.0, 20.0), reflectivity=0.9)]
    m = RadarModel(dict(cfg['radar'], multipath=dict(ground=False, walls=True)),
                   np.eye(4), scene, get_drone('m350rtk'))
    gp, gv, rho = m._ghosts(np.array([0.0, 12.0, 1.0]), np.array([0.0, 2.0, 0.0]))
    assert len(gp) == 1 and np.allclose(gp[0], [0.0, 28.0, 1.0]) and rho[0] == 0.9
    assert np.allclose(gv[0], [0.0, -2.0, 0.0])


def test_point_cap_keeps_strongest(cfg):
    rc = dict(cfg['radar'], max_points=20, false_alarm_prob=0.02)
    m = model(cfg, rc)
    rng = np.random.default_rng(5)
    pts = m.sweep(state([0, 10, 0], (0, 2, 0)), rng)
    assert len(pts) == 20
    rc_all = dict(rc, max_points=10 ** 6)
    full = model(cfg, rc_all).sweep(state([0, 10, 0], (0, 2, 0)), np.random.default_rng(5))
    assert len(full) > 20
    assert np.isclose(pts[:, 4].min(), np.sort(full[:, 4])[-20])


def test_fov_and_format(cfg):
    rc = dict(cfg['radar'], false_alarm_prob=0.01)
    m = model(cfg, rc, scene='rooftop')
    rng = np.random.default_rng(6)
    pts, lab = m.sweep(state([5, 15, 3], (2, 1, 0)), rng, True)
    assert pts.dtype == np.float32 and pts.shape[1] == 6 and len(lab) == len(pts)
    r = np.linalg.norm(pts[:, :3], axis=1)
    assert r.max() <= max_range_m(rc) + 1e-4  # the chirp's R_max (was max_range_m + 1)
    fa = pts[lab == LABEL_IDS['false_alarm']]
    az = np.degrees(np.arctan2(fa[:, 0], fa[:, 1]))
    assert len(fa) > 10 and np.abs(az).max() <= rc['fov_deg'][0] / 2
    assert np.all(np.abs(pts[:, 3]) <= v_max_mps(rc) + 1e-4)
    assert np.all(np.isfinite(pts)) and np.all(np.diff(r) >= -1e-4)  # range order
    # behind the radar: no drone points
    pts, lab = m.sweep(state([0, -10, 0], (0, 2, 0)), rng, True)
    assert not np.isin(lab, [LABEL_IDS['body'], LABEL_IDS['micro_doppler']]).any()
