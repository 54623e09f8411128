"""Readers of the DJI CSV export layouts (:data:`~srcf_uav_converters.dji_log_layouts.LAYOUTS`)
into a :class:`~srcf_uav_converters.dji_log_layouts.FlightLog`: the layout detected from the
header (:func:`detect_layout`, :func:`read_flight_log`), the cells parsed with their units,
rows without a time, position, velocity or heading dropped and counted (:func:`clean_log`).

Absolute time from a whole-second stamp plus an elapsed-time column (Airdata's ms column,
dji-log-parser's ``OSD.flyTime`` when ``CUSTOM.dateTime`` has no fraction): the log start
``E`` satisfies ``floor(E + ms_i / 1000) = datetime_i`` for every row, so
``E >= max_i(datetime_i - ms_i / 1000)``. We take that lower bound: it is exact whenever a
row falls on a whole UTC second (the simulator starts its logs so) and otherwise errs by
less than one row period, which the recording's clock offset (meta.json) absorbs.
"""
import csv
import re
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import numpy as np

from srcf_uav.recording import RecordingError

from .dji_log_layouts import (_SEPARATORS, EPOCH_UNIT, MS_PER_S, NO_GPS_LEVEL,
                              RTK_OSD_ALT_TOLERANCE_M, US_PER_S, FlightLog, parse_header,
                              unit_factor)

_SEP_LINE_RE = re.compile(r'^\s*"?sep=(.)"?\s*$')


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
    strict: bool = True
    #: body row index -> the error of its first unparseable cell (rows dropped, non-strict)
    bad: Dict[int, str] = field(default_factory=dict)
    #: rows already left out while splitting (too few fields), with their errors
    short: List[str] = field(default_factory=list)

    def reject(self, i: int, column: str, message: str):
        """A cell of body row ``i`` that cannot be parsed: raise under ``strict``, else
        mark the row to be dropped (counted as ``bad_row`` by :func:`drop_bad_rows`)."""
        err = RecordingError(self.path, column, f'row {self.lines[i]}: {message}')
        if self.strict:
            raise err
        self.bad.setdefault(i, str(err))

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
                self.reject(i, raw.strip(), f'not a number: {r[j]!r}')
                out[i] = np.nan
        return out * fac


def _lines(text: str) -> List[str]:
    r"""The lines of a file read in text mode (``\r\n`` / ``\r`` already ``\n``), split at
    ``\n`` only: ``str.splitlines`` also splits at ``\f``, ``\v``, ``\x1c``-``\x1e``,
    ``\x85``, U+2028 and U+2029, which would cut one row with such a byte into two (both
    counted bad, and every later row number off by one)."""
    lines = text.split('\n')
    if lines and lines[-1] == '':
        lines.pop()
    return lines


def _split_first_lines(path: Path, text: str):
    """``(sep, header_line_index, lines)``: the separator from a ``sep=`` line or sniffed
    from the header line (the most frequent of ``, ; tab``)."""
    lines = _lines(text)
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


def _read_table(path, strict: bool = True) -> _Table:
    """The CSV at ``path`` as a table; a row with too few fields raises under ``strict``,
    else it is left out and remembered in ``short``."""
    path = Path(path)
    if not path.is_file():
        raise RecordingError(path, '<file>', 'flight log missing')
    text = path.read_text(errors='replace')
    sep, h, header = _header_names(path, text)
    cols: Dict[str, List] = {}
    for j, raw in enumerate(header):
        name, unit = parse_header(raw)
        cols.setdefault(name, []).append((j, unit, raw))
    # one row per physical line: a stray quote in one cell must not swallow the lines after
    # it into one quoted field (rows lost uncounted); DJI exports have no multi-line cells
    rows, line_no, broken = [], [], {}
    for ln, line in enumerate(_lines(text)[h + 1:], start=h + 2):
        try:
            r = next(csv.reader([line], delimiter=sep), [])
        except csv.Error as e:        # e.g. a cell over the csv module's field size limit
            r, broken[ln] = [], str(e)
        if ln in broken or (r and any(x.strip() for x in r)):
            rows.append(r)
            line_no.append(ln)
    if not rows:
        raise RecordingError(path, '<rows>', 'no data rows')
    width = len(header)
    short = []
    for r, ln in zip(rows, line_no):
        if len(r) < width:
            why = (f'unreadable: {broken[ln]}' if ln in broken else
                   f'has {len(r)} fields, header has {width}')
            err = RecordingError(path, '<rows>', f'row {ln} {why}')
            if strict:
                raise err
            short.append(str(err))
    keep = [len(r) >= width for r in rows]
    rows = [r for r, k in zip(rows, keep) if k]
    line_no = [n for n, k in zip(line_no, keep) if k]
    if not rows:
        raise RecordingError(path, '<rows>', f'no parseable data rows ({short[0]})')
    return _Table(path, header, rows, line_no, sep, sep != ',', cols, strict, short=short)


