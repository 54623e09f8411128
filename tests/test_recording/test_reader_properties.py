"""Generated bad input for the recording readers (hypothesis): radar sweep bytes of any length
or with non-finite values, meta.json / calib.json as arbitrary JSON or valid dicts with
fields removed, retyped, non-finite or non-rigid, JPEG bytes truncated or garbled. Each case
reads back valid data or raises :class:`RecordingError` naming the file (and the sample and
field), never another exception.

Bounded and reproducible: ``max_examples`` per test (``SRCF_UAV_PROPERTY_EXAMPLES``,
default 25), ``derandomize`` (the same cases on every run), no example database."""
import io
import json
import math
import os
import struct
import tempfile
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

hypothesis = pytest.importorskip('hypothesis')
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra import numpy as hnp  # noqa: E402

from srcf_uav.recording import (RADAR_DIM, RADAR_FIELDS, Calibration, CameraCalib,  # noqa: E402
                                Recording, RecordingError, RecordingMeta, check_jpeg, load_json,
                                read_jpeg, read_radar_file, write_json)
from srcf_uav.recording.constants import DISTORTION_MODELS, LIGHTINGS, SCENES  # noqa: E402
from srcf_uav.recording.reader import MAX_JPEG_PIXELS  # noqa: E402

# per test; raise it for a longer search (SRCF_UAV_PROPERTY_EXAMPLES=1000), still derandomized
N_EXAMPLES = int(os.environ.get('SRCF_UAV_PROPERTY_EXAMPLES', 25))
PROPS = settings(max_examples=N_EXAMPLES, deadline=None, derandomize=True, database=None,
                 suppress_health_check=[HealthCheck.too_slow])
SAMPLE = 'rec0_123'

# ----------------------------------------------------------------------------- valid inputs
META = asdict(RecordingMeta('playground', 'sunny', 'mavic3e', 10.0, 30.0, 10.0, 10.0, 0.25,
                            software={'t': 'x'}, extra={'split': 'train'}))
_C2P = np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0.3], [0, 0, 0, 1]], float)
CALIB = Calibration(CameraCalib(64, 48, 40.0, 40.0, 31.5, 23.5, 'rational_polynomial',
                                [0.01] * 8), _C2P, np.eye(4), 22.3, 114.17, 10.0).to_dict()
META_FIELDS = {'<root>', 'scene', 'lighting', 'drone_model', 'camera_pitch_deg', 'camera_fps',
               'radar_hz', 'log_hz', 'clock_offset_s', 'format_version', 'software', 'extra'}
CALIB_FIELDS = {'<root>', 'camera', 'cam2platform', 'radar2platform', 'origin', 'origin.lat',
                'origin.lon', 'origin.alt', 'camera.distortion_model', 'camera.distortion'} | {
    f'camera.{n}' for n in ('width', 'height', 'fx', 'fy', 'cx', 'cy')}


def _jpeg(w=16, h=12, seed=0) -> bytes:
    from PIL import Image
    rng = np.random.default_rng(seed)
    buf = io.BytesIO()
    Image.fromarray(rng.integers(0, 255, (h, w, 3), dtype=np.uint8)).save(buf, 'JPEG')
    return buf.getvalue()


JPEG = _jpeg()

# ----------------------------------------------------------------------------- strategies
HUGE_INT = 10 ** 400            # valid JSON, beyond float range
json_scalars = (st.none() | st.booleans() | st.integers() | st.sampled_from([HUGE_INT,
                -HUGE_INT, 0, -1, 1, 2 ** 63]) | st.floats(allow_nan=True, allow_infinity=True)
                | st.text(max_size=6) | st.sampled_from(SCENES + LIGHTINGS))
json_values = st.recursive(
    json_scalars, lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=5), c,
                                                                      max_size=4),
    max_leaves=12)
non_finite = st.sampled_from([math.nan, math.inf, -math.inf])
# 4x4 matrices that are not rigid transforms (or not 4x4, or not finite)
bad_matrices = (hnp.arrays(np.float64, st.sampled_from([(4, 4), (3, 3), (4, 3), (16,), (4, 4, 1)]),
                           elements=st.floats(-3, 3) | non_finite).map(lambda a: a.tolist())
                | st.builds(lambda s: (np.eye(4) * s).tolist(), st.floats(-2, 2)))


