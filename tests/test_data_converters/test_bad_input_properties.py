"""Generated bad input for the converters (hypothesis), extending the hand-written cases of
``test_converter_bad_input.py``: DJI CSV exports of every layout with cells replaced by junk,
rows cut short, duplicated, shuffled or removed; ROS 2 PointCloud2 / Image / CameraInfo /
CompressedImage messages with mutated field lists, steps, data lengths and encodings; and
the converter on a factory recording with one file garbled. Every case ends in a named
:class:`RecordingError`, a counted skip or valid data -- never another exception, never a
row, point, message or key-frame candidate lost without being counted.

Valid inputs come from the project's writers (``dji_log_writer``, ``ros2_messages.make_*``,
the recording factory) and are then mutated. Bounded and reproducible: ``max_examples`` per
test (``SRCF_UAV_PROPERTY_EXAMPLES``, default 25), ``derandomize``, no example database."""
import csv
import io
import os
import shutil
import struct
import tempfile
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('hypothesis')
pytest.importorskip('pyproj')
from hypothesis import HealthCheck, event, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from srcf_uav.recording import Calibration, CameraCalib, RecordingError  # noqa: E402
from srcf_uav_converters import ros2_import, ros2_messages, uav_converter  # noqa: E402
from srcf_uav_converters.converter_config import REASONS, load_config  # noqa: E402
from srcf_uav_converters.dji_log_layouts import KEPT_ROW_ISSUES, FlightLog  # noqa: E402
from srcf_uav_converters.dji_log_reader import read_flight_log  # noqa: E402
from srcf_uav_converters.dji_log_writer import write_flight_log_csv  # noqa: E402
from srcf_uav_converters.ros2_messages import SKIP_REASONS, _FieldError, _Skip  # noqa: E402

try:
    from . import _recording_factory as rf
except ImportError:  # rootdir-style test collection (no package)
    import _recording_factory as rf

# per test; raise it for a longer search (SRCF_UAV_PROPERTY_EXAMPLES=1000), still derandomized
N_EXAMPLES = int(os.environ.get('SRCF_UAV_PROPERTY_EXAMPLES', 25))
PROPS = settings(max_examples=N_EXAMPLES, deadline=None, derandomize=True, database=None,
                 suppress_health_check=[HealthCheck.too_slow,
                                        HealthCheck.function_scoped_fixture])
JUNK = st.sampled_from(['', ' ', 'nan', 'NaN', 'inf', '-inf', '1e999', '-1e999', 'abc', '"',
                        '"x', 'x"', ',', ';', '\t', '1,5', '--', '0x10', '\x00', '9' * 400,
                        '2024-13-40 25:61:61', '2024-06-01T07:00:00.1+99:00', '1e308',
                        '-0', '+', '\x0c', '\x1e', '\u2028']) | st.text(
    st.characters(blacklist_categories=('Cs',), blacklist_characters='\r\n'), max_size=6)


# ============================================================================ DJI CSV
def _log(n=12, rate=10.0, t0=1_700_000_000.0) -> FlightLog:
    t = t0 + np.arange(n) / rate
    return FlightLog(t=t, lat=48.1 + 1e-6 * np.arange(n), lon=11.5 + 2e-6 * np.arange(n),
                     alt=520.0 + 0.05 * np.arange(n),
                     vel_ned=np.stack([np.full(n, 1.5), np.full(n, -2.0), np.full(n, 0.3)], 1),
                     heading_deg=(350.0 + np.arange(n)) % 360, pitch_deg=np.full(n, -3.0),
                     roll_deg=np.full(n, 1.0), gps_level=np.full(n, 5))


LOG = _log()
RTK = np.stack([LOG.lat, LOG.lon, LOG.alt], 1)
LAYOUTS = {  # name -> (layout, writer options, separator, header lines)
    'airdata-imperial': ('airdata', dict(units='imperial'), ',', 1),
    'airdata-metric': ('airdata', dict(units='metric'), ',', 1),
    'dji-log-parser': ('dji-log-parser', {}, ',', 1),
    'dji-log-parser-1s': ('dji-log-parser', dict(subsecond=False), ',', 1),
    'flightreader': ('flightreader', dict(rtk=RTK), ',', 2),
    'flightreader-semicolon': ('flightreader', dict(units='metric', sep=';'), ';', 2),
}


