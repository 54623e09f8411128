from pathlib import Path

import numpy as np
import pytest
from _recording_factory import set_csv_cell

from srcf_uav.recording import RecordingError
from srcf_uav_converters.dji_log_layouts import FlightLog, airdata_columns, parse_header
from srcf_uav_converters.dji_log_reader import read_flight_log
from srcf_uav_converters.dji_log_writer import (write_airdata_csv, write_dji_log_parser_csv,
                                                write_flight_log_csv, write_flightreader_csv)


def _log(n=50, rate=10.0, t0=1_700_000_000.0):
    t = t0 + np.arange(n) / rate
    return FlightLog(t=t, lat=48.1 + 1e-6 * np.arange(n), lon=11.5 + 2e-6 * np.arange(n),
                     alt=520.0 + 0.05 * np.arange(n),
                     vel_ned=np.stack([np.full(n, 1.5), np.full(n, -2.0), np.full(n, 0.3)], 1),
                     heading_deg=(350.0 + 1.0 * np.arange(n)) % 360, pitch_deg=np.full(n, -3.0),
                     roll_deg=np.full(n, 1.0), gps_level=np.full(n, 5))


def test_parse_header():
    assert parse_header(' xSpeed(mph)') == ('xSpeed', 'mph')
    assert parse_header('OSD.height [m]') == ('OSD.height', 'm')
    assert parse_header('gpslevel') == ('gpslevel', None)


@pytest.mark.parametrize('units', ['imperial', 'metric'])
def test_airdata_round_trip(tmp_path, units):
    log = _log()
    p = tmp_path / 'flight_log.csv'
    write_airdata_csv(p, log, units=units)
    header = p.read_text().splitlines()[0]
    assert ('(feet)' in header) == (units == 'imperial')
    assert ' xSpeed' in header  # the leading space of real exports
    back = read_flight_log(p)
    np.testing.assert_allclose(back.t, log.t, atol=1e-6)  # sub-second time from the ms column
    np.testing.assert_allclose(back.lat, log.lat, atol=1e-9)
    np.testing.assert_allclose(back.alt, log.alt, atol=1e-3)
    np.testing.assert_allclose(back.vel_ned, log.vel_ned, atol=1e-3)
    np.testing.assert_allclose(back.heading_deg, log.heading_deg % 360, atol=1e-3)
    assert back.rate_hz == pytest.approx(10.0)
    assert back.issues == {}


def test_duplicate_and_unordered_rows_are_counted(tmp_path):
    p = tmp_path / 'log.csv'
    write_airdata_csv(p, _log(20))
    lines = p.read_text().splitlines()
    body = lines[1:]
    body = body[:4] + [body[3]] + body[4:]         # a duplicate row
    body[10], body[11] = body[11], body[10]         # two rows swapped
    p.write_text('\n'.join([lines[0]] + body) + '\n')
    back = read_flight_log(p)
    assert back.issues == {'duplicate_time': 1, 'unordered_time': 1}
    assert len(back) == 20 and np.all(np.diff(back.t) > 0)


def test_unknown_unit_and_layout(tmp_path):
    p = tmp_path / 'log.csv'
    write_airdata_csv(p, _log(5))
    text = p.read_text().replace('altitude_above_seaLevel(feet)',
                                 'altitude_above_seaLevel(furlong)')
    p.write_text(text)
    with pytest.raises(RecordingError, match="altitude_above_seaLevel.*furlong"):
        read_flight_log(p)
    p.write_text('a,b,c\n1,2,3\n')
    with pytest.raises(RecordingError, match='unknown flight-log layout'):
        read_flight_log(p)
    with pytest.raises(RecordingError, match='flight log missing'):
        read_flight_log(tmp_path / 'nope.csv')


def test_bad_number_names_row_and_column(tmp_path):
    p = tmp_path / 'log.csv'
    write_airdata_csv(p, _log(5))
    set_csv_cell(p, 3, 'latitude', 'abc')
    with pytest.raises(RecordingError, match=r'field latitude: row 4'):
        read_flight_log(p, strict=True)
    # not strict: that row is dropped and counted, the other four are kept
    log = read_flight_log(p)
    assert len(log) == 4 and log.issues['bad_row'] == 1
    assert any('bad_row' in w and 'row 4' in w for w in log.warnings)