def _paths(d, prefix=()):
    """Every key path of nested dicts / lists ``d`` (containers and leaves)."""
    out = []
    items = d.items() if isinstance(d, dict) else enumerate(d) if isinstance(d, list) else ()
    for k, v in items:
        out.append(prefix + (k,))
        out.extend(_paths(v, prefix + (k,)))
    return out


def _mutate(data, base: dict, n_max: int = 3, extra=st.nothing()) -> dict:
    """``base`` with 1..n_max generated edits: a key removed, a value replaced by any JSON
    value (``extra``: further replacement values), non-finite, or an unknown key added."""
    d = json.loads(json.dumps(base))
    for _ in range(data.draw(st.integers(1, n_max), 'edits')):
        paths = _paths(d)
        if not paths:
            break
        path = data.draw(st.sampled_from(paths), 'path')
        parent = d
        for k in path[:-1]:
            parent = parent[k]
        op = data.draw(st.sampled_from(['delete', 'replace', 'non_finite', 'add']), 'op')
        if op == 'delete' and isinstance(parent, dict):
            del parent[path[-1]]
        elif op == 'add' and isinstance(parent, dict):
            parent[data.draw(st.text(max_size=4), 'new key')] = data.draw(json_values)
        elif op == 'non_finite':
            parent[path[-1]] = data.draw(non_finite, 'value')
        else:
            parent[path[-1]] = data.draw(json_values | extra, 'value')
    return d


def _check_meta(m: RecordingMeta):
    assert m.scene in SCENES and m.lighting in LIGHTINGS and m.drone_model
    for v in (m.camera_fps, m.radar_hz, m.log_hz):
        assert isinstance(v, float) and math.isfinite(v) and v > 0
    assert math.isfinite(m.camera_pitch_deg)
    assert m.clock_offset_s is None or math.isfinite(m.clock_offset_s)
    assert isinstance(m.software, dict) and isinstance(m.extra, dict)


def _check_calib(c: Calibration):
    cam = c.camera
    assert isinstance(cam.width, int) and isinstance(cam.height, int)
    assert cam.width > 0 and cam.height > 0 and cam.fx > 0 and cam.fy > 0
    assert np.all(np.isfinite(cam.K)) and np.all(np.isfinite(cam.dist_coeffs))
    assert len(cam.distortion) == DISTORTION_MODELS[cam.distortion_model]
    for m in (c.cam2platform, c.radar2platform):
        assert m.shape == (4, 4) and np.all(np.isfinite(m))
        assert np.allclose(m[:3, :3] @ m[:3, :3].T, np.eye(3), atol=1e-4)
    assert -90 <= c.origin_lat <= 90 and -180 <= c.origin_lon <= 180
    assert math.isfinite(c.origin_alt)


def _named(e: RecordingError, path, fields=None, sample=None):
    assert e.path == str(path), e
    if fields is not None:
        assert e.field in fields, e
    assert e.sample == sample, e


# ----------------------------------------------------------------------------- radar
radar_arrays = hnp.arrays(
    np.float32, st.tuples(st.integers(0, 5), st.just(RADAR_DIM)),
    elements=st.floats(width=32, allow_nan=False, allow_infinity=False) | non_finite
    | st.floats(-100, 100, width=32))


