"""The simulated DJI log: round trip through the Airdata CSV, clock offset, rates, drop-outs."""
from pathlib import Path

import numpy as np
import pytest
from mmengine import Config

from srcf_uav_converters.dji_log_reader import read_flight_log
from srcf_uav_converters.drones import get_drone
from srcf_uav_converters.geo import PlatformFrame
from srcf_uav_converters.simulator.flight_log import (make_flight_log, sample_clock_offset,
                                                      write_flight_log)
from srcf_uav_converters.simulator.trajectory import Flight

ROOT = Path(__file__).resolve().parents[2]
T0 = 1717225200.0


@pytest.fixture(scope='module')
def cfg():
    return Config.fromfile(str(ROOT / 'configs/simulator/_base_/flight.py')).to_dict()


@pytest.fixture(scope='module')
def flight(cfg):
    return Flight.sample(cfg['flight'], np.random.default_rng(0), 8.0, T0)


def frame(cfg):
    o = cfg['log']['origin']
    return PlatformFrame(o['lat'], o['lon'], o['alt'])


@pytest.mark.parametrize('units', ['imperial', 'metric'])
@pytest.mark.parametrize('offset', [0.0, 0.37])
def test_round_trip_exact(cfg, flight, tmp_path, units, offset):
    lc = dict(cfg['log'], rtk_noise=False, dropout_per_min=0.0, gap_per_min=0.0, units=units)
    drone = get_drone('m350rtk')
    log, info = make_flight_log(flight, drone, frame(cfg), lc, np.random.default_rng(1),
                                clock_offset_s=offset)
    assert log.t[0] == np.floor(log.t[0])  # starts on a whole UTC second
    path = tmp_path / 'flight_log.csv'
    write_flight_log(path, log, lc)
    back = read_flight_log(path)
    assert len(back) == len(log) == info['log_rows']
    assert np.allclose(back.t, log.t, atol=1e-6)
    assert back.rate_hz == pytest.approx(drone.log_hz)
    # rows are on the drone clock: sensor time = t_log - offset
    truth = flight.states_at(back.t - offset)
    xyz = frame(cfg).to_platform(back.lat, back.lon, back.alt)
    assert np.abs(xyz - truth.position).max() < 0.01
    # the log's north is true north; the platform frame's y is UTM grid north
    f = frame(cfg)
    vxy = f.true_ne_to_grid(back.vel_ned[:, :2])
    assert np.abs(vxy - truth.velocity[:, :2]).max() < 0.01
    assert np.abs(-back.vel_ned[:, 2] - truth.velocity[:, 2]).max() < 0.01
    h = np.radians(back.heading_deg)
    nose = f.true_ne_to_grid(np.stack([np.cos(h), np.sin(h)], axis=1))
    yaw = np.arctan2(nose[:, 1], nose[:, 0])
    assert np.abs(np.angle(np.exp(1j * (yaw - truth.yaw)))).max() < np.radians(0.01)
    # and the convergence is real here: the literal reading is off by ~0.8 deg
    literal = np.radians(90.0 - back.heading_deg)
    assert np.abs(np.angle(np.exp(1j * (literal - truth.yaw)))).max() > np.radians(0.3)
    assert np.abs(back.pitch_deg - np.degrees(truth.pitch)).max() < 0.01
    assert np.abs(back.roll_deg - np.degrees(truth.roll)).max() < 0.01
    assert np.all(back.gps_level == lc['gps_level_nominal'])


def test_offset_is_not_the_zero_offset(cfg, flight):
    """A wrong offset assumption moves positions by about speed x offset."""
    lc = dict(cfg['log'], rtk_noise=False, dropout_per_min=0.0, gap_per_min=0.0)
    log, _ = make_flight_log(flight, get_drone('mavic3e'), frame(cfg), lc,
                             np.random.default_rng(1), clock_offset_s=0.5)
    xyz = frame(cfg).to_platform(log.lat, log.lon, log.alt)
    right = flight.states_at(log.t - 0.5).position
    assert np.abs(xyz - right).max() < 1e-3
    inside = log.t <= flight.t_end
    wrong = flight.states_at(log.t[inside]).position
    moving = np.linalg.norm(flight.states_at(log.t[inside] - 0.5).velocity, axis=1) > 2.0
    assert moving.any()
    assert np.median(np.linalg.norm(xyz[inside] - wrong, axis=1)[moving]) > 0.5


def test_noise_dropouts_gaps(cfg, flight):
    lc = dict(cfg['log'], dropout_per_min=30.0, gap_per_min=30.0)
    drone = get_drone('mavic3e')
    log, info = make_flight_log(flight, drone, frame(cfg), lc, np.random.default_rng(2))
    assert info['log_rows_missing'] > 0 and info['rows_gps_level_below_nominal'] > 0
    assert set(np.unique(log.gps_level)) <= {lc['gps_level_nominal'], *lc['dropout_levels']}
    assert log.t[0] == np.floor(log.t[0])
    good = log.gps_level == lc['gps_level_nominal']
    err = frame(cfg).to_platform(log.lat, log.lon, log.alt) - flight.states_at(log.t).position
    assert np.std(err[good, 0]) == pytest.approx(drone.rtk_sigma_h, rel=0.6)
    assert np.abs(err[good]).max() < 0.1
    assert np.all(np.diff(log.t) > 0)


def test_clock_offset_sampling(cfg):
    assert sample_clock_offset(cfg['log'], np.random.default_rng(0)) == \
        cfg['log']['clock_offset_s']
    lc = dict(cfg['log'], clock_offset_range_s=(-0.3, 0.3))
    offs = [sample_clock_offset(lc, np.random.default_rng(i)) for i in range(20)]
    assert all(-0.3 <= o <= 0.3 for o in offs) and len(set(offs)) == 20


def test_missing_field(cfg, flight):
    lc = dict(cfg['log'])
    del lc['gap_s']
    with pytest.raises(KeyError, match='config log.*gap_s'):
        make_flight_log(flight, get_drone('mavic3e'), frame(cfg), lc, np.random.default_rng(0))
