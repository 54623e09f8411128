"""ROS 2 bags (TI mmWave radar + Azure Kinect) <-> the raw recording layout.

:func:`import_bag` reads a rosbag2 folder (sqlite3 or mcap storage, through
``rosbags.highlevel.AnyReader``) and writes one recording folder
(``docs/data_format.md``, ``docs/ros2_import.md``):

* radar: ``sensor_msgs/msg/PointCloud2`` on the TI driver's topic; fields are read by name
  (``x, y, z`` required, ``velocity`` and ``intensity`` = snr optional) through a numpy
  structured dtype built from the message's field list, offsets, datatypes, endianness and
  ``point_step``; points are rotated from the bag's axes (ROS: x forward, y left, z up) into
  the recording's TI radar frame (x right, y boresight, z up) and written as float32
  ``(N, 6)`` rows ``(x, y, z, v_r, snr, noise)``. Columns the bag does not carry take the
  config's ``fill_values`` (the recording format rejects non-finite values); a vector
  field (``count > 1``) is read as its first element, counted per field in the summary;
* images: ``sensor_msgs/msg/CompressedImage`` JPEG bytes are validated and written unchanged,
  ``sensor_msgs/msg/Image`` (rgb8/bgr8/rgba8/bgra8/mono8) is decoded with numpy and encoded
  to JPEG;
* ``sensor_msgs/msg/CameraInfo`` -> calib.json's camera block (K, distortion, size);
  extrinsics and origin come from the user's calib JSON, scene/lighting/drone/pitch from the
  user's meta JSON, the flight log CSV is copied in;
* stamps: the header stamp, or the bag's log time when the header stamp is near the epoch
  (each fallback counted).

Nothing is skipped silently: every message of every topic in the bag is written, used
(camera_info after the first: compared with it) or counted under a reason in the summary
(:data:`SKIP_REASONS`; topics the config does not import: ``unused_topic``), so per topic
``messages == written + used + sum(skipped)``; input that makes the recording unusable raises
:class:`~srcf_uav.recording.RecordingError` naming the bag, the message and the field.

:func:`write_bag` is the reverse (a recording -> a bag with the drivers' topics and layouts),
used by the tests and for users who want to replay a recording in ROS 2.
"""
import io
import shutil
import time
from collections import OrderedDict, defaultdict
from dataclasses import asdict
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from srcf_uav.recording import (DISTORTION_MODELS, RADAR_DIM, Calibration, CameraCalib, Recording,
                                RecordingError, RecordingMeta, RecordingWriter, read_jpeg,
                                write_json)

from . import config_utils
from .uav_converter import NS

DEFAULT_CONFIG = (Path(__file__).resolve().parents[1] / 'configs' / 'converters'
                  / 'ros2_ti_kinect.py')
IMPORTER = 'srcf-uav ros2_bag'

POINTCLOUD2 = 'sensor_msgs/msg/PointCloud2'
IMAGE = 'sensor_msgs/msg/Image'
COMPRESSED_IMAGE = 'sensor_msgs/msg/CompressedImage'
CAMERA_INFO = 'sensor_msgs/msg/CameraInfo'
MSGTYPES = {'radar': POINTCLOUD2, 'image': IMAGE, 'compressed_image': COMPRESSED_IMAGE,
            'camera_info': CAMERA_INFO}

# sensor_msgs/msg/PointField datatype constants (the message definition) -> numpy codes
POINTFIELD_DTYPES = {1: 'i1', 2: 'u1', 3: 'i2', 4: 'u2', 5: 'i4', 6: 'u4', 7: 'f4', 8: 'f8'}
POINTFIELD_FLOAT32 = 7
FLOAT32_SIZE = 4

# why a message was not imported (counted per topic, with examples)
SKIP_REASONS = ('duplicate_stamp', 'bad_pointcloud', 'bad_jpeg', 'unsupported_format',
                'unsupported_encoding', 'bad_image_size', 'unused_topic')
JPEG_SOI, JPEG_EOI = b'\xff\xd8', b'\xff\xd9'


class _FieldError(ValueError):
    """A message field the recording cannot represent (``field``, ``message``)."""

    def __init__(self, field_name: str, message: str):
        self.field, self.message = field_name, message
        super().__init__(f'{field_name}: {message}')


class _Skip(Exception):
    """A message that is not imported: ``reason`` (one of SKIP_REASONS), ``field``, text."""

    def __init__(self, reason: str, field_name: str, message: str):
        assert reason in SKIP_REASONS, reason
        self.reason, self.field, self.message = reason, field_name, message
        super().__init__(f'{reason}: field {field_name}: {message}')


# ============================================================================ config
def load_config(path=None, options: Optional[dict] = None):
    """The importer config (``configs/converters/ros2_ti_kinect.py`` unless ``path``) with
    ``options`` (``{'key': value}``, dotted keys allowed) merged in."""
    return config_utils.load_config(DEFAULT_CONFIG, path, options)


def _typestore(cfg: dict):
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(getattr(Stores, cfg['typestore']))


def axes_matrix(cfg: dict) -> np.ndarray:
    """(3, 3) rotation ``M`` with ``p_ti = M @ p_bag`` for the config's ``radar_axes``."""
    name = cfg['radar_axes']
    table = cfg['axes_to_ti']
    if name not in table:
        raise KeyError(f'config radar_axes: {name!r} is not one of {sorted(table)}')
    m = np.asarray(table[name], np.float64)
    if m.shape != (3, 3) or not np.allclose(m @ m.T, np.eye(3)) or np.linalg.det(m) < 0:
        raise ValueError(f'config axes_to_ti.{name}: not a rotation matrix: {m.tolist()}')
    return m


