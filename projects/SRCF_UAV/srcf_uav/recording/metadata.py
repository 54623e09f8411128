"""``meta.json`` and ``calib.json``: their dataclasses and validation (every error names
the file and the field)."""
import math
from dataclasses import asdict, dataclass, field
from typing import Dict, List, Optional

import numpy as np

from .constants import DISTORTION_MODELS, FORMAT_VERSION, LIGHTINGS, SCENES
from .errors import RecordingError


@dataclass
class RecordingMeta:
    """Contents of ``meta.json``.

    ``clock_offset_s`` is the drone log clock minus the sensor clock (seconds): a log row
    stamped ``t_log`` happened at sensor time ``t_log - clock_offset_s``. ``None`` means
    unknown (the converter then assumes 0 and says so).
    """
    scene: str
    lighting: str
    drone_model: str
    camera_pitch_deg: float
    camera_fps: float
    radar_hz: float
    log_hz: float
    clock_offset_s: Optional[float] = None
    format_version: int = FORMAT_VERSION
    software: Dict[str, str] = field(default_factory=dict)
    extra: Dict = field(default_factory=dict)

    @classmethod
    def from_dict(cls, d: dict, path) -> 'RecordingMeta':
        if not isinstance(d, dict):
            raise RecordingError(path, '<root>', 'expected a JSON object')
        out = {}
        for name, kind in (('scene', str), ('lighting', str), ('drone_model', str),
                           ('camera_pitch_deg', float), ('camera_fps', float),
                           ('radar_hz', float), ('log_hz', float)):
            out[name] = _typed(d, name, kind, path)
        for name, allowed in (('scene', SCENES), ('lighting', LIGHTINGS)):
            if out[name] not in allowed:
                raise RecordingError(path, name, f'{out[name]!r} is not one of {allowed}')
        for name in ('camera_fps', 'radar_hz', 'log_hz'):
            if not out[name] > 0:
                raise RecordingError(path, name, f'must be positive, got {out[name]}')
        off = d.get('clock_offset_s')
        if off is not None:
            off = _typed(d, 'clock_offset_s', float, path)
        version = d.get('format_version', FORMAT_VERSION)
        if version != FORMAT_VERSION:
            raise RecordingError(path, 'format_version',
                                 f'unsupported version {version!r} (reader: {FORMAT_VERSION})')
        objects = {}
        for name in ('software', 'extra'):
            objects[name] = d.get(name, {})
            if not isinstance(objects[name], dict):
                raise RecordingError(path, name, f'expected a JSON object, got {objects[name]!r}')
        return cls(clock_offset_s=off, format_version=version, **objects, **out)