def drop_bad_rows(tab: _Table, log: FlightLog, also: Optional[np.ndarray] = None
                  ) -> FlightLog:
    """Drop the rows of ``log`` (one per body row of ``tab``) with an unparseable cell
    (non-strict reading), counted as ``bad_row`` with the short rows left out while
    splitting and named in a warning; ``also`` (R,) bool: further rows to drop, counted by
    the caller."""
    ok = np.ones(len(log), bool) if also is None else ~also
    ok[list(tab.bad)] = False
    if not ok.all():
        log = log.select(ok)
    n = len(tab.bad) + len(tab.short)
    if not n:
        return log
    first = (tab.short + [tab.bad[i] for i in sorted(tab.bad)])[0]
    log.issues['bad_row'] = log.issues.get('bad_row', 0) + n
    log.warnings.append(f'bad_row: {n} unparseable rows dropped, the first: {first}')
    return log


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


_GPS_LEVEL_MAX = 255


def _gps_level(tab: _Table, entry, issues: Dict[str, int]) -> np.ndarray:
    """(R,) int GPS levels; a blank cell is :data:`NO_GPS_LEVEL`, counted as
    ``no_gps_level`` in ``issues``; a number that is no level (not a whole number 0..255:
    DJI writes 0-5 in a byte) is an unparseable cell (the row dropped as ``bad_row``, or
    raises with strict), not cast to an arbitrary int."""
    v = tab.num(entry, si=False)
    odd = np.isfinite(v) & ((v != np.round(v)) | (v < 0) | (v > _GPS_LEVEL_MAX))
    for i in np.flatnonzero(odd):
        tab.reject(int(i), entry[2].strip(), f'GPS level {tab.rows[i][entry[0]]!r} is not a '
                                             f'whole number 0..{_GPS_LEVEL_MAX}')
    v = np.where(odd, NO_GPS_LEVEL, v)
    blank = ~np.isfinite(v)
    if blank.any():
        issues['no_gps_level'] = issues.get('no_gps_level', 0) + int(blank.sum())
    return np.where(blank, NO_GPS_LEVEL, v).astype(int)


# ----------------------------------------------------------------------------- Airdata
AIRDATA_REQUIRED = ('time', 'datetime', 'latitude', 'longitude', 'altitude_above_seaLevel',
                    'xSpeed', 'ySpeed', 'zSpeed', 'compass_heading', 'pitch', 'roll', 'gpslevel')


def _whole_seconds(tab: _Table, entry) -> np.ndarray:
    """(R,) UTC seconds of Airdata's ``YYYY-MM-DD HH:MM:SS`` stamps."""
    out = np.empty(len(tab.rows), np.float64)
    for i, s in enumerate(tab.strings(entry)):
        try:
            out[i] = datetime.strptime(s, '%Y-%m-%d %H:%M:%S').replace(
                tzinfo=timezone.utc).timestamp()
        except ValueError:
            tab.reject(i, entry[2].strip(), f'cannot parse {s!r} (want YYYY-MM-DD HH:MM:SS)')
            out[i] = np.nan
    return out


def _columns_used(**entries) -> Dict[str, str]:
    return {k: e[2].strip() for k, e in entries.items() if e is not None}


def read_airdata_csv(path, strict: bool = False) -> FlightLog:
    """Parse an Airdata CSV export (imperial or metric). Rows with a duplicate time are
    dropped and unordered rows sorted, both counted in ``FlightLog.issues``."""
    tab = _read_table(path, strict)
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
    return clean_log(drop_bad_rows(tab, log))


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
            tab.reject(i, entry[2].strip(), f'cannot parse {s!r} (want RFC 3339, e.g. '
                                            f'2024-06-01T07:00:00.100Z): {e}')
            out[i] = np.nan
            continue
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


def read_dji_log_parser_csv(path, strict: bool = False) -> FlightLog:
    """Parse a dji-log-parser CSV. Time from ``CUSTOM.dateTime``; when no stamp has a
    fraction of a second (1 s resolution), sub-second time comes from ``OSD.flyTime`` as
    for Airdata's ms column (the module docstring)."""
    tab = _read_table(path, strict)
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
        log.issues['stalled_fly_time'] = int(stalled.sum())
    return clean_log(drop_bad_rows(tab, log, also=stalled))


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


def read_flightreader_csv(path, strict: bool = False) -> FlightLog:
    """Parse a FlightReader / PhantomHelp CSV (``sep=`` line optional, ``,``/``;``/tab
    separated, decimal commas when not ``,``). Time from ``CUSTOM.updateTime [epoch]`` (ms).
    Position from the RTK columns where they are present and valid, else OSD (counted in
    ``FlightLog.sources``)."""
    tab = _read_table(path, strict)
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
    return clean_log(drop_bad_rows(tab, log))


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
    first = _lines(head)[h] if len(_lines(head)) > h else ''
    raise RecordingError(path, '<header>', f'unknown flight-log layout; supported: '
                                           f'{sorted(READERS)} (Airdata: time(millisecond), '
                                           f'datetime(utc), latitude, xSpeed; dji-log-parser: '
                                           f'CUSTOM.dateTime, OSD.*; FlightReader: sep= line or '
                                           f'bracketed units, OSD.*); header starts '
                                           f'{first[:120]!r}')


def read_flight_log(path, strict: bool = False) -> FlightLog:
    """Read a DJI CSV export, detecting its layout from the header. A row with an
    unparseable cell is dropped and counted (``bad_row``), or raises with ``strict``."""
    return READERS[detect_layout(path)](path, strict)