# ============================================================================ stamps
def header_stamp_ns(msg) -> int:
    """The message header stamp in integer nanoseconds."""
    st = msg.header.stamp
    return int(st.sec) * NS + int(st.nanosec)


def _stamp_msg(ts, ns: int):
    Time = ts.types['builtin_interfaces/msg/Time']
    return Time(sec=int(ns) // NS, nanosec=int(ns) % NS)


def pick_stamp(msg, log_ns: int, cfg: dict) -> Tuple[int, bool]:
    """``(stamp_ns, fell_back)``: the header stamp (``stamp_source='header'``) unless it is
    below ``epoch_fallback_below_s``, then the bag's log time ``log_ns``."""
    if cfg['stamp_source'] == 'log':
        return int(log_ns), False
    if cfg['stamp_source'] != 'header':
        raise ValueError(f"config stamp_source: {cfg['stamp_source']!r} is not 'header' or "
                         f"'log'")
    ns = header_stamp_ns(msg)
    if ns < cfg['epoch_fallback_below_s'] * NS:
        return int(log_ns), True
    return ns, False


# ============================================================================ radar
def _pointcloud_dtype(msg, names: Dict[str, str]) -> np.dtype:
    """Structured dtype (itemsize ``point_step``) holding the fields ``names`` (column ->
    PointField name) of ``msg``; raises _Skip for an inconsistent layout."""
    by_name = {}
    for f in msg.fields:
        if f.name in by_name:
            raise _Skip('bad_pointcloud', 'PointCloud2.fields', f'duplicate field {f.name!r}')
        by_name[f.name] = f
    endian = '>' if msg.is_bigendian else '<'
    step = int(msg.point_step)
    out_names, formats, offsets = [], [], []
    for col, fname in names.items():
        f = by_name[fname]
        if f.datatype not in POINTFIELD_DTYPES:
            raise _Skip('bad_pointcloud', f'PointCloud2.fields[{fname}].datatype',
                        f'unknown datatype {f.datatype}')
        # a vector field (count > 1) is read as its first element (counted by the importer:
        # vector_fields); count 0 as 1
        fmt = np.dtype(endian + POINTFIELD_DTYPES[f.datatype])
        if int(f.offset) < 0 or int(f.offset) + fmt.itemsize > step:
            raise _Skip('bad_pointcloud', f'PointCloud2.fields[{fname}].offset',
                        f'offset {f.offset} + {fmt.itemsize} bytes exceeds point_step {step}')
        out_names.append(col)
        formats.append(fmt)
        offsets.append(int(f.offset))
    return np.dtype({'names': out_names, 'formats': formats, 'offsets': offsets,
                     'itemsize': step})


def pointcloud2_fields(msg, cfg: dict) -> Tuple[Dict[str, str], List[str]]:
    """Column -> PointField name for ``x, y, z`` (required) and ``v_r``/``snr`` (the first
    present name of ``radar_fields.velocity`` / ``.snr``), plus the missing optional
    columns. Raises KeyError naming the missing required field."""
    present = {f.name for f in msg.fields}
    spec = cfg['radar_fields']
    names = OrderedDict()
    for col in ('x', 'y', 'z'):
        if spec[col] not in present:
            raise KeyError(spec[col])
        names[col] = spec[col]
    missing = []
    for col, key in (('v_r', 'velocity'), ('snr', 'snr')):
        cands = [spec[key]] if isinstance(spec[key], str) else list(spec[key])
        hit = next((c for c in cands if c in present), None)
        if hit is None:
            missing.append(col)
        else:
            names[col] = hit
    return names, missing


def vector_fields(msg, names: Dict[str, str]) -> List[str]:
    """The PointField names among ``names`` (column -> field name) with ``count > 1``
    (read as their first element)."""
    used = set(names.values())
    return [f.name for f in msg.fields if f.name in used and int(f.count) > 1]


def pointcloud2_to_array(msg, names: Dict[str, str]) -> np.ndarray:
    """(width * height,) structured array of the fields ``names`` (column -> field name);
    rows padded beyond ``width * point_step`` (``row_step``) are handled."""
    dtype = _pointcloud_dtype(msg, names)
    width, height = int(msg.width), int(msg.height)
    step, row_step = int(msg.point_step), int(msg.row_step)
    n = width * height
    if n == 0:
        return np.zeros(0, dtype)
    if step <= 0:
        raise _Skip('bad_pointcloud', 'PointCloud2.point_step', f'must be positive, got {step}')
    if row_step < width * step:
        raise _Skip('bad_pointcloud', 'PointCloud2.row_step',
                    f'{row_step} < width {width} x point_step {step}')
    data = np.asarray(msg.data, np.uint8)
    need = row_step * (height - 1) + width * step
    if data.size < need:
        raise _Skip('bad_pointcloud', 'PointCloud2.data',
                    f'{data.size} bytes, {width}x{height} points of {step} bytes (row_step '
                    f'{row_step}) need {need}')
    if row_step == width * step:
        buf = data[:n * step]
    else:
        rows = np.lib.stride_tricks.as_strided(data, (height, width * step), (row_step, 1))
        buf = np.ascontiguousarray(rows).reshape(-1)
    return np.frombuffer(np.ascontiguousarray(buf).tobytes(), dtype, count=n)


def radar_rows(msg, cfg: dict, rot: np.ndarray) -> Tuple[np.ndarray, List[str], int]:
    """``(points, missing, dropped)``: float32 ``(N, 6)`` rows ``(x, y, z, v_r, snr, noise)``
    in the recording's TI radar frame, the optional columns filled from ``fill_values``
    (``missing`` lists them; ``noise`` is never published) and the number of points
    dropped for non-finite values. ``rot``: ``(3, 3)`` bag axes -> TI axes."""
    names, missing = pointcloud2_fields(msg, cfg)
    arr = pointcloud2_to_array(msg, names)
    fill = cfg['fill_values']
    out = np.empty((len(arr), RADAR_DIM), np.float32)
    xyz = np.stack([arr['x'], arr['y'], arr['z']], 1).astype(np.float64)
    out[:, :3] = xyz @ rot.T
    out[:, 3] = arr['v_r'] if 'v_r' in names else fill['v_r']
    out[:, 4] = arr['snr'] if 'snr' in names else fill['snr']
    out[:, 5] = fill['noise']
    dropped = 0
    if cfg['drop_nonfinite_points']:
        ok = np.isfinite(out).all(1)
        dropped = int((~ok).sum())
        if dropped:
            out = out[ok]
    return out, missing, dropped


def make_pointcloud2(ts, points: np.ndarray, stamp_ns: int, fields: Sequence[str],
                     rot: np.ndarray, frame_id: str):
    """A PointCloud2 (float32 fields ``fields`` among x, y, z, intensity, velocity, in that
    order, point_step ``4 * len(fields)``) from recording rows ``points`` ``(N, 6)``
    ``(x, y, z, v_r, snr, noise)`` in the TI frame; ``rot`` ``(3, 3)`` maps bag -> TI axes
    (its transpose is applied)."""
    pts = np.asarray(points, np.float64).reshape(-1, RADAR_DIM)
    xyz = pts[:, :3] @ rot        # p_bag = rot.T @ p_ti, row-wise
    cols = {'x': xyz[:, 0], 'y': xyz[:, 1], 'z': xyz[:, 2], 'intensity': pts[:, 4],
            'velocity': pts[:, 3]}
    bad = [f for f in fields if f not in cols]
    if bad:
        raise ValueError(f'make_pointcloud2: unknown fields {bad}; known {sorted(cols)}')
    data = np.stack([cols[f] for f in fields], 1).astype('<f4') if fields else \
        np.zeros((len(pts), 0), '<f4')
    PointField = ts.types['sensor_msgs/msg/PointField']
    Header = ts.types['std_msgs/msg/Header']
    step = FLOAT32_SIZE * len(fields)
    return ts.types[POINTCLOUD2](
        header=Header(stamp=_stamp_msg(ts, stamp_ns), frame_id=frame_id),
        height=1, width=len(pts),
        fields=[PointField(name=f, offset=FLOAT32_SIZE * i, datatype=POINTFIELD_FLOAT32,
                           count=1) for i, f in enumerate(fields)],
        is_bigendian=False, point_step=step, row_step=step * len(pts),
        data=np.frombuffer(data.tobytes(), np.uint8), is_dense=True)


# ============================================================================ images
def image_to_rgb(msg, cfg: dict) -> np.ndarray:
    """(H, W, 3) uint8 RGB of a sensor_msgs/Image in one of ``image_encodings``."""
    enc = str(msg.encoding).lower()
    table = cfg['image_encodings']
    if enc not in table:
        raise _Skip('unsupported_encoding', 'Image.encoding',
                    f'{msg.encoding!r} is not one of {sorted(table)}')
    ch, order = table[enc]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    if h <= 0 or w <= 0 or step < w * ch:
        raise _Skip('bad_image_size', 'Image.step',
                    f'{w}x{h} {enc} needs step >= {w * ch}, got {step}')
    data = np.asarray(msg.data, np.uint8)
    if data.size < step * h:
        raise _Skip('bad_image_size', 'Image.data',
                    f'{data.size} bytes, {h} rows of step {step} need {step * h}')
    img = data[:step * h].reshape(h, step)[:, :w * ch].reshape(h, w, ch)
    return np.ascontiguousarray(img[..., list(order)])


def rgb_to_image(ts, rgb: np.ndarray, stamp_ns: int, encoding: str, cfg: dict,
                 frame_id: str):
    """A sensor_msgs/Image of ``rgb`` (H, W, 3) uint8 in ``encoding`` (a colour encoding of
    ``image_encodings``; a fourth channel is alpha = 255)."""
    ch, order = cfg['image_encodings'][encoding]
    if ch < 3:
        raise ValueError(f'rgb_to_image: {encoding!r} is not a colour encoding')
    h, w = rgb.shape[:2]
    out = np.full((h, w, ch), np.iinfo(np.uint8).max, np.uint8)
    for j, k in enumerate(order):
        out[..., k] = rgb[..., j]
    Header = ts.types['std_msgs/msg/Header']
    return ts.types[IMAGE](header=Header(stamp=_stamp_msg(ts, stamp_ns), frame_id=frame_id),
                           height=h, width=w, encoding=encoding, is_bigendian=0,
                           step=w * ch, data=out.reshape(-1))


def check_jpeg_bytes(data: bytes, cfg: dict) -> Tuple[bytes, Tuple[int, int], int]:
    """``(jpeg, (width, height), trimmed)``: the JPEG bytes (zero padding after the end
    marker trimmed, up to ``max_jpeg_zero_padding`` bytes), the size from the header, and the
    number of trimmed bytes. Raises _Skip('bad_jpeg') for anything else."""
    from PIL import Image, UnidentifiedImageError
    if data[:2] != JPEG_SOI:
        raise _Skip('bad_jpeg', 'CompressedImage.data', 'no JPEG start marker (FF D8)')
    trimmed = 0
    if data[-2:] != JPEG_EOI:
        end = data.rfind(JPEG_EOI)
        tail = data[end + 2:] if end >= 0 else b''
        if end < 0 or tail.strip(b'\x00') or len(tail) > cfg['max_jpeg_zero_padding']:
            raise _Skip('bad_jpeg', 'CompressedImage.data',
                        'no JPEG end marker (FF D9) at the end (truncated frame?)')
        trimmed = len(tail)
        data = data[:end + 2]
    try:
        with Image.open(io.BytesIO(data)) as im:
            size = im.size
            im.verify()
    except (UnidentifiedImageError, OSError, SyntaxError) as e:
        raise _Skip('bad_jpeg', 'CompressedImage.data', f'corrupt JPEG: {e}') from None
    return data, size, trimmed


# ============================================================================ camera_info
def camera_calib_from_info(msg, cfg: dict) -> CameraCalib:
    """The recording's camera block from a sensor_msgs/CameraInfo (K, D, size); raises
    ``_FieldError`` (a ValueError) naming the field for what the recording cannot
    represent."""
    k = np.asarray(msg.k, np.float64).reshape(-1)
    if k.size != 9 or not np.all(np.isfinite(k)):
        raise _FieldError('CameraInfo.k', f'expected 9 finite numbers, got {k.tolist()}')
    if abs(k[1]) > cfg['max_skew_px']:
        raise _FieldError('CameraInfo.k', f'skew K[0][1] = {k[1]} is not supported')
    for name in ('binning_x', 'binning_y'):
        if int(getattr(msg, name)) > 1:
            raise _FieldError(f'CameraInfo.{name}',
                              f'binning {getattr(msg, name)} is not supported (intrinsics of '
                              'the full-resolution image expected)')
    model = str(msg.distortion_model)
    d = [float(v) for v in np.asarray(msg.d, np.float64).reshape(-1)]
    if not model and not d:
        model = cfg['empty_distortion_model']
    table = cfg['distortion_models']
    if model not in table:
        raise _FieldError('CameraInfo.distortion_model',
                          f'{model!r} is not one of {sorted(table)}')
    ours = table[model]
    n = DISTORTION_MODELS[ours]
    if len(d) != n:
        raise _FieldError('CameraInfo.d', f'{model} needs {n} coefficients, got {len(d)}')
    if int(msg.width) <= 0 or int(msg.height) <= 0:
        raise _FieldError('CameraInfo.width/height',
                          f'must be positive, got {msg.width}x{msg.height}')
    return CameraCalib(int(msg.width), int(msg.height), float(k[0]), float(k[4]), float(k[2]),
                       float(k[5]), ours, d)


def make_camera_info(ts, cam: CameraCalib, stamp_ns: int, frame_id: str, cfg: dict):
    """A sensor_msgs/CameraInfo of ``cam`` (the ROS model name of its distortion model)."""
    ros_model = {v: k for k, v in cfg['distortion_models'].items()}[cam.distortion_model]
    K = cam.K
    P = np.zeros((3, 4))
    P[:, :3] = K
    Header = ts.types['std_msgs/msg/Header']
    Roi = ts.types['sensor_msgs/msg/RegionOfInterest']
    return ts.types[CAMERA_INFO](
        header=Header(stamp=_stamp_msg(ts, stamp_ns), frame_id=frame_id),
        height=cam.height, width=cam.width, distortion_model=ros_model,
        d=np.asarray(cam.distortion, np.float64), k=K.reshape(-1), r=np.eye(3).reshape(-1),
        p=P.reshape(-1), binning_x=0, binning_y=0,
        roi=Roi(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))


def _same_calib(a: CameraCalib, b: CameraCalib, tol: float) -> bool:
    return ((a.width, a.height, a.distortion_model) == (b.width, b.height, b.distortion_model)
            and np.allclose(a.K, b.K, rtol=0, atol=tol)
            and np.allclose(a.dist_coeffs, b.dist_coeffs, rtol=0, atol=tol))


# ============================================================================ import
def _load_obj(obj, what: str):
    """``(dict, source)``: a dict given directly or read from a JSON path."""
    from srcf_uav.recording import load_json
    if obj is None:
        raise RecordingError(f'<{what}>', '<file>', f'no {what} JSON given')
    if isinstance(obj, dict):
        return dict(obj), f'<{what} dict>'
    path = Path(obj)
    return load_json(path), path


def _rate_hz(stamps) -> Optional[float]:
    """Rate (Hz) from the median positive interval of ``stamps`` (ns); None if < 2."""
    d = np.diff(np.sort(np.asarray(stamps, np.int64)))
    d = d[d > 0]
    return float(NS / np.median(d)) if d.size else None


class _Stats:
    """Per-topic counts (``messages`` = ``written`` + ``used`` + the ``skipped`` counts; used:
    read but not written, e.g. camera_info after the first), skip reasons with examples,
    stamp fallbacks."""

    def __init__(self, max_examples: int):
        self.max_examples = max_examples
        self.topics: Dict[str, dict] = {}
        self.examples: Dict[str, List[str]] = defaultdict(list)

    def topic(self, name: str, msgtype: str, role: str) -> dict:
        if name not in self.topics:
            self.topics[name] = {'msgtype': msgtype, 'role': role, 'messages': 0,
                                 'written': 0, 'used': 0, 'skipped': {},
                                 'stamp_fallbacks': 0}
        return self.topics[name]

    def skip(self, t: dict, reason: str, where: str, text: str, count: int = 1):
        t['skipped'][reason] = t['skipped'].get(reason, 0) + count
        if len(self.examples[reason]) < self.max_examples:
            self.examples[reason].append(f'{where}: {text}')


def _open_reader(bag: Path, cfg: dict):
    from rosbags.highlevel import AnyReader
    if not bag.exists():
        raise RecordingError(bag, '<file>', 'bag does not exist')
    try:
        reader = AnyReader([bag], default_typestore=_typestore(cfg))
        reader.open()
    except Exception as e:  # rosbags' reader errors for anything that is not a bag
        raise RecordingError(bag, '<bag>', f'cannot open as a ROS 2 bag: {e}') from None
    return reader


def _connections(reader, bag: Path, cfg: dict, role: str, required: bool) -> list:
    """The bag's connections on ``topics[role]``, checked for the expected type."""
    name = cfg['topics'][role]
    cs = [c for c in reader.connections if c.topic == name]
    all_topics = sorted({c.topic for c in reader.connections})
    if not cs:
        if required:
            raise RecordingError(bag, f'topics.{role}', f'topic {name!r} ({MSGTYPES[role]}) '
                                                        f'not in the bag; topics: {all_topics}')
        return []
    bad = [c.msgtype for c in cs if c.msgtype != MSGTYPES[role]]
    if bad:
        raise RecordingError(bag, f'topics.{role}',
                             f'topic {name!r} has type {bad[0]}, expected {MSGTYPES[role]}')
    if required and not sum(c.msgcount for c in cs):
        raise RecordingError(bag, f'topics.{role}', f'topic {name!r} has no messages')
    return cs


def _read_camera(reader, bag: Path, cfg: dict, conns: list, stats: _Stats,
                 calib_d: dict, calib_src) -> Tuple[CameraCalib, int]:
    """The camera block from the first camera_info (``(calib, changed)``: how many later
    ones differ). The first is counted ``written`` (calib.json), the later ones ``used``
    (compared with it)."""
    cam, changed, n = None, 0, 0
    # (an empty connection list would make rosbags read every topic)
    for c, _, raw in (reader.messages(connections=conns) if conns else ()):
        msg = reader.deserialize(raw, c.msgtype)
        try:
            this = camera_calib_from_info(msg, cfg)
        except _FieldError as e:
            raise RecordingError(bag, e.field, e.message,
                                 f'{c.topic} #{n} @ {header_stamp_ns(msg)}') from None
        n += 1
        if cam is None:
            cam = this
        elif not _same_calib(cam, this, cfg['camera_info_tolerance']):
            changed += 1
    if conns:
        t = stats.topic(cfg['topics']['camera_info'], CAMERA_INFO, 'camera_info')
        t['messages'], t['written'] = n, int(cam is not None)
        t['used'] = n - t['written']
    if cam is None:
        if cfg['camera_from_calib_if_missing'] and 'camera' in calib_d:
            return Calibration.from_dict(calib_d, calib_src).camera, 0
        raise RecordingError(bag, 'topics.camera_info',
                             f'no camera_info messages on {cfg["topics"]["camera_info"]!r} '
                             '(needed for the calib.json camera block; or set '
                             'camera_from_calib_if_missing=True with a camera block in the '
                             'calib JSON)')
    return cam, changed


def _check_radar_layout(reader, bag: Path, cfg: dict, conns: list):
    """Fail before writing anything when the first radar cloud lacks x, y or z."""
    for c, _, raw in reader.messages(connections=conns):
        msg = reader.deserialize(raw, c.msgtype)
        _fields_or_error(msg, cfg, bag, f'{c.topic} #0 @ {header_stamp_ns(msg)}')
        return


def _fields_or_error(msg, cfg: dict, bag: Path, sample: str):
    try:
        return pointcloud2_fields(msg, cfg)
    except KeyError as e:
        name = e.args[0]
        raise RecordingError(bag, f'PointCloud2.fields[{name}]',
                             f'required field {name!r} missing; fields: '
                             f'{[f.name for f in msg.fields]}', sample) from None


class _Importer:
    """One pass over the radar and image messages in log-time order."""

    def __init__(self, reader, bag: Path, cfg: dict, writer: RecordingWriter,
                 size: Tuple[int, int], img_role: str, stats: _Stats):
        self.reader, self.bag, self.cfg, self.writer = reader, bag, cfg, writer
        self.size, self.img_role, self.stats = size, img_role, stats
        self.rot = axes_matrix(cfg)
        self.seen = {'radar': {}, 'image': {}}
        self.radar = {'points': 0, 'dropped_nonfinite': 0, 'missing_columns': {},
                      'vector_fields': {}}
        self.jpeg_trimmed = 0
        self.index = defaultdict(int)

    def run(self, conns: list, bar=None):
        radar_topic = self.cfg['topics']['radar']
        for c, log_ns, raw in self.reader.messages(connections=conns):
            role = 'radar' if c.topic == radar_topic else self.img_role
            kind = 'radar' if role == 'radar' else 'image'
            t = self.stats.topic(c.topic, c.msgtype, role)
            t['messages'] += 1
            i = self.index[c.topic]
            self.index[c.topic] += 1
            msg = self.reader.deserialize(raw, c.msgtype)
            stamp, fell_back = pick_stamp(msg, log_ns, self.cfg)
            t['stamp_fallbacks'] += int(fell_back)
            sample = f'{c.topic} #{i} @ {stamp}'
            try:
                if stamp in self.seen[kind]:
                    raise _Skip('duplicate_stamp', 'header.stamp',
                                f'stamp {stamp} also message #{self.seen[kind][stamp]}')
                if kind == 'radar':
                    self._radar(msg, stamp, sample)
                elif role == 'compressed_image':
                    self._compressed(msg, stamp)
                else:
                    self._image(msg, stamp)
            except _Skip as s:
                self.stats.skip(t, s.reason, f'{self.bag} ({sample})',
                                f'field {s.field}: {s.message}')
            else:
                self.seen[kind][stamp] = i
                t['written'] += 1
            if bar is not None:
                bar.update()

    def stamps(self, kind: str) -> List[int]:
        return sorted(self.seen[kind])

    def _radar(self, msg, stamp: int, sample: str):
        names, _ = _fields_or_error(msg, self.cfg, self.bag, sample)
        pts, missing, dropped = radar_rows(msg, self.cfg, self.rot)
        vec = self.radar['vector_fields']
        for name in vector_fields(msg, names):
            vec[name] = vec.get(name, 0) + 1
        self.writer.write_radar(stamp, pts)
        self.radar['points'] += len(pts)
        self.radar['dropped_nonfinite'] += dropped
        for col in missing:
            self.radar['missing_columns'][col] = self.radar['missing_columns'].get(col, 0) + 1

    def _compressed(self, msg, stamp: int):
        fmt = str(msg.format).lower()
        if not any(f in fmt for f in self.cfg['jpeg_formats']):
            raise _Skip('unsupported_format', 'CompressedImage.format',
                        f'{msg.format!r} is not JPEG ({self.cfg["jpeg_formats"]})')
        data, got, trimmed = check_jpeg_bytes(np.asarray(msg.data, np.uint8).tobytes(),
                                              self.cfg)
        if tuple(got) != self.size:
            raise _Skip('bad_image_size', 'CompressedImage.data',
                        f'image is {got[0]}x{got[1]}, camera_info {self.size[0]}x'
                        f'{self.size[1]}')
        self.jpeg_trimmed += int(trimmed > 0)
        self.writer.write_jpeg_bytes(stamp, data)

    def _image(self, msg, stamp: int):
        rgb = image_to_rgb(msg, self.cfg)
        if (rgb.shape[1], rgb.shape[0]) != self.size:
            raise _Skip('bad_image_size', 'Image.width/height',
                        f'image is {rgb.shape[1]}x{rgb.shape[0]}, camera_info '
                        f'{self.size[0]}x{self.size[1]}')
        self.writer.write_image(stamp, rgb)


def import_bag(bag_path, out_dir, cfg=None, calib=None, meta=None, flight_log=None,
               overwrite: bool = False, verbose: bool = True) -> dict:
    """Import one ROS 2 bag into the recording folder ``out_dir``.

    Args:
        bag_path: rosbag2 folder (``metadata.yaml`` + ``.db3`` or ``.mcap``).
        out_dir: the recording folder to write (must not exist or be empty, unless
            ``overwrite``); a failed import removes what it wrote.
        cfg: importer config (``load_config()``; a Config or a dict).
        calib: path or dict with ``cam2platform``, ``radar2platform`` (4x4, sensor ->
            platform) and ``origin`` {lat, lon, alt}; a ``camera`` block in it is replaced
            by the bag's camera_info.
        meta: path or dict with meta.json's fields (``required_meta``); ``camera_fps``,
            ``radar_hz``, ``log_hz`` are estimated from the stamps when absent.
        flight_log: the drone's CSV log, checked and copied to ``flight_log.csv``.

    Returns the summary dict (also stored, without examples and timing, in meta.json
    ``extra.import``): per topic the messages read / written / skipped by reason / stamp
    fallbacks, radar point counts, ``messages`` read and ``messages_per_s``.
    """
    from .dji_log import read_flight_log
    cfg = config_utils.cfg_dict(cfg, DEFAULT_CONFIG)
    bag, out = Path(bag_path), Path(out_dir)
    t_start = time.perf_counter()
    axes_matrix(cfg)

    # --- the user's side inputs, checked before anything is written
    calib_d, calib_src = _load_obj(calib, 'calib')
    meta_d, meta_src = _load_obj(meta, 'meta')
    for name in cfg['required_meta']:
        if name not in meta_d:
            raise RecordingError(meta_src, name, 'missing (required_meta of the importer '
                                                 'config)')
    if flight_log is None:
        raise RecordingError('<flight log>', '<file>', 'no flight log CSV given')
    log = read_flight_log(flight_log)
    provisional = dict({name: 1.0 for name in _RATES}, **meta_d)   # rates filled at the end
    RecordingMeta.from_dict(provisional, meta_src)

    stats = _Stats(int(cfg['max_skip_examples']))
    reader = _open_reader(bag, cfg)
    created = False
    try:
        radar_c = _connections(reader, bag, cfg, 'radar', True)
        img_role, img_c = None, []
        for role in cfg['image_preference']:
            cs = _connections(reader, bag, cfg, role, False)
            if cs and sum(c.msgcount for c in cs):
                img_role, img_c = role, cs
                break
        if not img_c:
            names = ' or '.join(repr(cfg['topics'][r]) for r in cfg['image_preference'])
            raise RecordingError(bag, 'topics.image', f'no image messages on {names}; '
                                 f'topics: {sorted({c.topic for c in reader.connections})}')
        _count_unused(reader, bag, cfg, img_role, stats)
        cam, changed = _read_camera(reader, bag, cfg,
                                    _connections(reader, bag, cfg, 'camera_info', False),
                                    stats, calib_d, calib_src)
        calibration = Calibration.from_dict(dict(calib_d, camera=asdict(cam)), calib_src)
        _check_radar_layout(reader, bag, cfg, radar_c)

        if out.exists() and any(out.iterdir()):
            if not overwrite:
                raise RecordingError(out, '<folder>', 'output recording folder exists and is '
                                                      'not empty (pass overwrite)')
            shutil.rmtree(out)
        created = True
        writer = RecordingWriter(out, RecordingMeta.from_dict(provisional, meta_src),
                                 calibration, jpeg_quality=int(cfg['jpeg_quality']))
        shutil.copyfile(flight_log, writer.flight_log_path)
        imp = _Importer(reader, bag, cfg, writer, (cam.width, cam.height), img_role, stats)
        selected = radar_c + img_c
        total = sum(c.msgcount for c in selected)
        bar = None
        if cfg['show_progress'] and verbose and total:
            from mmengine.utils import ProgressBar
            bar = ProgressBar(total)
        imp.run(selected, bar)
        if bar is not None:
            print()
        for kind, role in (('radar', 'radar'), ('image', img_role)):
            if not imp.stamps(kind):
                t = stats.topics.get(cfg['topics'][role], {})
                raise RecordingError(bag, f'topics.{role}', f'no usable messages on '
                                     f'{cfg["topics"][role]!r}; skipped: {t.get("skipped")}; '
                                     f'examples: {dict(stats.examples)}')
        wall = time.perf_counter() - t_start
        n_read = sum(t['messages'] - t['skipped'].get('unused_topic', 0)
                     for t in stats.topics.values())
        unused = {name: t['skipped']['unused_topic'] for name, t in stats.topics.items()
                  if t['skipped'].get('unused_topic')}
        summary = {
            'bag': str(bag), 'out_dir': str(out), 'image_topic': cfg['topics'][img_role],
            'topics': stats.topics, 'examples': dict(stats.examples), 'radar': imp.radar,
            'jpeg_zero_padding_trimmed': imp.jpeg_trimmed, 'camera_info_changed': changed,
            'stamp_fallbacks': sum(t['stamp_fallbacks'] for t in stats.topics.values()),
            'skipped': sum(sum(t['skipped'].values()) for t in stats.topics.values()),
            'unused_topics': unused, 'messages': n_read, 'wall_s': wall,
            'messages_per_s': n_read / wall if wall > 0 else float('nan')}
        summary['estimated_meta'] = _write_meta(
            out, meta_d, meta_src, summary,
            {'camera_fps': _rate_hz(imp.stamps('image')), 'radar_hz': _rate_hz(imp.stamps(
                'radar')), 'log_hz': _rate_hz(np.round(np.asarray(log.t) * NS))})
    except BaseException:
        if created:
            shutil.rmtree(out, ignore_errors=True)
        raise
    finally:
        reader.close()
    if verbose:
        from mmengine.logging import print_log
        print_log(format_summary(summary), logger='current')
    return summary


_RATES = ('camera_fps', 'radar_hz', 'log_hz')


def _count_unused(reader, bag: Path, cfg: dict, img_role: str, stats: _Stats):
    """Count every connection of the bag that is not imported (the radar, ``img_role``'s
    image and the camera_info topics are) under ``unused_topic``, per topic: the other
    image topic of ``image_preference`` and any topic the config does not name."""
    imported = {cfg['topics'][r] for r in ('radar', img_role, 'camera_info')}
    roles = {cfg['topics'][r]: r for r in cfg['image_preference']}
    for c in reader.connections:
        if c.topic in imported:
            continue
        role = roles.get(c.topic, 'unused')
        if role != 'unused':
            _connections(reader, bag, cfg, role, False)       # checks the message type
            why = f'{cfg["topics"][img_role]!r} is imported: image_preference'
        else:
            why = 'not a topic of the importer config (topics)'
        t = stats.topic(c.topic, c.msgtype, role)
        t['messages'] += c.msgcount
        if c.msgcount:
            stats.skip(t, 'unused_topic', c.topic, f'{c.msgcount} {c.msgtype} messages not '
                       f'read ({why})', c.msgcount)


def _write_meta(out: Path, meta_d: dict, meta_src, summary: dict,
                rates: Dict[str, Optional[float]]) -> List[str]:
    """Write the final meta.json (rates estimated where the user gave none, importer
    version, the summary under ``extra.import``); returns the estimated field names."""
    from importlib.metadata import PackageNotFoundError, version
    final, estimated = dict(meta_d), []
    for name in _RATES:
        if name not in final:
            if rates[name] is None:
                raise RecordingError(meta_src, name, 'missing, and too few stamps to '
                                                     'estimate it')
            final[name] = rates[name]
            estimated.append(name)
    try:
        rb_version = version('rosbags')
    except PackageNotFoundError:
        rb_version = 'unknown'
    final['software'] = dict(final.get('software', {}), importer=IMPORTER, rosbags=rb_version)
    record = {k: v for k, v in summary.items() if k not in ('examples', 'wall_s',
                                                            'messages_per_s')}
    record['estimated_meta'] = estimated
    final['extra'] = dict(final.get('extra', {}), **{'import': record})
    write_json(out / Recording.META, asdict(RecordingMeta.from_dict(final, meta_src)))
    return estimated


def format_summary(summary: dict) -> str:
    """Human-readable lines of :func:`import_bag`'s summary."""
    lines = [f'{summary["bag"]} -> {summary["out_dir"]}: {summary["messages"]} messages in '
             f'{summary["wall_s"]:.2f} s ({summary["messages_per_s"]:.0f} messages/s)']
    for name, t in summary['topics'].items():
        skipped = ', '.join(f'{k} {v}' for k, v in t['skipped'].items()) or 'none'
        used = f', {t["used"]} used (not written)' if t['used'] else ''
        lines.append(f'  {name} [{t["msgtype"]}]: {t["messages"]} read, {t["written"]} '
                     f'written{used}, skipped: {skipped}, stamp fallbacks to log time: '
                     f'{t["stamp_fallbacks"]}')
    r = summary['radar']
    lines.append(f'  radar points: {r["points"]}, dropped non-finite: '
                 f'{r["dropped_nonfinite"]}, sweeps without (filled) columns: '
                 f'{r["missing_columns"] or "none"}')
    if r['vector_fields']:
        lines.append(f'  PointCloud2 fields with count > 1 read as their first element '
                     f'(sweeps): {r["vector_fields"]}')
    if summary['unused_topics']:
        lines.append(f'  topics not imported (messages): {summary["unused_topics"]}')
    if summary['camera_info_changed']:
        lines.append(f'  camera_info changed in {summary["camera_info_changed"]} messages '
                     '(the first is used)')
    if summary['jpeg_zero_padding_trimmed']:
        lines.append(f'  JPEG zero padding trimmed: {summary["jpeg_zero_padding_trimmed"]}')
    if summary['estimated_meta']:
        lines.append(f'  estimated from stamps: {summary["estimated_meta"]}')
    for reason, ex in summary['examples'].items():
        lines.append(f'  e.g. {reason}: ' + '; '.join(ex))
    return '\n'.join(lines)


# ============================================================================ write
def write_bag(recording_dir, bag_path, cfg=None, storage: str = 'sqlite3',
              compressed: bool = True, radar_layout=None, image_encoding: Optional[str] = None,
              include: Sequence[str] = ('radar', 'image', 'camera_info'),
              header_stamp_fn: Optional[Callable[[str, int], int]] = None) -> dict:
    """Write a recording as a ROS 2 bag with the drivers' topics (config ``topics``).

    Args:
        recording_dir: a recording folder (raw layout).
        bag_path: the bag folder to create (must not exist).
        storage: ``'sqlite3'`` or ``'mcap'``.
        compressed: CompressedImage with the JPEG bytes unchanged (else a raw Image in
            ``image_encoding``, default ``writer.image_encoding``).
        radar_layout: a key of ``writer.radar_layouts`` (``'ti_ros2'``: x, y, z, intensity,
            velocity; ``'legacy'``: no velocity) or a list of those field names; the radar
            ``noise`` column is not carried (the driver does not publish it).
        include: which of radar / image / camera_info to write (camera_info is published
            with each image, with its stamp).
        header_stamp_fn: ``(kind, stamp_ns) -> header stamp ns`` (kind: radar, image,
            camera_info), e.g. to write broken stamps; the log time stays the recording's
            stamp.

    Returns ``{topic: message count}``.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    cfg = config_utils.cfg_dict(cfg, DEFAULT_CONFIG)
    wcfg = cfg['writer']
    ts = _typestore(cfg)
    rec = Recording(recording_dir)
    rot = axes_matrix(cfg)
    layout = radar_layout or wcfg['radar_layout']
    fields = list(wcfg['radar_layouts'][layout] if isinstance(layout, str) else layout)
    encoding = image_encoding or wcfg['image_encoding']
    plugins = {'sqlite3': StoragePlugin.SQLITE3, 'mcap': StoragePlugin.MCAP}
    if storage not in plugins:
        raise ValueError(f'write_bag: storage {storage!r} is not one of {sorted(plugins)}')
    stamp_of = header_stamp_fn or (lambda kind, ns: ns)
    img_role = 'compressed_image' if compressed else 'image'

    events = []   # (log ns, order, kind, stamp)
    if 'radar' in include:
        events += [(int(s), 0, 'radar', int(s)) for s in rec.radar_stamps()]
    for s in rec.camera_stamps():
        if 'camera_info' in include:
            events.append((int(s), 1, 'camera_info', int(s)))
        if 'image' in include:
            events.append((int(s), 2, 'image', int(s)))
    events.sort()
    counts = defaultdict(int)
    with Writer(Path(bag_path), version=int(wcfg['bag_version']),
                storage_plugin=plugins[storage]) as w:
        conns = {}
        for kind, role in (('radar', 'radar'), ('image', img_role),
                           ('camera_info', 'camera_info')):
            if kind in include:
                conns[kind] = w.add_connection(cfg['topics'][role], MSGTYPES[role],
                                               typestore=ts)
        for log_ns, _, kind, stamp in events:
            hs = stamp_of(kind, stamp)
            if kind == 'radar':
                msg = make_pointcloud2(ts, rec.read_radar(stamp), hs, fields, rot,
                                       wcfg['radar_frame_id'])
            elif kind == 'camera_info':
                msg = make_camera_info(ts, rec.calib.camera, hs, wcfg['camera_frame_id'], cfg)
            elif compressed:
                Header = ts.types['std_msgs/msg/Header']
                msg = ts.types[COMPRESSED_IMAGE](
                    header=Header(stamp=_stamp_msg(ts, hs), frame_id=wcfg['camera_frame_id']),
                    format=wcfg['compressed_format'],
                    data=np.frombuffer(rec.camera_path(stamp).read_bytes(), np.uint8))
            else:
                msg = rgb_to_image(ts, read_jpeg(rec.camera_path(stamp)), hs, encoding, cfg,
                                   wcfg['camera_frame_id'])
            c = conns[kind]
            w.write(c, log_ns, ts.serialize_cdr(msg, c.msgtype))
            counts[c.topic] += 1
    return dict(counts)


__all__ = ['DEFAULT_CONFIG', 'SKIP_REASONS', 'load_config', 'import_bag', 'write_bag',
           'format_summary', 'radar_rows', 'pointcloud2_to_array', 'pointcloud2_fields',
           'vector_fields',
           'make_pointcloud2', 'image_to_rgb', 'rgb_to_image', 'check_jpeg_bytes',
           'camera_calib_from_info', 'make_camera_info', 'pick_stamp', 'header_stamp_ns',
           'axes_matrix']