def test_bad_datetime_row_is_dropped_not_the_recording(tmp_path):
    """One unparseable datetime(utc) cell: strict raises naming the row; otherwise that row
    alone is dropped (the others keep their times) and counted as a log issue."""
    p = tmp_path / 'log.csv'
    write_airdata_csv(p, _log(6))
    good = read_flight_log(p, strict=True)
    set_csv_cell(p, 3, 'datetime(utc)', '2024-06-01 07:00:xx')
    with pytest.raises(RecordingError, match=r'field datetime\(utc\): row 4: cannot parse'):
        read_flight_log(p, strict=True)
    log = read_flight_log(p)
    assert len(log) == 5 and log.issues['bad_row'] == 1
    np.testing.assert_allclose(log.t, np.delete(good.t, 2))
    # a row with too few fields is left out the same way
    lines = p.read_text().splitlines()
    lines[5] = ','.join(lines[5].split(',')[:3])
    p.write_text('\n'.join(lines) + '\n')
    with pytest.raises(RecordingError, match=r'row 6 has 3 fields'):
        read_flight_log(p, strict=True)
    log = read_flight_log(p)
    assert len(log) == 4 and log.issues['bad_row'] == 2


def test_metric_columns_swap_units():
    cols = airdata_columns('metric')
    assert 'height_above_takeoff(meters)' in cols and ' xSpeed(m/s)' in cols


def _blank_cells(p, column_part, rows):
    lines = p.read_text().splitlines()
    j = next(i for i, c in enumerate(lines[0].split(',')) if column_part in c)
    for k in rows:
        r = lines[k].split(',')
        r[j] = ''
        lines[k] = ','.join(r)
    p.write_text('\n'.join(lines) + '\n')


def test_rows_without_time_or_heading_are_dropped_and_counted(tmp_path):
    p = tmp_path / 'log.csv'
    log = _log(20)
    write_airdata_csv(p, log)
    _blank_cells(p, 'time(millisecond)', [3])           # one row without its ms stamp
    _blank_cells(p, 'compass_heading', [7, 8])
    back = read_flight_log(p)
    assert back.issues == {'no_time': 1, 'no_heading': 2}
    assert len(back) == 17 and np.all(np.isfinite(back.heading_deg))
    # the other rows keep their exact time (the empty cell does not shift the log start)
    keep = np.ones(20, bool)
    keep[[2, 6, 7]] = False
    np.testing.assert_allclose(back.t, log.t[keep], atol=1e-6)


def test_empty_time_column_or_no_valid_row(tmp_path):
    p = tmp_path / 'log.csv'
    write_airdata_csv(p, _log(5))
    _blank_cells(p, 'latitude', range(1, 6))
    back = read_flight_log(p)                           # no row left: empty, counted
    assert len(back) == 0 and back.issues == {'no_position': 5}
    _blank_cells(p, 'time(millisecond)', range(1, 6))
    with pytest.raises(RecordingError, match=r'field time\(millisecond\): no row has a time'):
        read_flight_log(p)


# ----------------------------------------------------------------------------- all layouts
# The simulator's flight, logged without noise, written in every layout and read back.
_ROOT = Path(__file__).resolve().parents[2]
_T0 = 1717225200.0
_OFFSET = 0.37


@pytest.fixture(scope='module')
def sim():
    from mmengine import Config

    from srcf_uav_converters.drones import get_drone
    from srcf_uav_converters.geo import PlatformFrame
    from srcf_uav_converters.simulator.flight_log import make_flight_log
    from srcf_uav_converters.simulator.trajectory import Flight
    cfg = Config.fromfile(str(_ROOT / 'configs/simulator/_base_/flight.py')).to_dict()
    flight = Flight.sample(cfg['flight'], np.random.default_rng(0), 6.0, _T0)
    o = cfg['log']['origin']
    frame = PlatformFrame(o['lat'], o['lon'], o['alt'])
    lc = dict(cfg['log'], rtk_noise=False, dropout_per_min=0.0, gap_per_min=0.0)
    log, _ = make_flight_log(flight, get_drone('m350rtk'), frame, lc,
                             np.random.default_rng(1), clock_offset_s=_OFFSET)
    return flight, frame, lc, log


