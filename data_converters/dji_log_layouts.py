"""DJI flight logs as CSV exports: the in-memory form (:class:`FlightLog`) and what the three
export layouts share (units, column names, separators, row-issue reasons). They are read by
:mod:`~srcf_uav_converters.dji_log_reader` and written by
:mod:`~srcf_uav_converters.dji_log_writer`.

Layouts (shared/reference/real-formats.md), detected from the header by
:func:`~srcf_uav_converters.dji_log_reader.detect_layout`:

* ``airdata`` -- the Airdata export, imperial or metric: units in parentheses
  (``height_above_takeoff(feet)``, ``xSpeed(mph)``, ``(meters)``, ``(m/s)``); six header
  names start with a space; ``datetime(utc)`` has 1 s resolution so sub-second time comes
  from ``time(millisecond)``; ``compass_heading`` 0-360 deg; ``gpslevel`` 0-5.
* ``dji-log-parser`` -- the open-source CLI's CSV: ``CUSTOM.dateTime`` (UTC, RFC 3339),
  ``OSD.flyTime`` (s), ``OSD.latitude/longitude``, ``OSD.height`` (relative to home),
  ``OSD.altitude`` (= height + ``HOME.altitude``), ``OSD.xSpeed/ySpeed/zSpeed`` (m/s),
  ``OSD.pitch/roll/yaw`` (yaw -180..180), ``OSD.gpsNum``, ``OSD.gpsLevel``; no units in
  the header (SI).
* ``flightreader`` -- FlightReader / PhantomHelp: an optional first line ``sep=,`` (or
  ``sep=;``), units in brackets (``OSD.height [m]``, ``OSD.xSpeed [MPH]``),
  ``CUSTOM.updateTime [epoch]`` in milliseconds since the Unix epoch, optional RTK columns
  ``RTK.aircraftLatitude``, ``RTK.aircraftLongitude``, ``RTK.aircraftHeight [m]`` that are
  preferred row by row where valid (finite, inside the WGS84 range, not 0/0); a file
  separated by ``;`` (or a tab) writes decimal commas.

Common to all: header names are stripped before matching; a column without a unit is SI
(m, m/s, deg); a unit the reader does not know raises :class:`RecordingError` naming the
file and the column; velocities are NED (x = north, y = east, z = down); the log rate is
inferred from the data (:attr:`FlightLog.rate_hz`); ``gps_level`` is kept for the
converter's filter. Errors name the file, the column and the file line (``row N``).
"""
import re
from dataclasses import dataclass, field
from typing import Dict, List, Optional

import numpy as np

from srcf_uav.recording import RecordingError

# Unit name (lower case, as written in headers) -> factor to SI (m, m/s, deg, s).
UNIT_FACTORS = {
    'feet': 0.3048, 'ft': 0.3048, 'meters': 1.0, 'metres': 1.0, 'm': 1.0,
    'mph': 0.44704, 'm/s': 1.0, 'kmh': 1 / 3.6, 'km/h': 1 / 3.6, 'kph': 1 / 3.6,
    'ft/s': 0.3048, 'knots': 1852.0 / 3600.0, 'kn': 1852.0 / 3600.0,
    'degrees': 1.0, 'deg': 1.0, 'millisecond': 1e-3, 'ms': 1e-3, 's': 1.0, 'sec': 1.0,
    'seconds': 1.0, 'v': 1.0,
}
EPOCH_UNIT = 'epoch'          # FlightReader's ``CUSTOM.updateTime [epoch]``: ms since 1970
MS_PER_S = 1000.0             # unit conversion, not a knob
US_PER_S = 1_000_000          # microseconds per second (datetime resolution)
_HEADER_RE = re.compile(r'^\s*([^()\[\]]+?)\s*(?:[(\[]\s*([^)\]]*?)\s*[)\]])?\s*$')
_SEPARATORS = (',', ';', '\t')
LAYOUTS = ('airdata', 'dji-log-parser', 'flightreader')
_LOG_ARRAYS = ('t', 'lat', 'lon', 'alt', 'vel_ned', 'heading_deg', 'pitch_deg', 'roll_deg',
               'gps_level')

# FlightLog.issues reasons that count rows kept (reordered or flagged), not dropped:
# ``unordered_time`` rows sorted; ``no_gps_level`` rows with a blank GPS-level cell, read as
# level 0 (below any ``min_gps_level``, so the converter's pose filter ignores them);
# ``rtk_osd_altitude_mismatch`` rows with both an RTK and an OSD altitude when the two
# disagree (see RTK_OSD_ALT_TOLERANCE_M). Every other reason counts dropped rows.
KEPT_ROW_ISSUES = ('unordered_time', 'no_gps_level', 'rtk_osd_altitude_mismatch')
NO_GPS_LEVEL = 0              # the level of a row whose GPS-level cell is blank
# FlightReader RTK columns: ``RTK.aircraftHeight`` and ``OSD.altitude`` are both taken as
# metres above sea level in the datum of calib.json's origin alt (the RTK height is used
# where valid). On the rows with both, a median |RTK - OSD| above this (m) means they are
# not (e.g. an ellipsoidal RTK height against an MSL home altitude: the geoid undulation is
# tens of metres; barometric OSD drift stays within a few metres), so the issue
# ``rtk_osd_altitude_mismatch`` and a warning with the median difference are recorded.
RTK_OSD_ALT_TOLERANCE_M = 5.0


