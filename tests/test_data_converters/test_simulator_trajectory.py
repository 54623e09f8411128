"""Flights: envelope, C2 smoothness, FoV share, hover, attitude, rig extrinsics; flights v2:
speeds up to the paper's 15 m/s, yaw decoupled from the heading, hover segments."""
from pathlib import Path

import numpy as np
import pytest
from mmengine import Config

from srcf_uav_converters.simulator import rig
from srcf_uav_converters.simulator.trajectory import Flight

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope='module')
def cfg():
    return Config.fromfile(str(ROOT / 'configs/simulator/_base_/flight.py')).to_dict()


@pytest.fixture(scope='module', params=[0.0, 30.0])
def flights(cfg, request):
    return [Flight.sample(cfg['flight'], np.random.default_rng(s), 30.0, 1.7e9,
                          camera_pitch_deg=request.param) for s in range(3)], request.param


def test_envelope(cfg, flights):
    fc = cfg['flight']
    for f in flights[0]:
        st = f.states_at(np.linspace(f.t_start, f.t_end, 4000))
        assert np.linalg.norm(st.position[:, :2], axis=1).max() <= fc['max_horizontal_m']
        assert np.abs(st.position[:, 2]).max() <= fc['max_vertical_m']
        assert st.position[:, 2].min() >= fc['ground_z'] + fc['min_height_above_ground_m']
        assert np.linalg.norm(st.position, axis=1).min() >= fc['min_range_m']
        assert np.linalg.norm(st.velocity, axis=1).max() <= fc['speed_cap_mps'] + 1e-6
        assert np.all(np.abs(st.yaw) <= np.pi)
        # small multirotor attitude
        assert np.degrees(np.abs(st.pitch)).max() < 45
        assert np.degrees(np.abs(st.roll)).max() < 45


def test_mostly_in_camera_fov(cfg, flights):
    fc = cfg['flight']
    fs, pitch = flights
    share = []
    for f in fs:
        p = f.states_at(np.linspace(f.t_start, f.t_end, 2000)).position
        az = np.degrees(np.arctan2(p[:, 0], p[:, 1]))
        el = np.degrees(np.arctan2(p[:, 2], np.linalg.norm(p[:, :2], axis=1)))
        share.append(np.mean((np.abs(az) < fc['camera_fov_deg'][0] / 2)
                             & (np.abs(el - pitch) < fc['camera_fov_deg'][1] / 2)))
    assert np.mean(share) > 0.7


def test_c2_smooth(flights):
    """Finite differences of position / velocity / acceleration stay bounded at fine steps
    (no jumps), and the exact derivatives agree with the differences."""
    f = flights[0][0]
    h = 1e-3
    ts = np.arange(f.t_start + 0.01, f.t_end - 0.01, h)
    st = f.states_at(ts)
    dv = np.abs(np.diff(st.velocity, axis=0)).max()
    da = np.abs(np.diff(st.acceleration, axis=0)).max()
    dp = np.abs(np.diff(st.position, axis=0)).max()
    assert dp <= f.cfg['speed_cap_mps'] * h * 1.01
    assert dv <= f.cfg['accel_max_mps2'] * h * 1.01
    assert da <= f.cfg['jerk_max_mps3'] * h * 1.01
    fd_v = np.diff(st.position, axis=0) / h
    mid_v = (st.velocity[1:] + st.velocity[:-1]) / 2
    assert np.abs(fd_v - mid_v).max() < 1e-3
    fd_a = np.diff(st.velocity, axis=0) / h
    mid_a = (st.acceleration[1:] + st.acceleration[:-1]) / 2
    assert np.abs(fd_a - mid_a).max() < 1e-2


def test_hover_and_speed_range(cfg):
    fc = dict(cfg['flight'], hover_prob=0.5)
    f = Flight.sample(fc, np.random.default_rng(7), 60.0, 0.0)
    sp = np.linalg.norm(f.states_at(np.linspace(f.t_start, f.t_end, 3000)).velocity, axis=1)
    assert (sp < 0.1).mean() > 0.05  # some hovering
    assert sp.max() > 4.0             # and real flying


