"""DJI flight logs as CSV exports: one in-memory form, three export layouts read and written.

Layouts (shared/reference/real-formats.md), detected from the header by
:func:`detect_layout`:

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

Absolute time from a whole-second stamp plus an elapsed-time column (Airdata's ms column,
dji-log-parser's ``OSD.flyTime`` when ``CUSTOM.dateTime`` has no fraction): the log start
``E`` satisfies ``floor(E + ms_i / 1000) = datetime_i`` for every row, so
``E >= max_i(datetime_i - ms_i / 1000)``. We take that lower bound: it is exact whenever a
row falls on a whole UTC second (the simulator starts its logs so) and otherwise errs by
less than one row period, which the recording's clock offset (meta.json) absorbs.
"""
import csv
import io
import re
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import numpy as np

from .recording import RecordingError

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
_SEP_LINE_RE = re.compile(r'^\s*"?sep=(.)"?\s*$')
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


# ----------------------------------------------------------------------------- tables
@dataclass
class _Table:
    """A CSV file split into cells. ``lines`` (R,) holds the file line of each body row."""
    path: Path
    header: List[str]
    rows: List[List[str]]
    lines: List[int]
    sep: str
    decimal_comma: bool
    cols: Dict[str, List[Tuple[int, Optional[str], str]]]

    def col(self, name: str, unit: Optional[str] = None):
        """``(index, unit, raw header)`` of column ``name`` (the one with ``unit`` when
        given, compared case-insensitively), or None."""
        for entry in self.cols.get(name, []):
            if unit is None or (entry[1] or '').lower() == unit.lower():
                return entry
        return None

    def require(self, names, layout: str):
        missing = [n for n in names if self.col(n) is None]
        if missing:
            raise RecordingError(self.path, '<header>', f'not a {layout} export: missing '
                                                        f'columns {missing}')

    def strings(self, entry) -> List[str]:
        return [r[entry[0]].strip() for r in self.rows]

    def num(self, entry, si: bool = True) -> np.ndarray:
        """(R,) float64 of a column, times its unit factor (``si``); empty cells NaN."""
        j, unit, raw = entry
        fac = unit_factor(unit, self.path, raw.strip()) if si else 1.0
        out = np.empty(len(self.rows), np.float64)
        for i, r in enumerate(self.rows):
            v = r[j].strip()
            if self.decimal_comma:
                v = v.replace(',', '.')
            try:
                out[i] = float(v) if v else np.nan
            except ValueError:
                raise RecordingError(self.path, raw.strip(),
                                     f'row {self.lines[i]}: not a number: {r[j]!r}') from None
        return out * fac


def _split_first_lines(path: Path, text: str):
    """``(sep, header_line_index, lines)``: the separator from a ``sep=`` line or sniffed
    from the header line (the most frequent of ``, ; tab``)."""
    lines = text.splitlines()
    if not lines:
        raise RecordingError(path, '<header>', 'empty file')
    first = lines[0].lstrip('\ufeff')
    m = _SEP_LINE_RE.match(first)
    if m:
        if len(lines) < 2:
            raise RecordingError(path, '<header>', 'only a sep= line, no header')
        return m.group(1), 1, lines
    counts = [first.count(s) for s in _SEPARATORS]
    return _SEPARATORS[int(np.argmax(counts))], 0, lines


def _header_names(path: Path, text: str):
    sep, h, lines = _split_first_lines(path, text)
    header = next(csv.reader([lines[h].lstrip('\ufeff')], delimiter=sep))
    return sep, h, header