def _written(name: str) -> str:
    layout, kw, _, _ = LAYOUTS[name]
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / 'log.csv'
        write_flight_log_csv(p, LOG, layout, **kw)
        return p.read_text()


TEXTS = {name: _written(name) for name in LAYOUTS}


@st.composite
def mutated_csv(draw, header_edits: bool = False):
    """``(layout name, text, body rows)``: a written export with 1..6 row edits (or header
    cell edits); ``body rows`` counts the non-blank data lines the reader must account for."""
    name = draw(st.sampled_from(sorted(LAYOUTS)))
    _, _, sep, n_head = LAYOUTS[name]
    lines = TEXTS[name].splitlines()
    head, body = lines[:n_head], lines[n_head:]
    for _ in range(draw(st.integers(1, 6))):
        i = draw(st.integers(0, len(body) - 1))
        op = draw(st.sampled_from(['cell', 'cell', 'cut', 'duplicate', 'swap', 'delete',
                                   'blank', 'header'] if header_edits else
                                  ['cell', 'cell', 'cell', 'cut', 'duplicate', 'swap',
                                   'delete', 'blank']))
        cells = body[i].split(sep)
        if op == 'cell':
            cells[draw(st.integers(0, len(cells) - 1))] = draw(JUNK)
            body[i] = sep.join(cells)
        elif op == 'cut' and len(cells) > 1:
            body[i] = sep.join(cells[:draw(st.integers(1, len(cells) - 1))])
        elif op == 'duplicate':
            body.insert(i, body[i])
        elif op == 'swap':
            j = draw(st.integers(0, len(body) - 1))
            body[i], body[j] = body[j], body[i]
        elif op == 'delete' and len(body) > 1:
            del body[i]
        elif op == 'blank':
            body.insert(i, draw(st.sampled_from(['', '   ', sep * 3])))
        elif op == 'header':
            cols = head[-1].split(sep)
            j = draw(st.integers(0, len(cols) - 1))
            cols[j] = draw(JUNK | st.sampled_from(['OSD.xSpeed [furlong]', 'xSpeed(parsec)',
                                                   cols[j - 1]]))
            head[-1] = sep.join(cols)
    # a line with no content (blank, or edits left only separators / whitespace) is no row
    rows = sum(1 for line in body
               if any(c.strip() for c in next(csv.reader([line], delimiter=sep), [])))
    return name, '\n'.join(head + body) + '\n', rows


def _dropped(log: FlightLog) -> int:
    return sum(v for k, v in log.issues.items() if k not in KEPT_ROW_ISSUES)


def _read(text: str, strict: bool):
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / 'flight_log.csv'
        p.write_text(text)
        try:
            return read_flight_log(p, strict=strict), p
        except RecordingError as e:
            assert e.path == str(p), e
            assert e.field, e
            return e, p


def _check_log(log: FlightLog, rows: int):
    """Every body row is kept or counted; what is kept is usable (finite, time-ordered)."""
    assert len(log) + _dropped(log) == rows, (len(log), log.issues, rows)
    assert np.all(np.diff(log.t) > 0)
    for a in (log.t, log.lat, log.lon, log.alt, log.vel_ned, log.heading_deg):
        assert np.all(np.isfinite(a))
    assert np.all((log.heading_deg >= 0) & (log.heading_deg < 360))
    assert log.gps_level.dtype.kind == 'i'
    if log.issues.get('bad_row'):
        assert any(w.startswith('bad_row') for w in log.warnings)


@PROPS
@given(case=mutated_csv())
def test_flight_log_rows_mutated(case):
    """Junk cells, short / duplicated / swapped / removed rows, blank lines: non-strict
    gives a log accounting for every row (or a named error when nothing is usable); strict
    raises exactly when non-strict dropped an unparseable row."""
    name, text, rows = case
    got, _ = _read(text, strict=False)
    strict, _ = _read(text, strict=True)
    if isinstance(got, RecordingError):
        assert isinstance(strict, RecordingError)
        return
    _check_log(got, rows)
    if got.issues.get('bad_row'):
        assert isinstance(strict, RecordingError), got.issues
    else:
        assert isinstance(strict, FlightLog), strict
        assert strict.issues == got.issues and np.array_equal(strict.t, got.t)