def test_heading_follows_velocity(cfg):
    """In the ``follow`` yaw mode (alone here) the nose points along the velocity."""
    modes = dict(follow=1.0, offset=0.0, hold=0.0, spin=0.0)
    f = Flight.sample(dict(cfg['flight'], yaw_modes=modes), np.random.default_rng(0), 30.0,
                      1.7e9)
    st = f.states_at(np.linspace(f.t_start, f.t_end, 3000))
    sp = np.linalg.norm(st.velocity[:, :2], axis=1)
    fast = sp > 4.0
    assert fast.sum() >= 20   # the seeded flight does fly fast; a skip would hide a regression
    err = np.angle(np.exp(1j * (np.arctan2(st.velocity[fast, 1], st.velocity[fast, 0])
                                - st.yaw[fast])))
    assert np.median(np.abs(err)) < np.radians(30)


@pytest.fixture(scope='module')
def many(cfg):
    """12 default flights of 20 s (pitch alternating) sampled at 10 Hz."""
    out = []
    for s in range(12):
        f = Flight.sample(cfg['flight'], np.random.default_rng(100 + s), 20.0, 0.0,
                          camera_pitch_deg=30.0 * (s % 2))
        out.append(f.states_at(np.arange(f.t_start, f.t_end, 0.1)))
    return out


def test_speeds_reach_the_paper_top(cfg, many):
    """The paper's 0-15 m/s: some flights pass 12 m/s, none exceeds the cap."""
    top = [np.linalg.norm(st.velocity, axis=1).max() for st in many]
    assert max(top) <= cfg['flight']['speed_cap_mps'] + 1e-6
    assert sum(t > 12.0 for t in top) >= 2, top
    sp = np.concatenate([np.linalg.norm(st.velocity, axis=1) for st in many])
    assert 2.0 < np.median(sp) < 8.0  # a spread, not all dashes nor all hovering


def test_yaw_decoupled_from_heading(many):
    """Sideways / backward flight and spins: yaw and heading differ by > 90 deg while moving
    in several flights."""
    n = 0
    for st in many:
        moving = np.linalg.norm(st.velocity[:, :2], axis=1) > 2.0
        heading = np.arctan2(st.velocity[:, 1], st.velocity[:, 0])
        diff = np.abs(np.angle(np.exp(1j * (st.yaw - heading))))[moving]
        n += bool((diff > np.radians(90)).any())
    assert n >= 3


def test_hover_segments(cfg, many):
    """Hover segments: runs of >= 1 s below 0.5 m/s inside the flights (not only the
    start)."""
    runs = 0
    for st in many:
        slow = np.linalg.norm(st.velocity, axis=1) < 0.5
        slow[:int(3.0 / 0.1)] = False  # skip the start at rest
        edges = np.diff(np.r_[0, slow.astype(int), 0])
        lengths = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
        runs += int((lengths >= 10).sum())
    assert runs >= 3


def test_state_at_matches_states_at_and_bounds(flights):
    f = flights[0][0]
    t = (f.t_start + f.t_end) / 2
    s = f.state_at(t)
    v = f.states_at([t])
    assert np.allclose(s.position, v.position[0]) and s.yaw == pytest.approx(v.yaw[0])
    with pytest.raises(ValueError):
        f.states_at([f.t_end + 1.0])


def test_deterministic(cfg):
    a = Flight.sample(cfg['flight'], np.random.default_rng(3), 10.0, 5.0)
    b = Flight.sample(cfg['flight'], np.random.default_rng(3), 10.0, 5.0)
    assert np.array_equal(a.p, b.p) and np.array_equal(a.psi, b.psi)


def test_rig(cfg):
    rc = cfg['rig']
    for pitch in (0.0, 30.0):
        c2p = rig.cam2platform(rc, pitch)
        R = c2p[:3, :3]
        assert np.allclose(R @ R.T, np.eye(3)) and np.linalg.det(R) == pytest.approx(1)
        fwd = R @ [0, 0, 1]
        assert np.allclose(fwd, [0, np.cos(np.radians(pitch)), np.sin(np.radians(pitch))])
        assert np.allclose(R @ [1, 0, 0], [1, 0, 0])       # image right = east
        assert (R @ [0, 1, 0])[2] < 0                      # image down points down
    r2p = rig.radar2platform(rc)
    assert np.allclose(r2p[:3, :3] @ [0, 1, 0], [0, 1, 0])  # boresight north
    assert np.allclose(r2p[:3, 3], rc['radar_xyz'])
    cal = rig.camera_calib(rc, 960, 540)
    assert (cal.width, cal.height) == (960, 540)
    assert cal.fx == pytest.approx(904.1 / 2) and cal.cy == pytest.approx(
        (555.1 + 0.5) / 2 - 0.5)
    assert cal.distortion[0] == pytest.approx(0.7227) and len(cal.distortion) == 8
