"""Writers of the DJI CSV export layouts
(:data:`~srcf_uav_converters.dji_log_layouts.LAYOUTS`) from a
:class:`~srcf_uav_converters.dji_log_layouts.FlightLog`, as the simulator and the tests write
them: the columns and units of real exports, filler values for the columns the readers do not
use. A log whose ``t`` starts on a whole UTC second reads back exactly (see
:mod:`~srcf_uav_converters.dji_log_reader` on whole-second stamps plus elapsed time).
"""
import csv
import io
from datetime import datetime, timezone
from pathlib import Path
from typing import Optional

import numpy as np

from .dji_log_layouts import _SEPARATORS, MS_PER_S, UNIT_FACTORS, FlightLog, airdata_columns

# Writer filler: values of export columns that the readers (and the converter) do not use,
# written only so that the files look like real exports.
FILL_SATELLITES = 20              # Airdata ``satellites`` / OSD.gpsNum
FILL_VOLTAGE_V = '15.4'           # Airdata ``voltage(v)``
FILL_RC_STICK = 1024              # Airdata ``rc_*`` sticks at neutral
FILL_BATTERY_PERCENT = 80         # Airdata ``battery_percent`` / BATTERY.chargeLevel
FILL_ZERO = '0.0'                 # Airdata sonar / ground elevation / gimbal pitch, vpsHeight
FILL_AIRDATA_FLYC_STATE = 'P-GPS'
FILL_OSD_FLYC_STATE = 'GPSAtti'   # dji-log-parser OSD.flycState
FILL_DRONE_TYPE = 'Mavic3Enterprise'   # dji-log-parser OSD.droneType


def _whole_second(t: float) -> int:
    """The UTC second of ``t`` at the logs' millisecond resolution (so that a stamp and the
    millisecond columns written from the same ``t`` agree)."""
    return int(round(t * MS_PER_S)) // int(MS_PER_S)


def _length_speed_factors(units: str):
    """SI -> written unit factors (length, speed) for ``imperial`` | ``metric``."""
    if units not in ('imperial', 'metric'):
        raise ValueError(f'units must be imperial or metric, got {units!r}')
    if units == 'imperial':
        return 1.0 / UNIT_FACTORS['feet'], 1.0 / UNIT_FACTORS['mph']
    return 1.0, 1.0


# ----------------------------------------------------------------------------- Airdata
def write_airdata_csv(path, log: FlightLog, units: str = 'imperial',
                      takeoff_alt: Optional[float] = None, home_xyz=None):
    """Write ``log`` as an Airdata export. ``t`` must start on a whole UTC second for the
    reader to recover sub-second time exactly (see
    :mod:`~srcf_uav_converters.dji_log_reader`)."""
    cols = airdata_columns(units)
    f_len, f_spd = _length_speed_factors(units)
    t0 = float(log.t[0])
    takeoff_alt = float(log.alt[0]) if takeoff_alt is None else float(takeoff_alt)
    speed = np.linalg.norm(log.vel_ned[:, :2], axis=1)
    max_alt = np.maximum.accumulate(log.alt - takeoff_alt)
    max_spd = np.maximum.accumulate(speed)
    dist = np.zeros(len(log)) if home_xyz is None else np.linalg.norm(
        np.asarray(home_xyz)[:, :2], axis=1)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator='\n')
    w.writerow(cols)
    for i in range(len(log)):
        ms = int(round((log.t[i] - t0) * MS_PER_S))
        stamp = datetime.fromtimestamp(_whole_second(log.t[i]), tz=timezone.utc)
        h = log.alt[i] - takeoff_alt
        row = [ms, stamp.strftime('%Y-%m-%d %H:%M:%S'), f'{log.lat[i]:.10f}',
               f'{log.lon[i]:.10f}', f'{h * f_len:.4f}', f'{h * f_len:.4f}', FILL_ZERO,
               f'{log.alt[i] * f_len:.4f}', FILL_ZERO, f'{speed[i] * f_spd:.4f}',
               f'{dist[i] * f_len:.4f}', FILL_SATELLITES, int(log.gps_level[i]),
               FILL_VOLTAGE_V, f'{max_alt[i] * f_len:.4f}', f'{max_alt[i] * f_len:.4f}',
               f'{max_spd[i] * f_spd:.4f}', f'{np.max(dist[:i + 1]) * f_len:.4f}',
               f'{log.vel_ned[i, 0] * f_spd:.4f}', f'{log.vel_ned[i, 1] * f_spd:.4f}',
               f'{log.vel_ned[i, 2] * f_spd:.4f}', f'{log.heading_deg[i] % 360.0:.4f}',
               f'{log.pitch_deg[i]:.4f}', f'{log.roll_deg[i]:.4f}', 0, 0,
               *([FILL_RC_STICK] * 4), f'{log.heading_deg[i] % 360.0:.1f}', FILL_ZERO,
               FILL_BATTERY_PERCENT, f'{h * f_len:.4f}', f'{max_alt[i] * f_len:.4f}',
               FILL_AIRDATA_FLYC_STATE, '']
        w.writerow(row)
    Path(path).write_text(buf.getvalue())