@dataclass
class CameraCalib:
    """Pinhole intrinsics (pixels) at ``width`` x ``height`` plus lens distortion in OpenCV
    order (rational_polynomial: k1, k2, p1, p2, k3, k4, k5, k6)."""
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion_model: str = 'rational_polynomial'
    distortion: List[float] = field(default_factory=lambda: [0.0] * 8)

    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsic matrix."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], np.float64)

    @property
    def dist_coeffs(self) -> np.ndarray:
        return np.asarray(self.distortion, np.float64)

    def scaled(self, width: int, height: int) -> 'CameraCalib':
        """The same lens at another resolution (distortion is resolution-free)."""
        sx, sy = width / self.width, height / self.height
        return CameraCalib(width, height, self.fx * sx, self.fy * sy,
                           (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5,
                           self.distortion_model, list(self.distortion))


@dataclass
class Calibration:
    """Contents of ``calib.json``: camera, extrinsics (4x4, sensor -> platform) and origin."""
    camera: CameraCalib
    cam2platform: np.ndarray
    radar2platform: np.ndarray
    origin_lat: float
    origin_lon: float
    origin_alt: float

    def to_dict(self) -> dict:
        return {'camera': asdict(self.camera),
                'cam2platform': np.asarray(self.cam2platform).tolist(),
                'radar2platform': np.asarray(self.radar2platform).tolist(),
                'origin': {'lat': self.origin_lat, 'lon': self.origin_lon,
                           'alt': self.origin_alt}}

    @classmethod
    def from_dict(cls, d: dict, path) -> 'Calibration':
        if not isinstance(d, dict):
            raise RecordingError(path, '<root>', 'expected a JSON object')
        cam = d.get('camera')
        if not isinstance(cam, dict):
            raise RecordingError(path, 'camera', 'missing or not an object')
        cam_kw = {}
        for name, kind in (('width', int), ('height', int), ('fx', float), ('fy', float),
                           ('cx', float), ('cy', float)):
            cam_kw[name] = _typed(cam, name, kind, path, prefix='camera.')
        for name in ('width', 'height', 'fx', 'fy'):
            if not cam_kw[name] > 0:
                raise RecordingError(path, f'camera.{name}',
                                     f'must be positive, got {cam_kw[name]}')
        model = cam.get('distortion_model', 'none')
        if not isinstance(model, str) or model not in DISTORTION_MODELS:
            raise RecordingError(path, 'camera.distortion_model',
                                 f'{model!r} is not one of {sorted(DISTORTION_MODELS)}')
        dist = cam.get('distortion', [])
        if (not isinstance(dist, list) or len(dist) != DISTORTION_MODELS[model]
                or not all(_finite_number(v) for v in dist)):
            raise RecordingError(path, 'camera.distortion',
                                 f'expected {DISTORTION_MODELS[model]} finite numbers for '
                                 f'{model}, got {dist!r}')
        mats = {name: _rigid(d, name, path) for name in ('cam2platform', 'radar2platform')}
        origin = d.get('origin')
        if not isinstance(origin, dict):
            raise RecordingError(path, 'origin', 'missing or not an object')
        lat = _typed(origin, 'lat', float, path, prefix='origin.')
        lon = _typed(origin, 'lon', float, path, prefix='origin.')
        alt = _typed(origin, 'alt', float, path, prefix='origin.')
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            raise RecordingError(path, 'origin', f'lat/lon out of range: {lat}, {lon}')
        return cls(CameraCalib(distortion_model=model, distortion=[float(v) for v in dist],
                               **cam_kw), origin_lat=lat, origin_lon=lon, origin_alt=alt, **mats)


def _finite_number(v) -> bool:
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        return False
    try:
        return math.isfinite(v)
    except OverflowError:      # a JSON integer beyond float range (e.g. 1e400 written out)
        return False


def _typed(d: dict, name: str, kind, path, prefix: str = ''):
    if name not in d:
        raise RecordingError(path, prefix + name, 'missing')
    v = d[name]
    if kind is str:
        if not isinstance(v, str) or not v:
            raise RecordingError(path, prefix + name, f'expected a non-empty string, got {v!r}')
        return v
    if not _finite_number(v):
        raise RecordingError(path, prefix + name, f'expected a finite number, got {v!r}')
    if kind is int:
        if float(v) != int(v):
            raise RecordingError(path, prefix + name, f'expected an integer, got {v!r}')
        return int(v)
    return float(v)


def _rigid(d: dict, name: str, path) -> np.ndarray:
    if name not in d:
        raise RecordingError(path, name, 'missing')
    try:
        m = np.asarray(d[name], dtype=np.float64)
    except (TypeError, ValueError, OverflowError):   # overflow: an integer beyond float range
        raise RecordingError(path, name, 'not a numeric 4x4 matrix') from None
    if m.shape != (4, 4) or not np.all(np.isfinite(m)):
        raise RecordingError(path, name, f'expected a finite 4x4 matrix, got shape {m.shape}')
    rot = m[:3, :3]
    if (not np.allclose(rot @ rot.T, np.eye(3), atol=1e-4) or np.linalg.det(rot) < 0
            or not np.allclose(m[3], [0, 0, 0, 1])):
        raise RecordingError(path, name, 'not a rigid transform (rotation must be orthonormal, '
                                         'det +1, last row 0 0 0 1)')
    return m