@PROPS
@given(pts=radar_arrays, cut=st.integers(-30, 30), junk=st.binary(max_size=50))
def test_radar_sweep_bytes(pts, cut, junk):
    """Rows with NaN / inf, cut or padded to any length, or plain junk bytes."""
    raw = pts.astype('<f4').tobytes()
    raw = raw[:len(raw) + cut] if cut < 0 else raw + junk[:cut]
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / '1700000000000000000.bin'
        p.write_bytes(raw)
        try:
            got = read_radar_file(p, SAMPLE)
        except RecordingError as e:
            _named(e, p, set(RADAR_FIELDS) | {'<file>'}, SAMPLE)
            row = 4 * RADAR_DIM
            finite = np.isfinite(np.frombuffer(raw[:len(raw) // row * row], '<f4')).all()
            assert len(raw) % row or not finite    # rejected only when bad
            return
    assert got.dtype == np.float32 and got.shape == (len(raw) // (4 * RADAR_DIM), RADAR_DIM)
    assert np.isfinite(got).all() and got.tobytes() == raw


# ----------------------------------------------------------------------------- meta.json
@PROPS
@given(value=json_values)
def test_meta_any_json_value(value):
    _meta_from(value)


@PROPS
@given(data=st.data())
def test_meta_mutated_fields(data):
    _meta_from(_mutate(data, META))


def _parsed_or_named(parse, d, name: str, fields, check):
    """``parse(d, path)`` either returns a value that passes ``check`` or raises a
    RecordingError naming ``path`` and one of ``fields``."""
    path = Path('/rec') / name
    try:
        value = parse(d, path)
    except RecordingError as e:
        _named(e, path, fields)
        return
    check(value)


def _meta_from(d):
    _parsed_or_named(RecordingMeta.from_dict, d, 'meta.json', META_FIELDS, _check_meta)


# ----------------------------------------------------------------------------- calib.json
@PROPS
@given(value=json_values)
def test_calib_any_json_value(value):
    _calib_from(value)


@PROPS
@given(data=st.data())
def test_calib_mutated_fields(data):
    _calib_from(_mutate(data, CALIB, extra=bad_matrices))


@PROPS
@given(which=st.sampled_from(['cam2platform', 'radar2platform']), m=bad_matrices)
def test_calib_non_rigid_matrix(which, m):
    _calib_from(dict(CALIB, **{which: m}))


def _calib_from(d):
    _parsed_or_named(Calibration.from_dict, d, 'calib.json', CALIB_FIELDS, _check_calib)


# ----------------------------------------------------------------------------- JSON files
@PROPS
@given(which=st.sampled_from([Recording.META, Recording.CALIB]), data=st.data())
def test_recording_with_garbled_json_file(which, data):
    """The file's bytes cut, overwritten or replaced: Recording() opens or names the file."""
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / 'rec0'
        root.mkdir()
        write_json(root / Recording.META, META)
        write_json(root / Recording.CALIB, CALIB)
        p = root / which
        p.write_bytes(data.draw(_garbled(p.read_bytes()), 'bytes'))
        try:
            rec = Recording(root)
        except RecordingError as e:
            _named(e, p)
            return
        _check_meta(rec.meta)
        _check_calib(rec.calib)


def _garbled(raw: bytes):
    n = len(raw)
    pos = st.integers(0, max(n - 1, 0))
    return st.one_of(
        st.builds(lambda i: raw[:i], pos),                                   # truncated
        st.builds(lambda i, b: raw[:i] + b + raw[i + len(b):], pos,           # overwritten
                  st.binary(min_size=1, max_size=8)),
        st.builds(lambda i, t: raw[:i] + t.encode() + raw[i:], pos,          # inserted text
                  st.sampled_from(['[' * 5000, '9' * 5000, 'NaN', '-Infinity', '1e999', '"',
                                   '}', '\x00', '\ufeff'])),
        st.binary(max_size=40))


# ----------------------------------------------------------------------------- JPEG
def _set_size(raw: bytes, w: int, h: int) -> bytes:
    """``raw`` with the frame header (SOF0) claiming ``w`` x ``h``."""
    b = bytearray(raw)
    i = b.find(b'\xff\xc0')
    b[i + 5:i + 9] = struct.pack('>HH', h, w)
    return bytes(b)


jpeg_bytes = st.one_of(
    _garbled(JPEG),
    st.builds(lambda k: JPEG[:-k], st.integers(1, len(JPEG) - 1)),           # cut before EOI
    st.builds(lambda w, h, k: _set_size(JPEG, w, h)[:len(JPEG) - k] + b'\xff\xd9',
              st.integers(0, 65535), st.integers(0, 65535), st.integers(0, 200)),
    st.builds(lambda b: b'\xff\xd8' + b + b'\xff\xd9', st.binary(max_size=60)))


@PROPS
@given(raw=jpeg_bytes, with_size=st.booleans())
def test_jpeg_bytes(raw, with_size):
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / '1700000000000000000.jpg'
        p.write_bytes(raw)
        try:
            check_jpeg(p, SAMPLE, (16, 12) if with_size else None)
            checked = True
        except RecordingError as e:
            _named(e, p, {'<file>'}, SAMPLE)
            checked = False
        try:
            img = read_jpeg(p, SAMPLE)
        except RecordingError as e:
            _named(e, p, {'<file>'}, SAMPLE)
            return
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    if checked and with_size:
        assert img.shape[:2] == (12, 16)


# ----------------------------------------------------------------------------- regressions
def test_regression_huge_json_integer(tmp_path):
    """A JSON integer beyond float range (10**400) in a number field or a matrix raised
    OverflowError from math.isfinite / numpy."""
    with pytest.raises(RecordingError) as e:
        RecordingMeta.from_dict(dict(META, camera_fps=HUGE_INT), 'meta.json')
    assert e.value.field == 'camera_fps'
    cam = dict(CALIB['camera'], distortion=[HUGE_INT] + [0.0] * 7)
    with pytest.raises(RecordingError) as e:
        Calibration.from_dict(dict(CALIB, camera=cam), 'calib.json')
    assert e.value.field == 'camera.distortion'
    with pytest.raises(RecordingError) as e:
        Calibration.from_dict(dict(CALIB, radar2platform=[[HUGE_INT] * 4] * 4), 'calib.json')
    assert e.value.field == 'radar2platform'


@pytest.mark.parametrize('text', ['9' * 5000, '[' * 100_000])
def test_regression_json_over_parser_limits(tmp_path, text):
    """An integer literal over Python's 4300-digit limit (ValueError, not JSONDecodeError)
    and nesting deeper than the parser's stack (RecursionError) escaped load_json."""
    p = tmp_path / 'meta.json'
    p.write_text(text)
    with pytest.raises(RecordingError, match='malformed JSON') as e:
        load_json(p)
    assert e.value.path == str(p) and e.value.field == '<file>'


def test_regression_jpeg_header_claiming_huge_size(tmp_path):
    """A corrupt frame header claiming 60000 x 60000 pixels: read_jpeg allocated ~14 GB and
    the process was killed (PIL's bomb check is off once nuscenes-devkit is imported)."""
    p = tmp_path / '1.jpg'
    p.write_bytes(_set_size(JPEG, 60000, 60000))
    assert 60000 * 60000 > MAX_JPEG_PIXELS
    with pytest.raises(RecordingError, match='header claims 60000x60000') as e:
        read_jpeg(p, SAMPLE)
    assert e.value.path == str(p) and e.value.sample == SAMPLE


def test_regression_pil_decompression_bomb(tmp_path, monkeypatch):
    """With PIL's default pixel limit (nuscenes-devkit not imported) a header claiming
    20000 x 10000 raised PIL's DecompressionBombError (not an OSError) out of check_jpeg and
    read_jpeg, and out of the bag importer's check_jpeg_bytes."""
    from PIL import Image
    monkeypatch.setattr(Image, 'MAX_IMAGE_PIXELS', 89_478_485)    # PIL's default
    p = tmp_path / '1.jpg'
    p.write_bytes(_set_size(JPEG, 20000, 10000))
    for read in (check_jpeg, read_jpeg):
        with pytest.raises(RecordingError, match='corrupt JPEG.*decompression bomb') as e:
            read(p, SAMPLE)
        assert e.value.path == str(p) and e.value.sample == SAMPLE
    ros2_messages = pytest.importorskip('srcf_uav_converters.ros2_messages')
    with pytest.raises(ros2_messages._Skip) as e:
        ros2_messages.check_jpeg_bytes(p.read_bytes(), {'max_jpeg_zero_padding': 0})
    assert e.value.reason == 'bad_jpeg'