def _read_table(path) -> _Table:
    path = Path(path)
    if not path.is_file():
        raise RecordingError(path, '<file>', 'flight log missing')
    text = path.read_text(errors='replace')
    sep, h, header = _header_names(path, text)
    cols: Dict[str, List] = {}
    for j, raw in enumerate(header):
        name, unit = parse_header(raw)
        cols.setdefault(name, []).append((j, unit, raw))
    reader = csv.reader(io.StringIO('\n'.join(text.splitlines()[h + 1:])), delimiter=sep)
    rows, line_no = [], []
    for r in reader:
        if r and any(x.strip() for x in r):
            rows.append(r)
            line_no.append(reader.line_num + h + 1)
    if not rows:
        raise RecordingError(path, '<rows>', 'no data rows')
    width = len(header)
    for r, ln in zip(rows, line_no):
        if len(r) < width:
            raise RecordingError(path, '<rows>', f'row {ln} has {len(r)} fields, header '
                                                 f'has {width}')
    return _Table(path, header, rows, line_no, sep, sep != ',', cols)


def _start_plus_elapsed(secs: np.ndarray, elapsed: np.ndarray, path, column: str,
                        use: Optional[np.ndarray] = None):
    """(N,) UTC seconds from whole-second stamps ``secs`` (N,) and elapsed seconds (N,):
    the lower bound of the log start (module docstring) over the rows ``use`` ((N,) bool,
    default all) plus the elapsed time; NaN where the elapsed cell is empty (such rows are
    dropped and counted by ``clean_log``)."""
    if use is None:
        use = np.ones(len(elapsed), bool)
    if not np.isfinite(elapsed[use]).any():
        raise RecordingError(path, column, 'no row has a time: the column is empty')
    # one empty cell must not poison the log start of every row
    start = np.nanmax((secs - elapsed)[use])
    return start + elapsed


def _whole_second(t: float) -> int:
    """The UTC second of ``t`` at the logs' millisecond resolution (so that a stamp and the
    millisecond columns written from the same ``t`` agree)."""
    return int(round(t * MS_PER_S)) // int(MS_PER_S)


def _gps_level(tab: _Table, entry, issues: Dict[str, int]) -> np.ndarray:
    """(R,) int GPS levels; a blank cell is :data:`NO_GPS_LEVEL`, counted as
    ``no_gps_level`` in ``issues``."""
    v = tab.num(entry, si=False)
    blank = ~np.isfinite(v)
    if blank.any():
        issues['no_gps_level'] = issues.get('no_gps_level', 0) + int(blank.sum())
    return np.where(blank, NO_GPS_LEVEL, v).astype(int)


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
AIRDATA_REQUIRED = ('time', 'datetime', 'latitude', 'longitude', 'altitude_above_seaLevel',
                    'xSpeed', 'ySpeed', 'zSpeed', 'compass_heading', 'pitch', 'roll', 'gpslevel')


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


def _length_speed_factors(units: str):
    """SI -> written unit factors (length, speed) for ``imperial`` | ``metric``."""
    if units not in ('imperial', 'metric'):
        raise ValueError(f'units must be imperial or metric, got {units!r}')
    if units == 'imperial':
        return 1.0 / UNIT_FACTORS['feet'], 1.0 / UNIT_FACTORS['mph']
    return 1.0, 1.0


def write_airdata_csv(path, log: FlightLog, units: str = 'imperial',
                      takeoff_alt: Optional[float] = None, home_xyz=None):
    """Write ``log`` as an Airdata export. ``t`` must start on a whole UTC second for the
    reader to recover sub-second time exactly (see the module docstring)."""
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


def _whole_seconds(tab: _Table, entry) -> np.ndarray:
    """(R,) UTC seconds of Airdata's ``YYYY-MM-DD HH:MM:SS`` stamps."""
    out = np.empty(len(tab.rows), np.float64)
    for i, s in enumerate(tab.strings(entry)):
        try:
            out[i] = datetime.strptime(s, '%Y-%m-%d %H:%M:%S').replace(
                tzinfo=timezone.utc).timestamp()
        except ValueError:
            raise RecordingError(tab.path, entry[2].strip(),
                                 f'row {tab.lines[i]}: cannot parse {s!r} (want '
                                 f'YYYY-MM-DD HH:MM:SS)') from None
    return out


def _columns_used(**entries) -> Dict[str, str]:
    return {k: e[2].strip() for k, e in entries.items() if e is not None}