@PROPS
@given(case=mutated_csv(header_edits=True))
def test_flight_log_header_mutated(case):
    """Header cells renamed, duplicated or given unknown units as well: a log accounting
    for every row, or a RecordingError naming the file and a column / the header."""
    name, text, rows = case
    for strict in (False, True):
        got, _ = _read(text, strict)
        if isinstance(got, FlightLog):
            _check_log(got, rows)


def test_regression_stray_quote_swallows_rows(tmp_path):
    """A cell starting with a quote opened a quoted field that ran over the following lines:
    those rows vanished uncounted (13 rows in, 12 out + 1 counted bad_row). Each line is
    now one row."""
    lines = TEXTS['airdata-imperial'].splitlines()
    cells = lines[3].split(',')
    cells[5] = '"x'
    lines[3] = ','.join(cells)
    p = tmp_path / 'log.csv'
    p.write_text('\n'.join(lines) + '\n')
    log = read_flight_log(p)
    assert len(log) == len(LOG) - 1 and log.issues == {'bad_row': 1}
    with pytest.raises(RecordingError, match='row 4'):
        read_flight_log(p, strict=True)


def test_regression_form_feed_in_a_cell(tmp_path):
    """A form feed (or \\x1c-\\x1e, \\x85, U+2028/9) in a cell: str.splitlines cut the row in
    two, counted twice (bad_row + no_time: 13 rows for 12) with later row numbers off by
    one. Lines are split at newlines only (float() takes '0\\x0c' as 0: the row is kept)."""
    lines = TEXTS['airdata-imperial'].splitlines()
    lines[1] = lines[1].replace(',', '\x0c,', 1)
    lines[5] = lines[5].replace(',', ',x', 1)            # an unparseable datetime: row 6
    p = tmp_path / 'log.csv'
    p.write_text('\n'.join(lines) + '\n')
    log = read_flight_log(p)
    assert len(log) == len(LOG) - 1 and log.issues == {'bad_row': 1}
    assert 'row 6:' in log.warnings[0]
    with pytest.raises(RecordingError, match='row 6:'):
        read_flight_log(p, strict=True)


@pytest.mark.parametrize('level', ['1e308', '-1', '4.5'])
def test_regression_gps_level_out_of_range(tmp_path, level):
    """A GPS level cell of 1e308 was cast to int64's minimum (numpy: undefined, a
    RuntimeWarning), 4.5 truncated to 4: now an unparseable cell (bad_row / strict)."""
    lines = TEXTS['airdata-metric'].splitlines()
    j = lines[0].split(',').index('gpslevel')
    cells = lines[4].split(',')
    cells[j] = level
    lines[4] = ','.join(cells)
    p = tmp_path / 'log.csv'
    p.write_text('\n'.join(lines) + '\n')
    log = read_flight_log(p)
    assert len(log) == len(LOG) - 1 and log.issues == {'bad_row': 1}
    assert set(log.gps_level) == {5}
    with pytest.raises(RecordingError, match='gpslevel: row 5: GPS level'):
        read_flight_log(p, strict=True)


def test_regression_cell_over_csv_field_limit(tmp_path):
    """A cell beyond the csv module's field size limit raised _csv.Error."""
    lines = TEXTS['dji-log-parser'].splitlines()
    cells = lines[2].split(',')
    cells[1] = '"' + 'x' * 200_000 + '"'
    lines[2] = ','.join(cells)
    p = tmp_path / 'log.csv'
    p.write_text('\n'.join(lines) + '\n')
    log = read_flight_log(p)
    assert len(log) == len(LOG) - 1 and log.issues == {'bad_row': 1}
    with pytest.raises(RecordingError, match='row 3 unreadable'):
        read_flight_log(p, strict=True)


# ============================================================================ ROS 2 messages
CFG = ros2_import.load_config(options=dict(show_progress=False)).to_dict()
TS = ros2_messages._typestore(CFG)
ROT = ros2_messages.axes_matrix(CFG)
STAMP = 1_700_000_000_000_000_000
BAG = Path('/bags/flight0')
SAMPLE = '/ti_mmwave/radar_scan_pcl #0 @ 1700000000000000000'
u32 = st.integers(0, 2 ** 32 - 1)
small = st.integers(0, 64)
finite = st.floats(-1e6, 1e6)
floats = st.floats(allow_nan=True, allow_infinity=True)


