"""The drone's DJI log from the flight truth: the drone's rate and clock, RTK noise, GPS
level drop-outs and missing rows, written as a DJI CSV export (``csv_layout``: Airdata by
default, dji-log-parser or FlightReader; see ``data_converters/dji_log_writer.py``).

Clock: the log clock = sensor clock + ``clock_offset_s`` (meta.json's convention: a row at
``t_log`` happened at sensor time ``t_log - clock_offset_s``). The first row falls on a whole
UTC second of the log clock so the reader recovers sub-second time exactly. Numbers come from
the simulator config's ``log`` dict; RTK sigmas and the rate from the drone model.
"""
import math
from typing import Optional, Tuple

import numpy as np

from ..dji_log_layouts import LAYOUTS, FlightLog
from ..dji_log_writer import write_flight_log_csv
from ..drones import DroneSpec
from ..geo import PlatformFrame
from .trajectory import Flight

_REQUIRED = ('csv_layout', 'csv_sep', 'csv_rtk_columns', 'units', 'rtk_noise',
             'velocity_sigma_mps', 'attitude_sigma_deg',
             'gps_level_nominal', 'dropout_per_min', 'dropout_s', 'dropout_levels',
             'dropout_sigma_h_m', 'dropout_sigma_v_m', 'gap_per_min', 'gap_s',
             'clock_offset_s', 'clock_offset_range_s')


def _check(cfg: dict):
    missing = [k for k in _REQUIRED if k not in cfg]
    if missing:
        raise KeyError(f'config log: missing fields {missing}')


def sample_clock_offset(cfg: dict, rng: np.random.Generator) -> float:
    """``clock_offset_s``, or uniform in ``clock_offset_range_s`` when that is set."""
    _check(cfg)
    rr = cfg['clock_offset_range_s']
    if rr is None:
        return float(cfg['clock_offset_s'])
    return float(rng.uniform(rr[0], rr[1]))


def _segments(rng, rate_per_min: float, dur_range, t0: float, t1: float):
    """Poisson-many (start, end) intervals inside [t0, t1] (s)."""
    n = rng.poisson(rate_per_min * (t1 - t0) / 60.0)
    starts = rng.uniform(t0, t1, n)
    return [(s, s + rng.uniform(*dur_range)) for s in np.sort(starts)]


def make_flight_log(flight: Flight, drone: DroneSpec, frame: PlatformFrame, cfg: dict,
                    rng: np.random.Generator, clock_offset_s: float = 0.0
                    ) -> Tuple[FlightLog, dict]:
    """The log of ``flight`` on the drone clock. Returns the ``FlightLog`` and an info dict
    (row counts, drop-out and gap intervals in log-clock seconds) for meta.json's extra."""
    _check(cfg)
    off = float(clock_offset_s)
    hz = float(drone.log_hz)
    start = math.ceil(flight.t_start + off - 1e-9)  # whole UTC second on the log clock
    n = int(math.floor((flight.t_end + off - start) * hz + 1e-9)) + 1
    if n < 1:
        raise ValueError(f'config log: flight too short for one log row at {hz} Hz')
    k = np.arange(n)
    t_log = start + k / hz
    st = flight.states_at(np.minimum(t_log - off, flight.t_end))
    end = float(t_log[-1])

    level = np.full(n, int(cfg['gps_level_nominal']), np.int64)
    drops = _segments(rng, cfg['dropout_per_min'], cfg['dropout_s'], start, end)
    for a, b in drops:
        level[(t_log >= a) & (t_log < b)] = int(rng.choice(cfg['dropout_levels']))
    gaps = _segments(rng, cfg['gap_per_min'], cfg['gap_s'], start, end)
    keep = np.ones(n, bool)
    for a, b in gaps:
        keep[(t_log >= a) & (t_log < b)] = False
    keep[0] = True  # the log starts on the whole second

    pos = st.position.copy()
    vel = st.velocity.copy()
    pitch = np.degrees(st.pitch)
    roll = np.degrees(st.roll)
    if cfg['rtk_noise']:
        degraded = level < int(cfg['gps_level_nominal'])
        sh = np.where(degraded, cfg['dropout_sigma_h_m'], drone.rtk_sigma_h)
        sv = np.where(degraded, cfg['dropout_sigma_v_m'], drone.rtk_sigma_v)
        pos[:, :2] += sh[:, None] * rng.standard_normal((n, 2))
        pos[:, 2] += sv * rng.standard_normal(n)
        vel += cfg['velocity_sigma_mps'] * rng.standard_normal((n, 3))
        pitch += cfg['attitude_sigma_deg'] * rng.standard_normal(n)
        roll += cfg['attitude_sigma_deg'] * rng.standard_normal(n)
    geo = frame.to_wgs84(pos)
    # DJI logs give velocity and heading relative to true north, not the UTM grid
    vel_ne = frame.grid_to_true_ne(vel[:, :2])
    vel_ned = np.stack([vel_ne[:, 0], vel_ne[:, 1], -vel[:, 2]], axis=1)
    nose_ne = frame.grid_to_true_ne(np.stack([np.cos(st.yaw), np.sin(st.yaw)], axis=1))
    heading = np.mod(np.degrees(np.arctan2(nose_ne[:, 1], nose_ne[:, 0])), 360.0)
    log = FlightLog(t=t_log, lat=geo[:, 0], lon=geo[:, 1], alt=geo[:, 2], vel_ned=vel_ned,
                    heading_deg=heading, pitch_deg=pitch, roll_deg=roll,
                    gps_level=level).select(keep)
    info = dict(log_rows=int(keep.sum()), log_rows_missing=int((~keep).sum()),
                log_start_s=float(start), log_hz=hz,
                gps_dropouts=[[float(a), float(b)] for a, b in drops],
                log_gaps=[[float(a), float(b)] for a, b in gaps],
                rows_gps_level_below_nominal=int(
                    (level[keep] < int(cfg['gps_level_nominal'])).sum()))
    return log, info


def write_flight_log(path, log: FlightLog, cfg: dict, home_xyz: Optional[np.ndarray] = None):
    """Write ``log`` in ``cfg['csv_layout']``: Airdata (``units`` imperial | metric),
    dji-log-parser (SI) or FlightReader (``units``, ``csv_sep``, ``csv_rtk_columns``)."""
    _check(cfg)
    layout = cfg['csv_layout']
    if layout not in LAYOUTS:
        raise ValueError(f'config log: field csv_layout: {layout!r} is not one of {LAYOUTS}')
    if layout == 'airdata':
        kw = dict(units=cfg['units'], home_xyz=home_xyz)
    elif layout == 'flightreader':
        rtk = (np.stack([log.lat, log.lon, log.alt], axis=1) if cfg['csv_rtk_columns']
               else None)
        kw = dict(units=cfg['units'], sep=cfg['csv_sep'], rtk=rtk)
    else:
        kw = {}
    write_flight_log_csv(path, log, layout, **kw)


__all__ = ['make_flight_log', 'write_flight_log', 'sample_clock_offset']