LAYOUT_CASES = {
    'airdata-imperial': dict(csv_layout='airdata', units='imperial'),
    'airdata-metric': dict(csv_layout='airdata', units='metric'),
    'dji-log-parser': dict(csv_layout='dji-log-parser'),
    'flightreader-imperial': dict(csv_layout='flightreader', units='imperial'),
    'flightreader-metric': dict(csv_layout='flightreader', units='metric'),
    'flightreader-semicolon': dict(csv_layout='flightreader', units='metric', csv_sep=';'),
    'flightreader-rtk': dict(csv_layout='flightreader', units='imperial', csv_rtk_columns=True),
}


def _check_against_truth(back, flight, frame, n):
    """Positions within 1 cm, velocities within 0.01 m/s of the simulator's truth."""
    assert len(back) == n and back.issues == {}
    truth = flight.states_at(back.t - _OFFSET)         # rows are on the drone clock
    xyz = frame.to_platform(back.lat, back.lon, back.alt)
    assert np.abs(xyz - truth.position).max() < 0.01
    vxy = frame.true_ne_to_grid(back.vel_ned[:, :2])   # the log's north is true north
    assert np.abs(vxy - truth.velocity[:, :2]).max() < 0.01
    assert np.abs(-back.vel_ned[:, 2] - truth.velocity[:, 2]).max() < 0.01
    h = np.radians(back.heading_deg)
    nose = frame.true_ne_to_grid(np.stack([np.cos(h), np.sin(h)], axis=1))
    yaw = np.arctan2(nose[:, 1], nose[:, 0])
    assert np.abs(np.angle(np.exp(1j * (yaw - truth.yaw)))).max() < np.radians(0.01)
    assert np.all((back.heading_deg >= 0) & (back.heading_deg < 360))


@pytest.mark.parametrize('case', sorted(LAYOUT_CASES))
def test_every_layout_parses_to_the_simulated_truth(sim, tmp_path, case):
    from srcf_uav_converters.dji_log_reader import detect_layout
    from srcf_uav_converters.simulator.flight_log import write_flight_log
    flight, frame, lc, log = sim
    opts = LAYOUT_CASES[case]
    p = tmp_path / 'flight_log.csv'
    write_flight_log(p, log, dict(lc, **opts))     # the simulator's writer, as configured
    assert detect_layout(p) == opts['csv_layout']
    back = read_flight_log(p)
    assert back.layout == opts['csv_layout']
    np.testing.assert_allclose(back.t, log.t, atol=1e-6)   # sub-second time
    assert back.rate_hz == pytest.approx(10.0)             # inferred from the rows
    np.testing.assert_array_equal(back.gps_level, log.gps_level)
    _check_against_truth(back, flight, frame, len(log))
    if opts.get('csv_rtk_columns'):
        assert back.sources == {'rtk': len(log), 'osd': 0}


def test_header_units_are_parsed_not_assumed(sim, tmp_path):
    """The same log in imperial and metric FlightReader files: the numbers differ by the
    unit factors, the parsed values do not."""
    _, _, _, log = sim
    a, b = tmp_path / 'imp.csv', tmp_path / 'met.csv'
    write_flightreader_csv(a, log, units='imperial')
    write_flightreader_csv(b, log, units='metric')
    head = a.read_text().splitlines()
    assert head[0] == 'sep=,' and 'OSD.xSpeed [MPH]' in head[1] and 'OSD.height [ft]' in head[1]
    assert 'OSD.xSpeed [m/s]' in b.read_text().splitlines()[1]
    ra, rb = read_flight_log(a), read_flight_log(b)
    np.testing.assert_allclose(ra.vel_ned, rb.vel_ned, atol=1e-4)
    np.testing.assert_allclose(ra.alt, rb.alt, atol=1e-4)
    assert ra.columns['vel_n'] == 'OSD.xSpeed [MPH]'