# ----------------------------------------------------------------------------- OSD layouts
def _iso_ms(t: float) -> str:
    ms = int(round(t * MS_PER_S))
    s, rem = divmod(ms, int(MS_PER_S))
    return datetime.fromtimestamp(s, tz=timezone.utc).strftime('%Y-%m-%dT%H:%M:%S') + \
        f'.{rem:03d}Z'


def write_dji_log_parser_csv(path, log: FlightLog, subsecond: bool = True,
                             home_alt: Optional[float] = None):
    """Write ``log`` as dji-log-parser's CSV (SI, yaw -180..180). ``subsecond`` False
    writes whole-second ``CUSTOM.dateTime`` stamps (the reader then uses ``OSD.flyTime``;
    ``t`` must start on a whole second for an exact round trip)."""
    home = float(log.alt[0]) if home_alt is None else float(home_alt)
    cols = ['CUSTOM.dateTime', 'OSD.flyTime', 'OSD.latitude', 'OSD.longitude', 'OSD.height',
            'OSD.heightMax', 'OSD.vpsHeight', 'OSD.altitude', 'OSD.xSpeed', 'OSD.ySpeed',
            'OSD.zSpeed', 'OSD.pitch', 'OSD.roll', 'OSD.yaw', 'OSD.flycState', 'OSD.gpsNum',
            'OSD.gpsLevel', 'OSD.droneType', 'HOME.latitude', 'HOME.longitude',
            'HOME.altitude', 'BATTERY.chargeLevel']
    t0 = float(log.t[0])
    h = log.alt - home
    h_max = np.maximum.accumulate(h)
    yaw = (np.asarray(log.heading_deg) + 180.0) % 360.0 - 180.0
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator='\n')
    w.writerow(cols)
    for i in range(len(log)):
        stamp = (_iso_ms(log.t[i]) if subsecond else datetime.fromtimestamp(
            _whole_second(log.t[i]), tz=timezone.utc).strftime('%Y-%m-%dT%H:%M:%SZ'))
        w.writerow([stamp, f'{log.t[i] - t0:.3f}', f'{log.lat[i]:.10f}', f'{log.lon[i]:.10f}',
                    f'{h[i]:.4f}', f'{h_max[i]:.4f}', FILL_ZERO, f'{log.alt[i]:.4f}',
                    f'{log.vel_ned[i, 0]:.4f}', f'{log.vel_ned[i, 1]:.4f}',
                    f'{log.vel_ned[i, 2]:.4f}', f'{log.pitch_deg[i]:.4f}',
                    f'{log.roll_deg[i]:.4f}', f'{yaw[i]:.4f}', FILL_OSD_FLYC_STATE,
                    FILL_SATELLITES, int(log.gps_level[i]), FILL_DRONE_TYPE,
                    f'{log.lat[0]:.10f}', f'{log.lon[0]:.10f}', f'{home:.4f}',
                    FILL_BATTERY_PERCENT])
    Path(path).write_text(buf.getvalue())