@st.composite
def pointclouds(draw):
    """A PointCloud2 from make_pointcloud2 with 1..4 edits of its layout or data."""
    n = draw(st.integers(0, 6))
    pts = np.asarray(draw(st.lists(st.lists(finite, min_size=6, max_size=6), min_size=n,
                                   max_size=n)), np.float64).reshape(n, 6)
    fields = draw(st.sampled_from([['x', 'y', 'z', 'intensity', 'velocity'],
                                   ['x', 'y', 'z', 'intensity'], ['x', 'y', 'z'],
                                   ['y', 'x', 'velocity', 'z']]))
    msg = ros2_messages.make_pointcloud2(TS, pts, STAMP, fields, ROT, 'ti_mmwave_0')
    PointField = TS.types['sensor_msgs/msg/PointField']
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(['point_step', 'row_step', 'width', 'height', 'data',
                                   'field', 'drop_field', 'dup_field', 'endian', 'nan']))
        if op in ('point_step', 'row_step', 'width', 'height'):
            setattr(msg, op, draw(small | u32))
        elif op == 'data':
            raw = msg.data.tobytes()
            k = draw(st.integers(0, len(raw)))
            raw = raw[:k] if draw(st.booleans()) else raw + draw(st.binary(max_size=64))
            msg.data = np.frombuffer(raw, np.uint8)
        elif op == 'nan' and msg.data.size >= 4:
            b = bytearray(msg.data.tobytes())
            i = draw(st.integers(0, len(b) - 4))
            b[i:i + 4] = struct.pack('<f', draw(st.sampled_from([np.nan, np.inf, 3e38])))
            msg.data = np.frombuffer(bytes(b), np.uint8)
        elif op == 'endian':
            msg.is_bigendian = not msg.is_bigendian
        elif msg.fields:
            i = draw(st.integers(0, len(msg.fields) - 1))
            f = msg.fields[i]
            if op == 'drop_field':
                del msg.fields[i]
            elif op == 'dup_field':
                msg.fields.append(f)
            else:
                msg.fields[i] = PointField(
                    name=draw(st.sampled_from([f.name, 'x', 'velocity', 'doppler', 'snr', '',
                                               'ring'])),
                    offset=draw(small | u32), datatype=draw(st.integers(0, 255)),
                    count=draw(st.integers(0, 4)))
    return msg


@PROPS
@given(msg=pointclouds())
def test_pointcloud2_mutated(msg):
    """A named RecordingError (required field missing), a counted bad_pointcloud skip, or
    finite (N, 6) float32 rows where N + the counted non-finite points = width x height."""
    try:
        ros2_import._fields_or_error(msg, CFG, BAG, SAMPLE)
        pts, missing, dropped = ros2_messages.radar_rows(msg, CFG, ROT)
    except RecordingError as e:
        assert e.path == str(BAG) and e.sample == SAMPLE
        assert e.field.startswith('PointCloud2.fields['), e
        return
    except _Skip as s:
        assert s.reason == 'bad_pointcloud' and s.field.startswith('PointCloud2.'), s
        return
    assert pts.dtype == np.float32 and pts.shape[1] == 6 and np.isfinite(pts).all()
    assert len(pts) + dropped == int(msg.width) * int(msg.height)
    assert set(missing) <= {'v_r', 'snr'}


@st.composite
def images(draw):
    h, w = draw(st.integers(1, 4)), draw(st.integers(1, 5))
    rgb = np.asarray(draw(st.lists(st.integers(0, 255), min_size=h * w * 3,
                                   max_size=h * w * 3)), np.uint8).reshape(h, w, 3)
    enc = draw(st.sampled_from(['rgb8', 'bgr8', 'rgba8', 'bgra8']))
    msg = ros2_messages.rgb_to_image(TS, rgb, STAMP, enc, CFG, 'rgb_camera_link')
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(['encoding', 'height', 'width', 'step', 'data']))
        if op == 'encoding':
            msg.encoding = draw(st.sampled_from(['mono8', 'RGB8', 'bgra8', 'mono16', '16UC1',
                                                 'yuv422', 'bayer_rggb8', '', 'jpeg']))
        elif op == 'data':
            k = draw(st.integers(0, msg.data.size))
            msg.data = msg.data[:k] if draw(st.booleans()) else np.concatenate(
                [msg.data, np.zeros(draw(st.integers(0, 40)), np.uint8)])
        else:
            setattr(msg, op, draw(st.integers(0, 40) | u32))
    return msg


