"""Read access to a recording folder: meta, calibration, stamps, radar sweeps and images,
each validated as it is read."""
import json
import os
import re
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import numpy as np

from .constants import RADAR_DIM, RADAR_FIELDS
from .errors import RecordingError
from .metadata import Calibration, RecordingMeta

_STAMP_RE = re.compile(r'^(\d+)$')
# largest image (pixels) read_jpeg decodes: a corrupt header can claim up to 65535 x 65535
# (12 GiB as RGB); PIL's own bomb check may be off (nuscenes-devkit, imported with mmdet3d,
# sets Image.MAX_IMAGE_PIXELS to 1.6e11). 2**27 is 32x a 12 MP (Azure Kinect 4096x3072) frame.
MAX_JPEG_PIXELS = 1 << 27


def load_json(path: Path):
    if not path.is_file():
        raise RecordingError(path, '<file>', 'missing')
    try:
        return json.loads(path.read_text())
    # ValueError beyond JSONDecodeError: an integer literal over Python's digit limit;
    # RecursionError: nesting deeper than the parser's stack
    except (ValueError, UnicodeDecodeError, RecursionError) as e:
        raise RecordingError(path, '<file>', f'malformed JSON: {type(e).__name__}: '
                                             f'{str(e)[:200]}') from None


# ----------------------------------------------------------------------------- reader
class Recording:
    """Read access to one recording folder; each reader validates what it returns."""

    META = 'meta.json'
    CALIB = 'calib.json'
    CAMERA_DIR = 'camera'
    RADAR_DIR = 'radar'
    FLIGHT_LOG = 'flight_log.csv'

    def __init__(self, root):
        self.root = Path(root)
        if not self.root.is_dir():
            raise RecordingError(self.root, '<folder>', 'recording folder does not exist')
        self.name = self.root.name
        self.meta = RecordingMeta.from_dict(load_json(self.root / self.META),
                                            self.root / self.META)
        self.calib = Calibration.from_dict(load_json(self.root / self.CALIB),
                                           self.root / self.CALIB)
        self._stamps: Dict[str, np.ndarray] = {}

    @property
    def flight_log_path(self) -> Path:
        return self.root / self.FLIGHT_LOG

    def _list(self, sub: str, suffix: str) -> np.ndarray:
        if sub in self._stamps:
            return self._stamps[sub]
        folder = self.root / sub
        if not folder.is_dir():
            raise RecordingError(folder, '<folder>', 'missing')
        stamps, names = [], {}
        for entry in os.scandir(folder):
            stem, ext = os.path.splitext(entry.name)
            if ext != suffix:
                continue
            if not _STAMP_RE.match(stem):
                raise RecordingError(folder / entry.name, 'file name',
                                     f'expected <utc_ns>{suffix}, got {entry.name!r}')
            stamp = int(stem)
            if stamp in names:   # e.g. a zero-padded copy: the readers would see only one
                raise RecordingError(folder / entry.name, 'file name',
                                     f'duplicate stamp {stamp}: also {names[stamp]!r}')
            names[stamp] = entry.name
            stamps.append(stamp)
        out = np.sort(np.asarray(stamps, dtype=np.int64))
        self._stamps[sub] = out
        return out

    def camera_stamps(self) -> np.ndarray:
        """(N,) int64 sorted UTC nanoseconds of the camera frames."""
        return self._list(self.CAMERA_DIR, '.jpg')

    def radar_stamps(self) -> np.ndarray:
        """(N,) int64 sorted UTC nanoseconds of the radar sweeps."""
        return self._list(self.RADAR_DIR, '.bin')

    def camera_path(self, stamp: int) -> Path:
        return self.root / self.CAMERA_DIR / f'{int(stamp)}.jpg'

    def radar_path(self, stamp: int) -> Path:
        return self.root / self.RADAR_DIR / f'{int(stamp)}.bin'

    def read_radar(self, stamp: int, sample: Optional[str] = None) -> np.ndarray:
        """(N, 6) float32 rows (x, y, z, v_r, snr, noise); N may be 0."""
        return read_radar_file(self.radar_path(stamp), sample)

    def read_image(self, stamp: int, sample: Optional[str] = None) -> np.ndarray:
        """(H, W, 3) uint8 RGB."""
        return read_jpeg(self.camera_path(stamp), sample)