def write_flightreader_csv(path, log: FlightLog, units: str = 'imperial', sep: str = ',',
                           rtk: Optional[np.ndarray] = None, sep_line: bool = True,
                           home_alt: Optional[float] = None):
    """Write ``log`` as a FlightReader / PhantomHelp CSV: ``sep=`` first line (with
    ``sep_line``), units in brackets (``imperial``: ft, MPH; ``metric``: m, m/s),
    ``CUSTOM.updateTime [epoch]`` in ms; a separator other than ``,`` writes decimal
    commas. ``rtk`` (N, 3) lat, lon, height adds the RTK columns (NaN rows are written
    empty, as a float solution would leave them); the log's positions go to OSD.*."""
    if sep not in _SEPARATORS:
        raise ValueError(f'sep must be one of {_SEPARATORS}, got {sep!r}')
    f_len, f_spd = _length_speed_factors(units)
    lu, su = ('ft', 'MPH') if units == 'imperial' else ('m', 'm/s')
    home = float(log.alt[0]) if home_alt is None else float(home_alt)
    cols = ['CUSTOM.date [local]', 'CUSTOM.updateTime [local]', 'OSD.flyTime [s]',
            'OSD.latitude', 'OSD.longitude', f'OSD.height [{lu}]', f'OSD.altitude [{lu}]',
            f'OSD.hSpeed [{su}]', f'OSD.xSpeed [{su}]', f'OSD.ySpeed [{su}]',
            f'OSD.zSpeed [{su}]', 'OSD.pitch', 'OSD.roll', 'OSD.yaw', 'OSD.yaw [360]',
            'OSD.gpsNum', 'OSD.gpsLevel', f'HOME.altitude [{lu}]', 'CUSTOM.updateTime [epoch]']
    if rtk is not None:
        rtk = np.asarray(rtk, np.float64).reshape(len(log), 3)
        cols += ['RTK.aircraftLatitude', 'RTK.aircraftLongitude', 'RTK.aircraftHeight [m]']
    t0 = float(log.t[0])
    yaw360 = np.asarray(log.heading_deg) % 360.0
    yaw180 = (yaw360 + 180.0) % 360.0 - 180.0
    hspeed = np.linalg.norm(log.vel_ned[:, :2], axis=1)
    buf = io.StringIO()
    w = csv.writer(buf, delimiter=sep, lineterminator='\n')
    if sep_line:
        buf.write(f'sep={sep}\n')
    w.writerow(cols)
    comma = sep != ','
    for i in range(len(log)):
        ms = int(round(log.t[i] * MS_PER_S))
        local = datetime.fromtimestamp(ms // int(MS_PER_S), tz=timezone.utc)
        row = [local.strftime('%Y/%m/%d'),
               local.strftime('%H:%M:%S') + f'.{ms % int(MS_PER_S):03d}',
               f'{log.t[i] - t0:.3f}', f'{log.lat[i]:.10f}', f'{log.lon[i]:.10f}',
               f'{(log.alt[i] - home) * f_len:.4f}', f'{log.alt[i] * f_len:.4f}',
               f'{hspeed[i] * f_spd:.4f}', f'{log.vel_ned[i, 0] * f_spd:.4f}',
               f'{log.vel_ned[i, 1] * f_spd:.4f}', f'{log.vel_ned[i, 2] * f_spd:.4f}',
               f'{log.pitch_deg[i]:.4f}', f'{log.roll_deg[i]:.4f}', f'{yaw180[i]:.4f}',
               f'{yaw360[i]:.4f}', FILL_SATELLITES, int(log.gps_level[i]),
               f'{home * f_len:.4f}', ms]
        if rtk is not None:
            row += ['' if not np.isfinite(v) else f'{v:.{p}f}'
                    for v, p in zip(rtk[i], (10, 10, 4))]
        if comma:
            row = [str(v).replace('.', ',') for v in row]
        w.writerow(row)
    Path(path).write_text(buf.getvalue())


# ----------------------------------------------------------------------------- dispatch
WRITERS = {'airdata': write_airdata_csv, 'dji-log-parser': write_dji_log_parser_csv,
           'flightreader': write_flightreader_csv}


def write_flight_log_csv(path, log: FlightLog, layout: str = 'airdata', **kw):
    """Write ``log`` in ``layout`` (one of ``LAYOUTS``); ``kw`` go to that writer."""
    if layout not in WRITERS:
        raise ValueError(f'unknown flight-log layout {layout!r}; known: {sorted(WRITERS)}')
    WRITERS[layout](path, log, **kw)