def test_semicolon_separator_and_decimal_comma(sim, tmp_path):
    flight, frame, _, log = sim
    for sep_line in (True, False):                 # the separator sniffed without sep=;
        p = tmp_path / f'eu_{sep_line}.csv'
        write_flightreader_csv(p, log, units='metric', sep=';', sep_line=sep_line)
        lines = p.read_text().splitlines()
        assert (lines[0] == 'sep=;') == sep_line
        row = lines[2 if sep_line else 1].split(';')
        assert ',' in row[3] and '.' not in row[3]         # OSD.latitude with a decimal comma
        back = read_flight_log(p)
        assert back.layout == 'flightreader'
        _check_against_truth(back, flight, frame, len(log))


def test_dji_log_parser_whole_second_stamps_use_fly_time(sim, tmp_path):
    flight, frame, _, log = sim
    p = tmp_path / 'dlp.csv'
    write_dji_log_parser_csv(p, log, subsecond=False)
    stamps = [r.split(',')[0] for r in p.read_text().splitlines()[1:4]]
    assert '.' not in stamps[0] and stamps[0] == stamps[1]   # 1 s resolution
    back = read_flight_log(p)
    np.testing.assert_allclose(back.t, log.t, atol=1e-6)
    assert back.columns['t'] == 'OSD.flyTime'
    _check_against_truth(back, flight, frame, len(log))
    # RFC 3339 with a zone offset is honoured
    q = tmp_path / 'zone.csv'
    write_dji_log_parser_csv(q, log)
    lines = q.read_text().splitlines()
    first = lines[1].split(',')[0]                   # e.g. 2024-06-01T06:59:59.000Z
    hour = int(first[11:13])
    lines[1] = f'{first[:11]}{hour + 2:02d}{first[13:-1]}+02:00' + lines[1][len(first):]
    q.write_text('\n'.join(lines) + '\n')
    assert read_flight_log(q).t[0] == pytest.approx(log.t[0], abs=1e-6)


def test_rtk_columns_preferred_where_valid(sim, tmp_path):
    """OSD positions off by ~10 m (altitude 20 m), RTK columns exact except a few rows
    without a fix: those rows fall back to OSD and are counted; the altitude disagreement
    is reported."""
    flight, frame, _, log = sim
    rtk = np.stack([log.lat, log.lon, log.alt], axis=1)
    osd = log.select(np.ones(len(log), bool))
    osd.lat = log.lat + 1e-4
    osd.alt = log.alt + 20.0
    no_fix = np.zeros(len(log), bool)
    no_fix[[3, 4, 10]] = True
    rtk[no_fix] = np.nan
    rtk[20, :2] = 0.0                             # 0/0: an invalid RTK solution
    no_fix[20] = True
    p = tmp_path / 'rtk.csv'
    write_flightreader_csv(p, osd, units='metric', sep=';', rtk=rtk)
    back = read_flight_log(p)
    assert back.sources == {'rtk': len(log) - 4, 'osd': 4}
    assert back.issues == {'rtk_osd_altitude_mismatch': len(log) - 4}
    assert '-20.00 m' in back.warnings[0]
    np.testing.assert_allclose(back.lat[~no_fix], log.lat[~no_fix], atol=1e-9)
    np.testing.assert_allclose(back.alt[~no_fix], log.alt[~no_fix], atol=1e-3)
    np.testing.assert_allclose(back.lat[no_fix], osd.lat[no_fix], atol=1e-9)
    np.testing.assert_allclose(back.alt[no_fix], osd.alt[no_fix], atol=1e-3)


@pytest.mark.parametrize('layout,column,bad', [
    ('flightreader', 'OSD.xSpeed [MPH]', 'OSD.xSpeed [furlong/fortnight]'),
    ('flightreader', 'OSD.altitude [ft]', 'OSD.altitude [cubit]'),
    ('dji-log-parser', 'OSD.ySpeed', 'OSD.ySpeed [parsec/h]'),
])
def test_unparseable_unit_names_file_and_column(sim, tmp_path, layout, column, bad):
    _, _, _, log = sim
    p = tmp_path / 'log.csv'
    write_flight_log_csv(p, log, layout)
    p.write_text(p.read_text().replace(column, bad, 1))
    with pytest.raises(RecordingError, match='cannot parse unit') as e:
        read_flight_log(p)
    assert e.value.path == str(p) and e.value.field == bad
    assert str(p) in str(e.value) and bad in str(e.value)