def read_airdata_csv(path) -> FlightLog:
    """Parse an Airdata CSV export (imperial or metric). Rows with a duplicate time are
    dropped and unordered rows sorted, both counted in ``FlightLog.issues``."""
    tab = _read_table(path)
    tab.require(AIRDATA_REQUIRED, 'Airdata')
    c = {n: tab.col(n) for n in AIRDATA_REQUIRED}
    ms_entry = c['time']
    elapsed = tab.num(ms_entry)          # the ms column -> seconds by its unit factor
    t = _start_plus_elapsed(_whole_seconds(tab, c['datetime']), elapsed, tab.path,
                            ms_entry[2].strip())
    issues: Dict[str, int] = {}
    log = FlightLog(
        t=t, lat=tab.num(c['latitude'], si=False), lon=tab.num(c['longitude'], si=False),
        alt=tab.num(c['altitude_above_seaLevel']),
        vel_ned=np.stack([tab.num(c['xSpeed']), tab.num(c['ySpeed']),
                          tab.num(c['zSpeed'])], axis=1),
        heading_deg=tab.num(c['compass_heading']) % 360.0, pitch_deg=tab.num(c['pitch']),
        roll_deg=tab.num(c['roll']),
        gps_level=_gps_level(tab, c['gpslevel'], issues), issues=issues,
        layout='airdata', path=str(tab.path),
        columns=_columns_used(t=ms_entry, lat=c['latitude'], lon=c['longitude'],
                              alt=c['altitude_above_seaLevel'], vel_n=c['xSpeed'],
                              heading=c['compass_heading'], gps_level=c['gpslevel']))
    return clean_log(log)


# ----------------------------------------------------------------------------- OSD layouts
def _rfc3339(tab: _Table, entry) -> Tuple[np.ndarray, bool]:
    """(R,) UTC seconds of RFC 3339 stamps (``datetime.fromisoformat``: ``Z`` or a
    ``+hh:mm`` offset, a fraction up to microseconds; no zone = UTC) and whether any
    carries a non-zero fraction of a second."""
    out = np.empty(len(tab.rows), np.float64)
    frac_any = False
    for i, s in enumerate(tab.strings(entry)):
        try:
            # RFC 3339 allows lower-case t / z, fromisoformat does not
            d = datetime.fromisoformat(s.upper())
        except ValueError as e:
            raise RecordingError(tab.path, entry[2].strip(),
                                 f'row {tab.lines[i]}: cannot parse {s!r} (want RFC 3339, '
                                 f'e.g. 2024-06-01T07:00:00.100Z): {e}') from None
        if d.tzinfo is None:
            d = d.replace(tzinfo=timezone.utc)
        # whole seconds as an integer, then the fraction: no float rounding of the second
        out[i] = int(d.replace(microsecond=0).timestamp()) + d.microsecond / US_PER_S
        frac_any = frac_any or d.microsecond != 0
    return out, frac_any


def _osd_altitude(tab: _Table):
    """(R,) altitude above sea level: ``OSD.altitude``, else ``OSD.height`` +
    ``HOME.altitude``; and the columns used."""
    alt = tab.col('OSD.altitude')
    if alt is not None:
        return tab.num(alt), {'alt': alt}
    h, home = tab.col('OSD.height'), tab.col('HOME.altitude')
    if h is None or home is None:
        raise RecordingError(tab.path, '<header>', 'no altitude: need OSD.altitude or '
                                                   'OSD.height + HOME.altitude')
    return tab.num(h) + tab.num(home), {'alt': h, 'home_alt': home}


_OSD_REQUIRED = ('OSD.latitude', 'OSD.longitude', 'OSD.xSpeed', 'OSD.ySpeed', 'OSD.zSpeed',
                 'OSD.pitch', 'OSD.roll', 'OSD.yaw', 'OSD.gpsLevel')