def read_radar_file(path, sample: Optional[str] = None) -> np.ndarray:
    """Read one TI radar sweep file, checking length, shape and finiteness."""
    path = Path(path)
    if not path.is_file():
        raise RecordingError(path, '<file>', 'radar sweep missing', sample)
    raw = path.read_bytes()
    row = RADAR_DIM * 4
    if len(raw) % row:
        raise RecordingError(path, '<file>', f'truncated: {len(raw)} bytes is not a multiple '
                                             f'of {row} (float32 x {RADAR_DIM} fields)', sample)
    pts = np.frombuffer(raw, dtype='<f4').reshape(-1, RADAR_DIM)
    bad = ~np.isfinite(pts)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise RecordingError(path, RADAR_FIELDS[c],
                             f'non-finite value {pts[r, c]} in row {r} '
                             f'({int(bad.any(1).sum())} rows affected)', sample)
    return pts.astype(np.float32)


def check_jpeg(path, sample: Optional[str] = None, size: Optional[Tuple[int, int]] = None):
    """Cheap validity check of a JPEG without full decode (markers + PIL's verify); with
    ``size`` = (width, height) also the image size (the calibration's)."""
    from PIL import Image, UnidentifiedImageError
    path = Path(path)
    if not path.is_file():
        raise RecordingError(path, '<file>', 'image missing', sample)
    with open(path, 'rb') as f:
        head = f.read(2)
        f.seek(max(path.stat().st_size - 2, 0))
        tail = f.read(2)
    if head != b'\xff\xd8' or tail != b'\xff\xd9':
        raise RecordingError(path, '<file>', 'corrupt JPEG (missing start/end marker)', sample)
    try:
        with Image.open(path) as im:
            got = im.size
            im.verify()
    except (UnidentifiedImageError, OSError, SyntaxError,
            Image.DecompressionBombError) as e:   # the bomb: PIL's pixel limit
        raise RecordingError(path, '<file>', f'corrupt JPEG: {e}', sample) from None
    if size is not None and tuple(got) != tuple(size):
        raise RecordingError(path, '<file>', f'image is {got[0]}x{got[1]}, the calibration '
                                             f'(camera.width x camera.height) {size[0]}x{size[1]}',
                             sample)


def read_jpeg(path, sample: Optional[str] = None) -> np.ndarray:
    """Decode a JPEG to (H, W, 3) uint8 RGB, with errors naming the file."""
    from PIL import Image, UnidentifiedImageError
    path = Path(path)
    if not path.is_file():
        raise RecordingError(path, '<file>', 'image missing', sample)
    try:
        with Image.open(path) as im:
            if im.size[0] * im.size[1] > MAX_JPEG_PIXELS:
                raise RecordingError(path, '<file>', f'corrupt JPEG: header claims '
                                     f'{im.size[0]}x{im.size[1]} pixels (over '
                                     f'MAX_JPEG_PIXELS {MAX_JPEG_PIXELS})', sample)
            im.load()
            return np.asarray(im.convert('RGB'))
    except (UnidentifiedImageError, OSError, SyntaxError,
            Image.DecompressionBombError) as e:   # the bomb: PIL's pixel limit
        raise RecordingError(path, '<file>', f'corrupt JPEG: {e}', sample) from None


def list_recordings(root) -> List[Path]:
    """Recording folders under ``root`` (a folder holding meta.json), sorted by name; ``root``
    may itself be one recording."""
    root = Path(root)
    if (root / Recording.META).is_file():
        return [root]
    if not root.is_dir():
        raise RecordingError(root, '<folder>', 'does not exist')
    return sorted(p for p in root.iterdir() if (p / Recording.META).is_file())