def test_unknown_layout_and_broken_osd_files_name_file_and_column(sim, tmp_path):
    _, _, _, log = sim
    p = tmp_path / 'odd.csv'
    p.write_text('sep=,\nfoo [m],bar\n1,2\n')
    with pytest.raises(RecordingError, match='unknown flight-log layout') as e:
        read_flight_log(p)
    assert e.value.path == str(p) and str(p) in str(e.value)
    # FlightReader without its epoch column
    write_flightreader_csv(p, log)
    p.write_text(p.read_text().replace('CUSTOM.updateTime [epoch]', 'CUSTOM.updateTime [x]'))
    with pytest.raises(RecordingError, match=r'CUSTOM.updateTime \[epoch\]: missing'):
        read_flight_log(p)
    # dji-log-parser: a broken stamp names the column and the file line
    write_dji_log_parser_csv(p, log)
    lines = p.read_text().splitlines()
    lines[5] = 'yesterday' + lines[5][lines[5].index(','):]
    p.write_text('\n'.join(lines) + '\n')
    with pytest.raises(RecordingError, match=r'field CUSTOM.dateTime: row 6: cannot parse'):
        read_flight_log(p, strict=True)
    assert read_flight_log(p).issues['bad_row'] == 1
    # a required OSD column missing
    write_dji_log_parser_csv(p, log)
    p.write_text(p.read_text().replace('OSD.gpsLevel', 'OSD.gpsLvl'))
    with pytest.raises(RecordingError, match=r"missing columns \['OSD.gpsLevel'\]"):
        read_flight_log(p)
    # a decimal-comma file: a non-number names its column and line
    write_flightreader_csv(p, log, sep=';')
    lines = p.read_text().splitlines()
    cells = lines[4].split(';')
    cells[3] = 'n/a'
    lines[4] = ';'.join(cells)
    p.write_text('\n'.join(lines) + '\n')
    with pytest.raises(RecordingError, match=r'field OSD.latitude: row 5: not a number'):
        read_flight_log(p, strict=True)
    assert read_flight_log(p).issues['bad_row'] == 1


# ----------------------------------------------------------------------------- fixtures
# Hand-written exports with literal expected SI values: independent of the writers and of
# UNIT_FACTORS (a wrong factor fails here). T0 = 2024-06-01T07:00:00Z.
_T0_UTC = 1717225200.0
_KNOT = 1852.0 / 3600.0              # m/s per knot (the definition)

