"""Write a recording folder in the raw layout (simulator and importers), and JSON with
numpy values."""
import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from .constants import RADAR_DIM
from .metadata import Calibration, RecordingMeta
from .reader import Recording


class RecordingWriter:
    """Write a recording folder in the raw layout (used by the simulator and importers)."""

    def __init__(self, root, meta: RecordingMeta, calib: Calibration, jpeg_quality: int = 90):
        self.root = Path(root)
        self.jpeg_quality = int(jpeg_quality)
        (self.root / Recording.CAMERA_DIR).mkdir(parents=True, exist_ok=True)
        (self.root / Recording.RADAR_DIR).mkdir(parents=True, exist_ok=True)
        write_json(self.root / Recording.META, asdict(meta))
        write_json(self.root / Recording.CALIB, calib.to_dict())

    def write_image(self, stamp_ns: int, rgb: np.ndarray):
        """``rgb``: (H, W, 3) uint8."""
        from PIL import Image
        Image.fromarray(np.ascontiguousarray(rgb, dtype=np.uint8)).save(
            self.root / Recording.CAMERA_DIR / f'{int(stamp_ns)}.jpg',
            quality=self.jpeg_quality)

    def write_jpeg_bytes(self, stamp_ns: int, data: bytes):
        (self.root / Recording.CAMERA_DIR / f'{int(stamp_ns)}.jpg').write_bytes(data)

    def write_radar(self, stamp_ns: int, points: np.ndarray):
        """``points``: (N, 6) rows (x, y, z, v_r, snr, noise) in the radar frame."""
        pts = np.asarray(points, dtype='<f4').reshape(-1, RADAR_DIM)
        (self.root / Recording.RADAR_DIR / f'{int(stamp_ns)}.bin').write_bytes(pts.tobytes())

    @property
    def flight_log_path(self) -> Path:
        return self.root / Recording.FLIGHT_LOG


def write_json(path, obj):
    Path(path).write_text(json.dumps(obj, indent=2, default=_json_default))


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f'not JSON serialisable: {type(o)}')