def _osd_log(tab: _Table, t: np.ndarray, layout: str, time_entry, lat=None, lon=None,
             alt=None, extra_cols=None) -> FlightLog:
    """The common OSD.* fields of dji-log-parser and FlightReader exports."""
    c = {n: tab.col(n) for n in _OSD_REQUIRED}
    yaw = tab.col('OSD.yaw', '360') or c['OSD.yaw']
    cols = {}
    if alt is None:
        alt, alt_cols = _osd_altitude(tab)
        cols.update(alt_cols)
    if lat is None:
        lat, lon = tab.num(c['OSD.latitude'], si=False), tab.num(c['OSD.longitude'], si=False)
        cols.update(lat=c['OSD.latitude'], lon=c['OSD.longitude'])
    yaw_unit = (yaw[1] or '').strip()
    yaw_deg = tab.num((yaw[0], None, yaw[2]) if yaw_unit == '360' else yaw)
    issues: Dict[str, int] = {}
    log = FlightLog(
        t=t, lat=lat, lon=lon, alt=alt,
        vel_ned=np.stack([tab.num(c['OSD.xSpeed']), tab.num(c['OSD.ySpeed']),
                          tab.num(c['OSD.zSpeed'])], axis=1),
        heading_deg=yaw_deg % 360.0, pitch_deg=tab.num(c['OSD.pitch']),
        roll_deg=tab.num(c['OSD.roll']),
        gps_level=_gps_level(tab, c['OSD.gpsLevel'], issues), issues=issues,
        layout=layout, path=str(tab.path))
    cols.update(t=time_entry, vel_n=c['OSD.xSpeed'], heading=yaw, gps_level=c['OSD.gpsLevel'])
    cols.update(extra_cols or {})
    log.columns = _columns_used(**cols)
    return log


def read_dji_log_parser_csv(path) -> FlightLog:
    """Parse a dji-log-parser CSV. Time from ``CUSTOM.dateTime``; when no stamp has a
    fraction of a second (1 s resolution), sub-second time comes from ``OSD.flyTime`` as
    for Airdata's ms column (the module docstring)."""
    tab = _read_table(path)
    tab.require(('CUSTOM.dateTime',) + _OSD_REQUIRED, 'dji-log-parser')
    dt = tab.col('CUSTOM.dateTime')
    t, has_frac = _rfc3339(tab, dt)
    time_entry = dt
    stalled = np.zeros(len(t), bool)
    if not has_frac:
        fly = tab.col('OSD.flyTime')
        if fly is not None:
            elapsed = tab.num(fly)
            stalled = _stalled_fly_time(t, elapsed)
            t = _start_plus_elapsed(t, elapsed, tab.path, fly[2].strip(), use=~stalled)
            time_entry = fly
        elif len(t) > 1 and np.any(np.diff(t) == 0):
            raise RecordingError(tab.path, dt[2].strip(),
                                 'stamps have 1 s resolution and several rows share a second, '
                                 'but there is no OSD.flyTime column for sub-second time')
    log = _osd_log(tab, t, 'dji-log-parser', time_entry)
    if stalled.any():
        log = log.select(~stalled)
        log.issues['stalled_fly_time'] = int(stalled.sum())
    return clean_log(log)


def _stalled_fly_time(secs: np.ndarray, fly: np.ndarray) -> np.ndarray:
    """(R,) bool: rows whose ``OSD.flyTime`` (R,) repeats the previous row's while the
    whole-second stamp ``secs`` (R,) has moved on since that value first appeared (the
    counter stops on the ground, before take-off and after landing). Their sub-second
    time is unknown: they are dropped (``stalled_fly_time``) and left out of the log-start
    bound. A repeat within the same second is an ordinary duplicate row
    (``duplicate_time``, by ``clean_log``)."""
    out = np.zeros(len(fly), bool)
    first = 0                                  # the row where the current value appeared
    for i in range(1, len(fly)):
        if np.isfinite(fly[i]) and fly[i] == fly[i - 1]:
            out[i] = secs[i] > secs[first]
        else:
            first = i
    return out