@dataclass
class FlightLog:
    """A drone log in SI units on the drone's clock.

    Arrays are (N,) unless noted: ``t`` UTC seconds (float64, drone clock); ``lat``, ``lon``
    degrees; ``alt`` metres above sea level; ``vel_ned`` (N, 3) m/s; ``heading_deg`` 0-360
    clockwise from north; ``pitch_deg``, ``roll_deg``; ``gps_level`` int 0-5.
    ``issues`` counts rows the reader dropped, reordered or flagged, by reason (the kept
    ones: :data:`KEPT_ROW_ISSUES`); ``warnings`` says in words what a count cannot (each
    starts with its reason); ``sources`` counts the rows by position source (``rtk`` /
    ``osd``; only for layouts with RTK columns); ``columns`` names the header each field
    was read from.
    """
    t: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    alt: np.ndarray
    vel_ned: np.ndarray
    heading_deg: np.ndarray
    pitch_deg: np.ndarray
    roll_deg: np.ndarray
    gps_level: np.ndarray
    layout: str = 'airdata'
    path: str = ''
    issues: Dict[str, int] = field(default_factory=dict)
    sources: Dict[str, int] = field(default_factory=dict)
    columns: Dict[str, str] = field(default_factory=dict)
    warnings: List[str] = field(default_factory=list)

    def __len__(self):
        return len(self.t)

    @property
    def rate_hz(self) -> float:
        """The log rate inferred from the data (median row interval)."""
        if len(self.t) < 2:
            return float('nan')
        return float(1.0 / np.median(np.diff(self.t)))

    def select(self, mask: np.ndarray) -> 'FlightLog':
        kw = {k: getattr(self, k)[mask] for k in _LOG_ARRAYS}
        return FlightLog(layout=self.layout, path=self.path, issues=dict(self.issues),
                         sources=dict(self.sources), columns=dict(self.columns),
                         warnings=list(self.warnings), **kw)


def parse_header(name: str):
    """``' xSpeed(mph)'`` -> ``('xSpeed', 'mph')``; ``'OSD.height [m]'`` ->
    ``('OSD.height', 'm')``; no unit -> ``(name, None)``."""
    m = _HEADER_RE.match(name)
    if not m:
        return name.strip(), None
    return m.group(1).strip(), (m.group(2).strip() if m.group(2) is not None else None)


def unit_factor(unit: Optional[str], path, column: str) -> float:
    """Factor from ``unit`` to SI; ``None`` (no unit in the header) is SI already."""
    if unit is None:
        return 1.0
    f = UNIT_FACTORS.get(unit.strip().lower())
    if f is None:
        raise RecordingError(path, column, f'cannot parse unit {unit!r}; known units: '
                                           f'{sorted(UNIT_FACTORS)}')
    return f


# ----------------------------------------------------------------------------- Airdata
AIRDATA_COLUMNS_IMPERIAL = [
    'time(millisecond)', 'datetime(utc)', 'latitude', 'longitude',
    'height_above_takeoff(feet)', 'height_above_ground_at_drone_location(feet)',
    'ground_elevation_at_drone_location(feet)', 'altitude_above_seaLevel(feet)',
    'height_sonar(feet)', 'speed(mph)', 'distance(feet)', 'satellites', 'gpslevel',
    'voltage(v)', 'max_altitude(feet)', 'max_ascent(feet)', 'max_speed(mph)',
    'max_distance(feet)', ' xSpeed(mph)', ' ySpeed(mph)', ' zSpeed(mph)',
    ' compass_heading(degrees)', ' pitch(degrees)', ' roll(degrees)', 'isPhoto', 'isVideo',
    'rc_elevator', 'rc_aileron', 'rc_throttle', 'rc_rudder', 'gimbal_heading(degrees)',
    'gimbal_pitch(degrees)', 'battery_percent', 'altitude(feet)', 'ascent(feet)',
    'flycState', 'message']
_METRIC = {'feet': 'meters', 'mph': 'm/s'}


def airdata_columns(units: str = 'imperial'):
    if units == 'imperial':
        return list(AIRDATA_COLUMNS_IMPERIAL)
    if units != 'metric':
        raise ValueError(f'units must be imperial or metric, got {units!r}')
    out = []
    for c in AIRDATA_COLUMNS_IMPERIAL:
        for a, b in _METRIC.items():
            c = c.replace(f'({a})', f'({b})')
        out.append(c)
    return out
