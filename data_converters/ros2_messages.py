"""ROS 2 sensor messages (TI mmWave radar + Azure Kinect) <-> the raw recording's arrays.

Decoding, for :mod:`~srcf_uav_converters.ros2_import`:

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
* header stamps -> integer nanoseconds.

Encoding (the same messages from a recording), for :mod:`~srcf_uav_converters.ros2_export`
and the tests: :func:`make_pointcloud2`, :func:`rgb_to_image`, :func:`make_camera_info`.
A message the recording cannot take raises ``_Skip`` (one of :data:`SKIP_REASONS`, counted by
the importer) or ``_FieldError`` (the importer raises a
:class:`~srcf_uav.recording.RecordingError` naming the field).
"""
import io
from collections import OrderedDict
from typing import Dict, List, Sequence, Tuple

import numpy as np

from srcf_uav.recording import DISTORTION_MODELS, RADAR_DIM, CameraCalib

from .key_frames import NS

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


# ============================================================================ typestore and axes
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
    except (UnidentifiedImageError, OSError, SyntaxError,
            Image.DecompressionBombError) as e:   # the bomb: PIL's pixel limit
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
    if not (k[0] > 0 and k[4] > 0):     # calib.json needs positive focal lengths
        raise _FieldError('CameraInfo.k', f'focal lengths K[0][0] = {k[0]}, K[1][1] = {k[4]} '
                                          'must be positive')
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
    if not np.all(np.isfinite(d)):
        raise _FieldError('CameraInfo.d', f'expected finite coefficients, got {d}')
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


__all__ = ['SKIP_REASONS', 'POINTCLOUD2', 'IMAGE', 'COMPRESSED_IMAGE', 'CAMERA_INFO',
           'MSGTYPES', 'POINTFIELD_DTYPES', 'axes_matrix', 'header_stamp_ns', 'radar_rows',
           'pointcloud2_to_array', 'pointcloud2_fields', 'vector_fields', 'make_pointcloud2',
           'image_to_rgb', 'rgb_to_image', 'check_jpeg_bytes', 'camera_calib_from_info',
           'make_camera_info']