def _rtk_valid(lat, lon, alt) -> np.ndarray:
    return (np.isfinite(lat) & np.isfinite(lon) & np.isfinite(alt) & (np.abs(lat) <= 90)
            & (np.abs(lon) <= 180) & ~((lat == 0) & (lon == 0)))


def read_flightreader_csv(path) -> FlightLog:
    """Parse a FlightReader / PhantomHelp CSV (``sep=`` line optional, ``,``/``;``/tab
    separated, decimal commas when not ``,``). Time from ``CUSTOM.updateTime [epoch]`` (ms).
    Position from the RTK columns where they are present and valid, else OSD (counted in
    ``FlightLog.sources``)."""
    tab = _read_table(path)
    tab.require(_OSD_REQUIRED, 'FlightReader')
    epoch = tab.col('CUSTOM.updateTime', EPOCH_UNIT)
    if epoch is None:
        raise RecordingError(tab.path, 'CUSTOM.updateTime [epoch]',
                             'missing: FlightReader time needs the epoch (ms) column')
    ms = tab.num((epoch[0], None, epoch[2]))
    if not np.isfinite(ms).any():
        raise RecordingError(tab.path, epoch[2].strip(), 'no row has a time: the column '
                                                         'is empty')
    t = ms / MS_PER_S
    lat = tab.num(tab.col('OSD.latitude'), si=False)
    lon = tab.num(tab.col('OSD.longitude'), si=False)
    alt, cols = _osd_altitude(tab)
    cols.update(lat=tab.col('OSD.latitude'), lon=tab.col('OSD.longitude'))
    sources = {}
    r_lat, r_lon = tab.col('RTK.aircraftLatitude'), tab.col('RTK.aircraftLongitude')
    r_alt = tab.col('RTK.aircraftHeight')
    mismatch = None
    if r_lat is not None and r_lon is not None and r_alt is not None:
        a, b, h = tab.num(r_lat, si=False), tab.num(r_lon, si=False), tab.num(r_alt)
        ok = _rtk_valid(a, b, h)
        mismatch = _rtk_osd_altitude_check(h, alt, ok, tab.path, r_alt, cols['alt'])
        lat, lon, alt = np.where(ok, a, lat), np.where(ok, b, lon), np.where(ok, h, alt)
        sources = {'rtk': int(ok.sum()), 'osd': int((~ok).sum())}
        cols.update(rtk_lat=r_lat, rtk_lon=r_lon, rtk_alt=r_alt)
    log = _osd_log(tab, t, 'flightreader', epoch, lat, lon, alt, cols)
    log.sources = sources
    if mismatch is not None:
        log.issues['rtk_osd_altitude_mismatch'], text = mismatch
        log.warnings.append(text)
    return clean_log(log)


def _rtk_osd_altitude_check(rtk_alt: np.ndarray, osd_alt: np.ndarray, rtk_ok: np.ndarray,
                            path, rtk_entry, osd_entry) -> Optional[Tuple[int, str]]:
    """On the rows where both the RTK height and the OSD altitude (R,) are valid, the
    median of RTK - OSD; beyond :data:`RTK_OSD_ALT_TOLERANCE_M` returns ``(rows compared,
    warning)``, else None."""
    both = rtk_ok & np.isfinite(osd_alt)
    if not both.any():
        return None
    med = float(np.median(rtk_alt[both] - osd_alt[both]))
    if abs(med) <= RTK_OSD_ALT_TOLERANCE_M:
        return None
    return int(both.sum()), (
        f'rtk_osd_altitude_mismatch: {path}: median {rtk_entry[2].strip()} - '
        f'{osd_entry[2].strip()} = {med:+.2f} m over {int(both.sum())} rows with both '
        f'(tolerance {RTK_OSD_ALT_TOLERANCE_M} m): the two are probably in different '
        'datums (ellipsoid vs sea level) or the barometer drifted; the RTK height is used '
        'where valid, the OSD altitude elsewhere, so positions jump between them')


# ----------------------------------------------------------------------------- writers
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