@PROPS
@given(msg=images())
def test_image_mutated(msg):
    try:
        rgb = ros2_messages.image_to_rgb(msg, CFG)
    except _Skip as s:
        assert s.reason in ('unsupported_encoding', 'bad_image_size'), s
        assert s.field.startswith('Image.'), s
        return
    assert rgb.dtype == np.uint8 and rgb.shape == (int(msg.height), int(msg.width), 3)


CAM = CameraCalib(64, 48, 40.0, 41.0, 31.5, 23.5, 'rational_polynomial', [0.01] * 8)
USER_CALIB = Calibration(CAM, np.eye(4), np.eye(4), 22.3, 114.17, 10.0).to_dict()
del USER_CALIB['camera']


@st.composite
def camera_infos(draw):
    msg = ros2_messages.make_camera_info(TS, CAM, STAMP, 'rgb_camera_link', CFG)
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(['k', 'k', 'k_len', 'd', 'model', 'width', 'height',
                                   'binning_x']))
        if op == 'k' and msg.k.size:
            k = msg.k.copy()
            k[draw(st.integers(0, k.size - 1))] = draw(floats | st.sampled_from([0.0, -40.0]))
            msg.k = k
        elif op in ('k', 'k_len'):
            msg.k = np.asarray(draw(st.lists(finite, max_size=12)), np.float64)
        elif op == 'd':
            msg.d = np.asarray(draw(st.lists(floats | finite, max_size=9)), np.float64)
        elif op == 'model':
            msg.distortion_model = draw(st.sampled_from(['plumb_bob', 'rational_polynomial',
                                                         'equidistant', '', 'none', 'PLUMB']))
        else:
            setattr(msg, op, draw(st.integers(0, 3) | u32))
    return msg


@PROPS
@given(msg=camera_infos())
def test_camera_info_mutated(msg):
    """A _FieldError naming the CameraInfo field (the importer's RecordingError names the
    bag), or a camera block that calib.json accepts (else the error would name the user's
    calib JSON for a fault of the bag)."""
    try:
        cam = ros2_messages.camera_calib_from_info(msg, CFG)
    except _FieldError as e:
        assert e.field.startswith('CameraInfo.'), e
        return
    Calibration.from_dict(dict(USER_CALIB, camera=asdict(cam)), 'calib.json')


def test_regression_camera_info_bad_d_or_focal_length():
    """A non-finite distortion coefficient or a non-positive focal length was accepted, and
    the import then failed naming the user's calib JSON (camera.distortion / camera.fx)
    instead of the bag's CameraInfo."""
    msg = ros2_messages.make_camera_info(TS, CAM, STAMP, 'rgb_camera_link', CFG)
    d = msg.d.copy()
    d[2] = np.nan
    msg.d = d
    with pytest.raises(_FieldError) as e:
        ros2_messages.camera_calib_from_info(msg, CFG)
    assert e.value.field == 'CameraInfo.d'
    msg = ros2_messages.make_camera_info(TS, CAM, STAMP, 'rgb_camera_link', CFG)
    k = msg.k.copy()
    k[0] = 0.0
    msg.k = k
    with pytest.raises(_FieldError) as e:
        ros2_messages.camera_calib_from_info(msg, CFG)
    assert e.value.field == 'CameraInfo.k'


def _jpeg(w=16, h=12) -> bytes:
    from PIL import Image
    buf = io.BytesIO()
    Image.fromarray(np.random.default_rng(0).integers(0, 255, (h, w, 3), np.uint8)).save(
        buf, 'JPEG')
    return buf.getvalue()


JPEG = _jpeg()