AIRDATA_IMPERIAL = '''\
time(millisecond),datetime(utc),latitude,longitude,altitude_above_seaLevel(feet),satellites,\
gpslevel, xSpeed(mph), ySpeed(mph), zSpeed(mph), compass_heading(degrees), pitch(degrees),\
 roll(degrees)
0,2024-06-01 07:00:00,22.3,114.17,1000,18,5,10,-20,1,90,-2,1
500,2024-06-01 07:00:00,22.30001,114.17002,1010,18,5,0,0,0,359.5,0,0
1000,2024-06-01 07:00:01,22.30002,114.17004,0,18,,0,0,0,0,0,0
'''
AIRDATA_METRIC_KMH = '''\
time(millisecond),datetime(utc),latitude,longitude,altitude_above_seaLevel(meters),gpslevel,\
 xSpeed(km/h), ySpeed(km/h), zSpeed(km/h), compass_heading(degrees), pitch(degrees),\
 roll(degrees)
0,2024-06-01 07:00:00,22.3,114.17,100,5,36,-7.2,3.6,10,0,0
200,2024-06-01 07:00:00,22.3,114.17,100.5,5,0,0,0,20,0,0
'''
DJI_LOG_PARSER = '''\
CUSTOM.dateTime,OSD.latitude,OSD.longitude,OSD.height,HOME.altitude,OSD.xSpeed,OSD.ySpeed,\
OSD.zSpeed,OSD.pitch,OSD.roll,OSD.yaw,OSD.gpsLevel
2024-06-01T07:00:00.250Z,22.3,114.17,30,12.5,3.5,-1.25,0.5,-4,2,-90,5
2024-06-01T09:00:00.5+02:00,22.3,114.17,31,12.5,0,0,0,0,0,179.5,4
2024-06-01t07:00:00.75z,22.3,114.17,32,12.5,0,0,0,0,0,0,
'''
FLIGHTREADER_IMPERIAL = '''\
sep=,
CUSTOM.updateTime [epoch],OSD.latitude,OSD.longitude,OSD.altitude [ft],OSD.xSpeed [MPH],\
OSD.ySpeed [knots],OSD.zSpeed [ft/s],OSD.pitch,OSD.roll,OSD.yaw,OSD.yaw [360],OSD.gpsLevel
1717225200000,22.3,114.17,1000,10,1,1,0,0,-90,270,5
1717225200100,22.3,114.17,500,-10,2,-1,0,0,0,0,5
'''
FLIGHTREADER_SEMICOLON_RTK = '''\
sep=;
CUSTOM.updateTime [epoch];OSD.latitude;OSD.longitude;OSD.altitude [m];OSD.xSpeed [m/s];\
OSD.ySpeed [m/s];OSD.zSpeed [m/s];OSD.pitch;OSD.roll;OSD.yaw;OSD.gpsLevel;\
RTK.aircraftLatitude;RTK.aircraftLongitude;RTK.aircraftHeight [m]
1717225200000;22,3;114,17;50,5;10,5;0;0;0;0;0;5;22,30000001;114,17000002;50,25
1717225200200;22,3;114,17;51;0;0;0;0;0;0;5;;;
'''


def _fixture(tmp_path, text, name='log.csv'):
    p = tmp_path / name
    p.write_text(text)
    return read_flight_log(p)


def test_fixture_airdata_imperial_literal_values(tmp_path):
    log = _fixture(tmp_path, AIRDATA_IMPERIAL)
    assert log.layout == 'airdata'
    np.testing.assert_allclose(log.t - _T0_UTC, [0.0, 0.5, 1.0], atol=1e-6)
    np.testing.assert_allclose(log.alt, [304.8, 307.848, 0.0], atol=1e-9)   # 1000, 1010 ft
    np.testing.assert_allclose(log.vel_ned[0], [4.4704, -8.9408, 0.44704], atol=1e-9)
    np.testing.assert_allclose(log.heading_deg, [90.0, 359.5, 0.0])
    np.testing.assert_allclose(log.lat, [22.3, 22.30001, 22.30002])
    # a blank gpslevel cell is level 0, counted (the row is kept)
    np.testing.assert_array_equal(log.gps_level, [5, 5, 0])
    assert log.issues == {'no_gps_level': 1}


def test_fixture_airdata_kmh_literal_values(tmp_path):
    log = _fixture(tmp_path, AIRDATA_METRIC_KMH)
    np.testing.assert_allclose(log.vel_ned[0], [10.0, -2.0, 1.0], atol=1e-9)  # 36 km/h etc.
    np.testing.assert_allclose(log.alt, [100.0, 100.5])
    np.testing.assert_allclose(log.t - _T0_UTC, [0.0, 0.2], atol=1e-6)
    assert log.issues == {}


def test_fixture_dji_log_parser_literal_values(tmp_path):
    log = _fixture(tmp_path, DJI_LOG_PARSER)
    assert log.layout == 'dji-log-parser'
    # Z, a +02:00 offset and lower-case t/z; fractions kept
    np.testing.assert_allclose(log.t - _T0_UTC, [0.25, 0.5, 0.75], atol=1e-6)
    np.testing.assert_allclose(log.alt, [42.5, 43.5, 44.5])           # height + HOME.altitude
    np.testing.assert_allclose(log.vel_ned[0], [3.5, -1.25, 0.5])     # SI, no units
    np.testing.assert_allclose(log.heading_deg, [270.0, 179.5, 0.0])   # yaw -180..180 -> 0-360
    np.testing.assert_array_equal(log.gps_level, [5, 4, 0])
    assert log.issues == {'no_gps_level': 1}