# ----------------------------------------------------------------------------- cleaning
def clean_log(log: FlightLog) -> FlightLog:
    """Drop rows without a time or a position, sort by time, drop duplicate stamps, then
    rows without a velocity or a heading (the pose needs both); count each by reason."""
    issues = dict(log.issues)

    def drop_bad(log, ok, reason):
        if (~ok).any():
            issues[reason] = issues.get(reason, 0) + int((~ok).sum())
            log = log.select(ok)
        return log

    log = drop_bad(log, np.isfinite(log.t), 'no_time')
    log = drop_bad(log, np.isfinite(log.lat) & np.isfinite(log.lon) & np.isfinite(log.alt),
                   'no_position')
    order = np.argsort(log.t, kind='stable')
    unordered = int((np.diff(log.t) < 0).sum())
    if unordered:
        issues['unordered_time'] = issues.get('unordered_time', 0) + unordered
    log = log.select(order)
    dup = np.zeros(len(log), bool)
    dup[1:] = np.diff(log.t) <= 0
    log = drop_bad(log, ~dup, 'duplicate_time')
    log = drop_bad(log, np.all(np.isfinite(log.vel_ned), axis=1), 'no_velocity')
    log = drop_bad(log, np.isfinite(log.heading_deg), 'no_heading')
    log.issues = issues
    return log


# ----------------------------------------------------------------------------- dispatch
READERS = {'airdata': read_airdata_csv, 'dji-log-parser': read_dji_log_parser_csv,
           'flightreader': read_flightreader_csv}
WRITERS = {'airdata': write_airdata_csv, 'dji-log-parser': write_dji_log_parser_csv,
           'flightreader': write_flightreader_csv}


def detect_layout(path) -> str:
    """The layout of a DJI CSV export from its header (one of ``LAYOUTS``): Airdata by its
    lower-case names; OSD.* names with a ``sep=`` line or ``CUSTOM.updateTime [epoch]`` are
    FlightReader, else with ``CUSTOM.dateTime`` dji-log-parser, else with bracketed units
    FlightReader."""
    path = Path(path)
    if not path.is_file():
        raise RecordingError(path, '<file>', 'flight log missing')
    with open(path, errors='replace') as f:
        head = ''.join(f.readline() for _ in range(2))
    sep, h, header = _header_names(path, head)
    parsed = [parse_header(c) for c in header]
    names = {n for n, _ in parsed}
    if {'time', 'datetime', 'latitude', 'xSpeed'} <= names:
        return 'airdata'
    if 'OSD.latitude' in names:
        epoch = any(n == 'CUSTOM.updateTime' and (u or '').lower() == EPOCH_UNIT
                    for n, u in parsed)
        if h == 1 or epoch:
            return 'flightreader'
        if 'CUSTOM.dateTime' in names:
            return 'dji-log-parser'
        if any(u is not None for n, u in parsed if n.startswith(('OSD.', 'CUSTOM.'))):
            return 'flightreader'
    first = head.splitlines()[h] if head.splitlines() else ''
    raise RecordingError(path, '<header>', f'unknown flight-log layout; supported: '
                                           f'{sorted(READERS)} (Airdata: time(millisecond), '
                                           f'datetime(utc), latitude, xSpeed; dji-log-parser: '
                                           f'CUSTOM.dateTime, OSD.*; FlightReader: sep= line or '
                                           f'bracketed units, OSD.*); header starts '
                                           f'{first[:120]!r}')


def read_flight_log(path) -> FlightLog:
    """Read a DJI CSV export, detecting its layout from the header."""
    return READERS[detect_layout(path)](path)


def write_flight_log_csv(path, log: FlightLog, layout: str = 'airdata', **kw):
    """Write ``log`` in ``layout`` (one of ``LAYOUTS``); ``kw`` go to that writer."""
    if layout not in WRITERS:
        raise ValueError(f'unknown flight-log layout {layout!r}; known: {sorted(WRITERS)}')
    WRITERS[layout](path, log, **kw)