def _garbled(raw: bytes):
    """Bytes cut, overwritten, padded or replaced (also used for the converter's files)."""
    pos = st.integers(0, max(len(raw) - 1, 0))
    return st.one_of(
        st.builds(lambda i: raw[:i], pos),
        st.builds(lambda i, b: raw[:i] + b + raw[i + len(b):], pos,
                  st.binary(min_size=1, max_size=8)),
        st.builds(lambda k, z: raw + b'\x00' * k + z, st.integers(0, 16),
                  st.sampled_from([b'', b'\x01', b'\xff\xd9'])),
        st.binary(max_size=40))


@PROPS
@given(raw=_garbled(JPEG) | st.builds(lambda b: b'\xff\xd8' + b + b'\xff\xd9',
                                      st.binary(max_size=40)))
def test_compressed_image_bytes(raw):
    try:
        data, size, trimmed = ros2_messages.check_jpeg_bytes(raw, CFG)
    except _Skip as s:
        assert s.reason == 'bad_jpeg' and s.field == 'CompressedImage.data', s
        return
    assert data[:2] == b'\xff\xd8' and data[-2:] == b'\xff\xd9'
    assert len(data) + trimmed == len(raw) and all(v > 0 for v in size)
    assert set(SKIP_REASONS) >= {'bad_jpeg'}


# ============================================================================ converter
@pytest.fixture(scope='module')
def base_recording(tmp_path_factory):
    """One factory recording (2 s) and its clean conversion's key-candidate count."""
    src = tmp_path_factory.mktemp('props') / 'src'
    truth = rf.make_recording(src, rf.FactorySpec(duration_s=2.0))
    summary = _convert(src, src.parent / 'out0', strict=False)
    st_ = summary['recordings'][0]
    assert st_['error'] is None and st_['kept'] > 0
    return truth, st_['key_candidates']


def _convert(src, out, strict):
    cfg = load_config(options=dict(show_progress=False, block_s=100.0,
                                   min_blocks_per_split=0))
    return uav_converter.convert(src, out, 'uav', cfg, strict=strict, verbose=False)


@st.composite
def corrupted_file(draw, truth):
    kind = draw(st.sampled_from(['meta.json', 'calib.json', 'flight_log.csv', 'camera',
                                 'camera', 'radar', 'radar']))
    if kind == 'camera':
        # mostly key frames (read by every sample), else any frame (history or unused)
        p = truth.camera_path(draw(st.sampled_from(list(rf.key_stamps(truth)))
                                   | st.sampled_from(list(truth.camera_ns))))
    elif kind == 'radar':
        p = truth.radar_path(draw(st.sampled_from(list(truth.radar_ns))))
    else:
        p = truth.root / kind
    return kind, p.relative_to(truth.root), draw(_garbled(p.read_bytes()))


@PROPS
@given(data=st.data(), strict=st.booleans())
def test_converter_one_file_corrupted(base_recording, data, strict):
    """One file of a factory recording garbled: ``convert`` counts the recording as
    bad_recording with its error, or keeps / counts every key-frame candidate; with
    ``strict`` it may instead raise a RecordingError naming a file of the recording."""
    truth, n_keys = base_recording
    kind, rel, raw = data.draw(corrupted_file(truth), 'corruption')
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / 'src'
        shutil.copytree(truth.root, src / truth.root.name)
        (src / truth.root.name / rel).write_bytes(raw)
        try:
            summary = _convert(src, Path(tmp) / 'out', strict)
        except RecordingError as e:
            assert strict, e
            assert Path(e.path).is_relative_to(src / truth.root.name), e
            event(f'{kind}: raised (strict)')
            return
    st_ = summary['recordings'][0]
    assert set(st_['skipped']) == set(REASONS)
    event(f'{kind}: ' + ('bad_recording' if st_['error'] is not None else
                         ', '.join(r for r, n in st_['skipped'].items() if n and r not in (
                             'missing_history', 'missing_radar')) or 'all kept'))
    if st_['error'] is not None:
        assert summary['totals']['bad_recording'] == 1 and st_['kept'] == 0
        assert Path(st_['error_path']).is_relative_to(src / truth.root.name)
        assert st_['error_field']
        return
    assert st_['kept'] + sum(st_['skipped'].values()) == st_['key_candidates']
    if kind in ('camera', 'radar', 'flight_log.csv'):      # the key grid is unchanged
        assert st_['key_candidates'] == n_keys
    assert summary['totals']['kept'] == st_['kept']