def test_fixture_flightreader_imperial_literal_values(tmp_path):
    log = _fixture(tmp_path, FLIGHTREADER_IMPERIAL)
    assert log.layout == 'flightreader'
    np.testing.assert_allclose(log.t - _T0_UTC, [0.0, 0.1], atol=1e-6)
    np.testing.assert_allclose(log.alt, [304.8, 152.4], atol=1e-9)     # 1000 ft, 500 ft
    np.testing.assert_allclose(log.vel_ned[:, 0], [4.4704, -4.4704], atol=1e-9)   # 10 mph
    np.testing.assert_allclose(log.vel_ned[:, 1], [_KNOT, 2 * _KNOT], atol=1e-9)  # knots
    np.testing.assert_allclose(log.vel_ned[:, 2], [0.3048, -0.3048], atol=1e-9)   # 1 ft/s
    np.testing.assert_allclose(log.heading_deg, [270.0, 0.0])          # the [360] column


def test_fixture_flightreader_semicolon_rtk_literal_values(tmp_path):
    log = _fixture(tmp_path, FLIGHTREADER_SEMICOLON_RTK)
    np.testing.assert_allclose(log.vel_ned[0], [10.5, 0.0, 0.0])       # decimal comma
    np.testing.assert_allclose(log.lat, [22.30000001, 22.3], atol=1e-12)   # RTK, then OSD
    np.testing.assert_allclose(log.alt, [50.25, 51.0])
    assert log.sources == {'rtk': 1, 'osd': 1}
    assert log.issues == {} and log.warnings == []      # 0.25 m apart: consistent


def test_rtk_osd_altitude_mismatch_is_reported(tmp_path):
    """An RTK height 30 m above the OSD altitude on every row with both (e.g. ellipsoid vs
    sea level): counted and warned with the median difference."""
    from srcf_uav_converters.dji_log_layouts import RTK_OSD_ALT_TOLERANCE_M
    text = FLIGHTREADER_SEMICOLON_RTK.replace(';50,25\n', ';80,5\n')
    log = _fixture(tmp_path, text)
    assert log.issues == {'rtk_osd_altitude_mismatch': 1}
    assert len(log.warnings) == 1 and log.warnings[0].startswith('rtk_osd_altitude_mismatch')
    assert '+30.00 m' in log.warnings[0] and str(RTK_OSD_ALT_TOLERANCE_M) in log.warnings[0]
    assert str(tmp_path / 'log.csv') in log.warnings[0]
    np.testing.assert_allclose(log.alt, [80.5, 51.0])                  # RTK where valid


def test_stalled_fly_time_is_its_own_reason(tmp_path):
    """dji-log-parser with whole-second stamps: after landing OSD.flyTime stops while the
    stamps go on. Those rows are dropped as `stalled_fly_time` (not `duplicate_time`) and
    do not shift the log start; a repeated row within its second stays a duplicate."""
    head = ('CUSTOM.dateTime,OSD.flyTime,OSD.latitude,OSD.longitude,OSD.altitude,OSD.xSpeed,'
            'OSD.ySpeed,OSD.zSpeed,OSD.pitch,OSD.roll,OSD.yaw,OSD.gpsLevel\n')
    rows = [('07:00:00', '0.0'), ('07:00:00', '0.5'), ('07:00:00', '0.5'),   # a duplicate
            ('07:00:01', '1.0'), ('07:00:01', '1.5'),
            ('07:00:02', '1.5'), ('07:00:03', '1.5')]                         # landed
    text = head + ''.join(f'2024-06-01T{s}Z,{f},22.3,114.17,50,0,0,0,0,0,0,5\n'
                          for s, f in rows)
    log = _fixture(tmp_path, text)
    assert log.issues == {'stalled_fly_time': 2, 'duplicate_time': 1}
    np.testing.assert_allclose(log.t - _T0_UTC, [0.0, 0.5, 1.0, 1.5], atol=1e-6)
