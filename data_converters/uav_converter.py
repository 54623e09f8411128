"""Raw recordings -> mmdet3d v2-style info files (the contract: ``docs/data_format.md``).

One pass per recording:

1. read ``meta.json``, ``calib.json``, the flight log and the stamp listings (a bad one makes
   the whole recording ``bad_recording``);
2. turn the log into a pose track on the sensor clock in the platform frame (rows with
   GPSLevel >= ``min_gps_level``; ``t_sensor = t_log - clock_offset_s``; WGS84 -> UTM grid);
   ``clock_offset_s`` from meta.json, or estimated from radar vs RTK range when it is null
   (``clock_align``, :mod:`srcf_uav_converters.clock_align`), else 0 s with a warning;
3. pick key frames on a ``key_hz`` UTC grid, attach ``num_history`` previous camera frames
   and the ``num_radar_sweeps`` latest radar sweeps, interpolate the drone pose to the key
   time (cubic Hermite on positions with the logged velocities, linear velocity, yaw on the
   circle) and build the sample;
4. assign contiguous time blocks to train/val/test and drop samples whose history/radar
   window straddles two splits (``split_guard``).

Every key-frame candidate is either kept or counted under exactly one skip reason
(``REASONS``), with examples naming the file and field at fault in the summary.

Paths in the info files are relative to ``out_dir`` (the dataset's ``data_root``):
recordings stored under ``<out_dir>/recordings/<name>`` give ``recordings/<name>/camera/...``
as the contract shows; recordings elsewhere are referenced with ``os.path.relpath`` (e.g.
``../sim/<name>/camera/...``), which the dataset resolves against ``data_root`` the same way.
The stacked radar files are written to ``<out_dir>/radar_points/<token>.bin``.
"""
import math
import os
import shutil
import time
import zlib
from collections import OrderedDict, defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional

import numpy as np

from srcf_uav.recording import (Recording, RecordingError, check_jpeg, list_recordings,
                                read_radar_file, transform_points, wrap_angle)

from . import config_utils
from .dji_log import KEPT_ROW_ISSUES, FlightLog, read_flight_log
from .drones import get_drone

# Skip reasons of a key-frame candidate, in the order they are checked.
REASONS = ('missing_image', 'missing_history', 'missing_radar', 'no_valid_pose',
           'split_guard', 'drone_outside_fov', 'bad_image', 'bad_radar')
RECORDING_REASON = 'bad_recording'   # counted per recording, not per candidate
SPLITS = ('train', 'val', 'test')
CLASSES = ('uav',)
CAM = 'CAM_FRONT'
NUM_PTS_FEATS = 6                    # x, y, z, rcs, v_r, dt
INFO_VERSION = '1.0'
RADAR_POINTS_DIR = '{tag}_radar_points'   # per-sample stacked radar files under out_dir
NS = 1_000_000_000                   # nanoseconds per second (unit conversion, not a knob)
DEFAULT_CONFIG = Path(__file__).resolve().parents[1] / 'configs' / 'converters' / 'uav_default.py'


# ============================================================================ config
def load_config(path=None, options: Optional[dict] = None):
    """The converter config (``configs/converters/uav_default.py`` unless ``path``) with
    ``options`` (``{'key': value}``, dotted keys allowed) merged in."""
    return config_utils.load_config(DEFAULT_CONFIG, path, options)


def grid_axes(frame, cfg):
    """``(north, east)``, each (2,): the platform-grid directions of true north and east
    (``grid_correction``: measured at the platform origin over ``grid_probe_m``; else the
    literal axes +y / +x)."""
    if cfg['grid_correction']:
        return frame.true_axes_in_grid(cfg['grid_probe_m'])
    return np.array([0.0, 1.0]), np.array([1.0, 0.0])


def reference_ns(cam_stamps, radar_stamps=()) -> int:
    """A recording's reference second (ns): its first camera stamp (else first radar
    stamp, else 0) floored to a whole second; track times are seconds since it."""
    first = (int(cam_stamps[0]) if len(cam_stamps)
             else int(radar_stamps[0]) if len(radar_stamps) else 0)
    return (first // NS) * NS


# ============================================================================ angles
def heading_to_yaw(heading_deg, north=np.array([0.0, 1.0]), east=np.array([1.0, 0.0])):
    """Compass heading (deg clockwise from true north, (N,)) -> platform yaw (N,) in
    [-pi, pi), counter-clockwise from +x. With the literal axes this is
    ``pi/2 - radians(heading)``; ``north``/``east`` (2,) from
    :meth:`PlatformFrame.true_axes_in_grid` add the grid convergence."""
    h = np.radians(np.asarray(heading_deg, np.float64))
    d = np.cos(h)[..., None] * north + np.sin(h)[..., None] * east
    return wrap_angle(np.arctan2(d[..., 1], d[..., 0]))


# ============================================================================ pose track
@dataclass
class PoseTrack:
    """Valid drone log rows on the sensor clock, platform frame. ``t`` (M,) seconds relative
    to the recording's reference second; ``pos`` (M, 3) body centre; ``vel`` (M, 3) m/s;
    ``yaw`` (M,) rad; ``gps_level`` (M,) int."""
    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    yaw: np.ndarray
    gps_level: np.ndarray

    def interpolate(self, tq, max_gap: float, eps: float = 0.0):
        """Pose at sensor times ``tq`` (K,). Returns ``valid`` (K,) bool (a valid row within
        ``max_gap`` s before and after; a row within ``eps`` s of ``tq`` counts as both),
        ``pos`` (K, 3), ``vel`` (K, 3), ``yaw`` (K,), ``gps_level`` (K,); invalid entries
        are NaN / 0."""
        tq = np.asarray(tq, np.float64)
        k, m = len(tq), len(self.t)
        pos = np.full((k, 3), np.nan)
        vel = np.full((k, 3), np.nan)
        yaw = np.full(k, np.nan)
        gps = np.zeros(k, int)
        if m == 0 or k == 0:
            return np.zeros(k, bool), pos, vel, yaw, gps
        i0 = np.searchsorted(self.t, tq + eps, side='right') - 1   # t[i0] <= tq (+ eps)
        i1 = np.searchsorted(self.t, tq - eps, side='left')        # t[i1] >= tq (- eps)
        i1 = np.where((i0 >= 0) & (i0 < i1), i1, np.maximum(i0, 0))  # exact row: i1 = i0
        ok0 = i0 >= 0
        ok1 = i1 < m
        a = np.clip(i0, 0, m - 1)
        b = np.clip(i1, 0, m - 1)
        valid = (ok0 & ok1 & (tq - self.t[a] <= max_gap + eps)
                 & (self.t[b] - tq <= max_gap + eps))
        a, b, tv = a[valid], b[valid], tq[valid]
        h = self.t[b] - self.t[a]
        same = h <= 0
        hs = np.where(same, 1.0, h)
        s = np.where(same, 0.0, np.clip((tv - self.t[a]) / hs, 0.0, 1.0))[:, None]
        h00 = 2 * s ** 3 - 3 * s ** 2 + 1
        h10 = s ** 3 - 2 * s ** 2 + s
        h01 = -2 * s ** 3 + 3 * s ** 2
        h11 = s ** 3 - s ** 2
        hh = np.where(same, 0.0, h)[:, None]
        pos[valid] = (h00 * self.pos[a] + h10 * hh * self.vel[a] + h01 * self.pos[b]
                      + h11 * hh * self.vel[b])
        vel[valid] = (1 - s) * self.vel[a] + s * self.vel[b]
        dyaw = wrap_angle(self.yaw[b] - self.yaw[a])
        yaw[valid] = wrap_angle(self.yaw[a] + s[:, 0] * dyaw)
        gps[valid] = np.minimum(self.gps_level[a], self.gps_level[b])
        return valid, pos, vel, yaw, gps


def log_to_track(log: FlightLog, frame, clock_offset_s: float, ref_s: float,
                 min_gps_level: int, north: np.ndarray, east: np.ndarray) -> PoseTrack:
    """Flight log (drone clock, WGS84, NED) -> :class:`PoseTrack` of the rows with
    ``gps_level >= min_gps_level`` on the sensor clock (seconds since ``ref_s``)."""
    keep = log.gps_level >= min_gps_level
    lg = log.select(keep)
    t = (lg.t - ref_s) - clock_offset_s
    pos = frame.to_platform(lg.lat, lg.lon, lg.alt).reshape(-1, 3)
    vn, ve, vd = lg.vel_ned[:, 0], lg.vel_ned[:, 1], lg.vel_ned[:, 2]
    vxy = vn[:, None] * north + ve[:, None] * east
    vel = np.concatenate([vxy, -vd[:, None]], axis=1)
    yaw = heading_to_yaw(lg.heading_deg, north, east)
    return PoseTrack(t=t, pos=pos, vel=vel, yaw=yaw, gps_level=lg.gps_level.astype(int))


# ============================================================================ geometry
def yaw_matrix(yaw: float) -> np.ndarray:
    """(3, 3) rotation about +z by ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def box_corners(box) -> np.ndarray:
    """Bottom-centre box (7,) ``x, y, z, l, w, h, yaw`` -> (8, 3) corners, platform frame."""
    x, y, z, l, w, h, yaw = [float(v) for v in box[:7]]
    dx = np.array([-1, -1, -1, -1, 1, 1, 1, 1]) * l / 2
    dy = np.array([-1, -1, 1, 1, -1, -1, 1, 1]) * w / 2
    dz = np.array([0, 1, 0, 1, 0, 1, 0, 1]) * h
    local = np.stack([dx, dy, dz], axis=1)
    return local @ yaw_matrix(yaw).T + np.array([x, y, z])


def points_in_box(xyz, box, margin: float = 0.0) -> np.ndarray:
    """(N,) bool: points (N, 3) inside the bottom-centre box (7,) grown by ``margin`` m on
    every side."""
    xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
    x, y, z, l, w, h, yaw = [float(v) for v in box[:7]]
    local = (xyz - np.array([x, y, z])) @ yaw_matrix(yaw)   # R^T applied to row vectors
    return ((np.abs(local[:, 0]) <= l / 2 + margin) & (np.abs(local[:, 1]) <= w / 2 + margin)
            & (local[:, 2] >= -margin) & (local[:, 2] <= h + margin))


def project(K: np.ndarray, lidar2cam: np.ndarray, xyz, min_depth: Optional[float] = None):
    """Platform points (N, 3) -> pixel coordinates (N, 2) in the pinhole image and camera
    depth (N,). With ``min_depth`` the depth used for the division is clamped to it."""
    cam = transform_points(lidar2cam, np.asarray(xyz, np.float64).reshape(-1, 3))
    depth = cam[:, 2]
    d = depth if min_depth is None else np.maximum(depth, min_depth)
    uv = (cam[:, :2] / d[:, None]) @ K[:2, :2].T + K[:2, 2]
    return uv, depth


def box_to_2d(box, K, lidar2cam, width: int, height: int, min_depth: float) -> List[float]:
    """2D box ``[x1, y1, x2, y2]`` of the 8 projected corners of ``box`` (7,), clipped to
    the ``width`` x ``height`` image; corners nearer than ``min_depth`` are clamped to it."""
    uv, _ = project(K, lidar2cam, box_corners(box), min_depth)
    x1, y1 = np.clip(uv.min(0), 0, [width, height])
    x2, y2 = np.clip(uv.max(0), 0, [width, height])
    return [float(x1), float(y1), float(x2), float(y2)]


def radar_rcs(points, radar_constant_db: float, min_range: float) -> np.ndarray:
    """(N,) RCS in dBsm of radar-frame rows (N, 6) ``x, y, z, v_r, snr, noise`` by the radar
    equation ``rcs = snr - C + 40 log10(range)``, range = norm of the point (radar frame)."""
    pts = np.asarray(points, np.float64).reshape(-1, 6)
    rng = np.maximum(np.linalg.norm(pts[:, :3], axis=1), min_range)
    return pts[:, 4] - radar_constant_db + 40.0 * np.log10(rng)


def radar_to_platform(points, radar2platform, dt: float, radar_constant_db: float,
                      min_range: float) -> np.ndarray:
    """Radar-frame rows (N, 6) ``x, y, z, v_r, snr, noise`` -> float32 (N, 6)
    ``x, y, z, rcs, v_r, dt`` in the platform frame."""
    pts = np.asarray(points, np.float64).reshape(-1, 6)
    out = np.empty((len(pts), NUM_PTS_FEATS), np.float32)
    out[:, :3] = transform_points(radar2platform, pts[:, :3])
    out[:, 3] = radar_rcs(pts, radar_constant_db, min_range)
    out[:, 4] = pts[:, 3]
    out[:, 5] = dt
    return out


# ============================================================================ key frames
def key_grid(cam_stamps: np.ndarray, key_hz: float, fps: float, tol_frames: float):
    """Key-frame candidates: the UTC grid of period ``1/key_hz`` over the camera span.
    Returns ``grid_ns`` (K,) int64 and ``cam_idx`` (K,) int: the nearest camera frame within
    ``tol_frames`` frame periods, -1 where none (or where an earlier grid point took it)."""
    cam_stamps = np.asarray(cam_stamps, np.int64)
    if len(cam_stamps) == 0:
        return np.zeros(0, np.int64), np.zeros(0, int)
    period = int(round(NS / key_hz))
    first = -(-int(cam_stamps[0]) // period) * period
    grid = np.arange(first, int(cam_stamps[-1]) + 1, period, dtype=np.int64)
    j = np.searchsorted(cam_stamps, grid)
    lo = np.clip(j - 1, 0, len(cam_stamps) - 1)
    hi = np.clip(j, 0, len(cam_stamps) - 1)
    near = np.where(np.abs(cam_stamps[lo] - grid) <= np.abs(cam_stamps[hi] - grid), lo, hi)
    tol_ns = tol_frames * NS / fps
    idx = np.where(np.abs(cam_stamps[near] - grid) <= tol_ns, near, -1)
    taken = set()
    for k, i in enumerate(idx):
        if i >= 0:
            if i in taken:
                idx[k] = -1
            taken.add(int(i))
    return grid, idx


def select_history(cam_stamps: np.ndarray, idx: int, num: int, stride: int, fps: float,
                   tolerance: float):
    """Indices (num,) of the previous camera frames (newest first) at ``stride`` frames, or
    ``(None, message, bad_stamp)`` when one is missing or a gap exceeds
    ``(stride + tolerance) / fps`` s: ``tolerance`` is in frame periods (< 1), so one
    dropped frame is caught at any stride. Returns ``(indices, None, None)`` on success."""
    out = [idx - stride * (k + 1) for k in range(num)]
    if out and out[-1] < 0:
        avail = idx // stride
        return None, (f'only {avail} previous frame(s) at stride {stride} before the key '
                      f'frame, need {num}'), int(cam_stamps[idx])
    max_gap = (stride + tolerance) / fps
    prev = idx
    for i in out:
        gap = (int(cam_stamps[prev]) - int(cam_stamps[i])) / NS
        if gap > max_gap:
            return None, (f'gap of {gap:.4f} s before camera frame {int(cam_stamps[prev])} '
                          f'exceeds {max_gap:.4f} s (stride {stride} + {tolerance} frames at '
                          f'{fps} fps): a history frame is missing'), int(cam_stamps[prev])
        prev = i
    return out, None, None


def select_radar(radar_stamps: np.ndarray, key_ns: int, num: int, tolerance_s: float,
                 max_age_s: float):
    """Indices (num,) of the latest radar sweeps stamped <= key + ``tolerance_s``, newest
    first, all at most ``max_age_s`` old; else ``(None, message)``."""
    end = np.searchsorted(radar_stamps, key_ns + int(round(tolerance_s * NS)), side='right')
    if end < num:
        return None, f'only {int(end)} radar sweep(s) up to the key time, need {num}'
    idx = list(range(end - 1, end - 1 - num, -1))
    age = (key_ns - int(radar_stamps[idx[-1]])) / NS
    if age > max_age_s:
        return None, (f'oldest of the {num} latest sweeps ({int(radar_stamps[idx[-1]])}) is '
                      f'{age:.3f} s old, more than {max_age_s} s: sweeps missing')
    return idx, None


# ============================================================================ splits
def assign_blocks(n_blocks: int, ratios: Dict[str, float], seed: int, name: str) -> List[str]:
    """Split name for each of ``n_blocks`` contiguous blocks of one recording. Each split of
    positive ratio gets at least one block when ``n_blocks`` allows it (largest remainder
    otherwise); the order is a permutation seeded by ``seed`` and the recording name."""
    names = [s for s in SPLITS if ratios.get(s, 0) > 0]
    if n_blocks <= 0 or not names:
        return []
    r = np.array([float(ratios[s]) for s in names])
    r = r / r.sum()
    rng = np.random.default_rng([int(seed), zlib.crc32(name.encode())])
    if n_blocks >= len(names):
        counts = np.ones(len(names), int)
        for _ in range(n_blocks - len(names)):        # greedy largest deficit
            counts[np.argmax(r * n_blocks - counts)] += 1
        labels = [s for s, c in zip(names, counts) for _ in range(c)]
    else:
        labels = list(rng.choice(names, size=n_blocks, p=r))
    return [str(s) for s in rng.permutation(labels)]


# ============================================================================ per recording
@dataclass
class Skip:
    """One skipped candidate: ``reason`` (see ``REASONS``), the ``path`` and ``field`` at
    fault and a ``message``."""
    token: str
    reason: str
    path: str
    field: str
    message: str

    def as_dict(self):
        return dict(token=self.token, reason=self.reason, path=self.path, field=self.field,
                    message=self.message)


def _mat(m) -> list:
    return np.asarray(m, np.float64).tolist()


class RecordingConverter:
    """Convert one recording. ``run()`` returns ``(samples_by_split, stats)``; ``samples``
    are sample dicts without ``sample_idx`` (assigned over the whole dataset)."""

    def __init__(self, path, out_dir, cfg, strict: bool = False, progress=None,
                 extra_tag: str = 'uav'):
        self.path = Path(path)
        self.out_dir = Path(out_dir)
        self.points_dir = RADAR_POINTS_DIR.format(tag=extra_tag)
        self.cfg = cfg
        self.strict = strict
        self.strict_reasons = set(cfg.strict_reasons)
        self.progress = progress
        self.stats = dict(recording=self.path.name, scene=None, lighting=None,
                          drone_model=None, camera_frames=0, radar_sweeps=0, log_rows=0,
                          valid_log_rows=0, key_candidates=0, kept=0,
                          skipped={r: 0 for r in REASONS}, kept_per_split={s: 0 for s in SPLITS},
                          blocks={s: 0 for s in SPLITS}, log_issues={}, warnings=[],
                          examples={}, error=None, clock=None)
        self._radar_cache: 'OrderedDict[int, np.ndarray]' = OrderedDict()
        self._image_ok: Dict[int, Optional[RecordingError]] = {}
        self.loaded: Optional[bool] = None   # None: load() not tried yet

    # ---------------------------------------------------------------- loading
    def load(self) -> bool:
        """Read meta, calib, log and listings. False (and ``stats['error']``) on a bad
        recording; raises with ``strict``."""
        try:
            rec = Recording(self.path)
            try:
                self.drone = get_drone(rec.meta.drone_model)
            except ValueError as e:
                raise RecordingError(rec.root / Recording.META, 'drone_model', str(e)) from None
            self.log = read_flight_log(rec.flight_log_path)
            self.cam = rec.camera_stamps()
            self.radar = rec.radar_stamps()
            from .geo import PlatformFrame
            c = rec.calib
            self.frame = PlatformFrame(c.origin_lat, c.origin_lon, c.origin_alt)
        except RecordingError as e:
            if self.strict and RECORDING_REASON in self.strict_reasons:
                raise
            self.stats['error'] = str(e)
            self.stats['error_path'] = e.path
            self.stats['error_field'] = e.field
            self.loaded = False
            return False
        self.rec = rec
        m = rec.meta
        self.stats.update(scene=m.scene, lighting=m.lighting, drone_model=m.drone_model,
                          camera_frames=int(len(self.cam)), radar_sweeps=int(len(self.radar)))
        dropped = sum(v for k, v in self.log.issues.items() if k not in KEPT_ROW_ISSUES)
        self.stats['log_rows'] = int(len(self.log) + dropped)
        self.stats['valid_log_rows'] = int((self.log.gps_level >= self.cfg.min_gps_level).sum())
        self.stats['log_issues'] = {k: int(v) for k, v in self.log.issues.items()}
        self.stats['warnings'].extend(f'{rec.flight_log_path}: {w}' for w in self.log.warnings)
        self.grid, self.key_idx = key_grid(self.cam, self.cfg.key_hz, m.camera_fps,
                                           self.cfg.key_tolerance_frames)
        self.stats['key_candidates'] = int(len(self.grid))
        self.loaded = True
        return True

    # ---------------------------------------------------------------- helpers
    def _skip(self, token, reason, path, field, message, error: RecordingError = None):
        """Count a skipped candidate (or raise under ``strict``: ``error`` itself if given,
        else a RecordingError naming ``path``, ``field`` and the sample ``token``)."""
        if self.strict and reason in self.strict_reasons:
            if error is not None:
                raise error
            raise RecordingError(path, field, f'{reason}: {message}', token)
        self.stats['skipped'][reason] += 1
        ex = self.stats['examples'].setdefault(reason, [])
        if len(ex) < self.cfg.max_skip_examples:
            ex.append(Skip(token, reason, str(path), field, message).as_dict())

    def _rel(self, p) -> str:
        return os.path.relpath(os.path.abspath(p), os.path.abspath(self.out_dir))

    def _check_image(self, stamp: int, token: str) -> Optional[RecordingError]:
        """The (cached) check of one frame; the error names the sample ``token`` asking."""
        if stamp not in self._image_ok:
            cam = self.rec.calib.camera
            try:
                check_jpeg(self.rec.camera_path(stamp), token, (cam.width, cam.height))
                self._image_ok[stamp] = None
            except RecordingError as e:
                self._image_ok[stamp] = e
        err = self._image_ok[stamp]
        if err is not None and err.sample != token:   # a history frame of an earlier sample
            err = RecordingError(err.path, err.field, err.message, token)
        return err

    def _read_radar(self, stamp: int, token: str) -> np.ndarray:
        if stamp in self._radar_cache:
            self._radar_cache.move_to_end(stamp)
            return self._radar_cache[stamp]
        pts = read_radar_file(self.rec.radar_path(stamp), token)
        self._radar_cache[stamp] = pts
        if len(self._radar_cache) > self.cfg.radar_cache_size:
            self._radar_cache.popitem(last=False)
        return pts

    def _rel_file(self, sub: str, stamp: int, ext: str) -> str:
        """``<recording relative to out_dir>/<sub>/<stamp><ext>`` (posix separators)."""
        if not hasattr(self, '_rec_rel'):
            self._rec_rel = Path(self._rel(self.rec.root)).as_posix()
        return f'{self._rec_rel}/{sub}/{int(stamp)}{ext}'

    def _camera_info(self, stamp: int) -> dict:
        cam = self.rec.calib.camera
        return {'img_path': self._rel_file(Recording.CAMERA_DIR, stamp, '.jpg'),
                'timestamp': int(stamp) / NS, 'timestamp_ns': int(stamp),
                'height': int(cam.height), 'width': int(cam.width),
                'cam2img': _mat(self.K), 'lidar2cam': _mat(self.lidar2cam),
                'lidar2img': _mat(self.lidar2img),
                'distortion_model': cam.distortion_model,
                'distortion': [float(v) for v in cam.distortion]}

    def _blocks(self):
        """Block length (s; the camera span cut into ``round(span / block_s)`` equal blocks,
        at least ``min_blocks_per_split`` per split of positive ratio so that every recording,
        hence every scene, lighting and drone, reaches every split) and the split of each
        block, in time order."""
        span = (int(self.cam[-1]) - int(self.cam[0])) / NS if len(self.cam) else 0.0
        n_splits = sum(1 for r in self.cfg.split_ratios.values() if r > 0)
        n = max(1, int(round(span / self.cfg.block_s)),
                int(self.cfg.min_blocks_per_split) * n_splits)
        splits = assign_blocks(n, dict(self.cfg.split_ratios), self.cfg.seed, self.path.name)
        for s in splits:
            self.stats['blocks'][s] += 1
        return span / n if span > 0 else float('inf'), splits

    def _clock_offset(self, ref_ns: int, north: np.ndarray, east: np.ndarray) -> float:
        """meta.json's ``clock_offset_s`` when set (it wins); else the estimate of
        :mod:`clock_align` when ``clock_align.enabled``; else (or when that refuses) 0 s
        with a warning. Records ``stats['clock']``: ``source`` (meta | estimated |
        assumed_zero), ``offset_s`` and the estimator's result."""
        meta_path = self.path / Recording.META
        off = self.rec.meta.clock_offset_s
        if off is not None:
            self.stats['clock'] = dict(source='meta', offset_s=float(off))
            return float(off)
        ca = self.cfg.get('clock_align')
        if not ca or not ca.get('enabled', False):
            self.stats['clock'] = dict(source='assumed_zero', offset_s=0.0, status='disabled')
            self.stats['warnings'].append(
                f'{meta_path}: clock_offset_s is null and clock alignment is disabled; '
                f'assuming 0 s (drone log clock = sensor clock)')
            return 0.0
        from .clock_align import align_recording
        res = align_recording(self.rec, self.log, self.frame, self.cfg, north, east, ref_ns,
                              self.radar)
        if res.ok:
            self.stats['clock'] = dict(source='estimated', **res.as_dict())
            self.stats['warnings'].extend(
                f'{meta_path}: clock_offset_s estimated {res.offset_s:+.4f} s with a warning: '
                f'{w}' for w in res.warnings)
            return float(res.offset_s)
        self.stats['clock'] = dict(res.as_dict(), source='assumed_zero', offset_s=0.0)
        self.stats['warnings'].append(
            f'{meta_path}: clock_offset_s is null and clock alignment refused '
            f'({res.status}: {res.reason}); assuming 0 s (drone log clock = sensor clock)')
        return 0.0

    # ---------------------------------------------------------------- main loop
    def run(self):
        samples = {s: [] for s in SPLITS}
        if self.loaded is None:
            self.load()
        if not self.loaded:
            return samples, self.stats
        cfg, meta, calib = self.cfg, self.rec.meta, self.rec.calib
        self.K = calib.camera.K
        self.lidar2cam = np.linalg.inv(calib.cam2platform)
        K4 = np.eye(4)
        K4[:3, :3] = self.K
        self.lidar2img = K4 @ self.lidar2cam
        width, height = calib.camera.width, calib.camera.height
        lwh = self.drone.size_lwh
        if len(self.grid) == 0:
            return samples, self.stats
        ref_ns = reference_ns(self.cam)
        north, east = grid_axes(self.frame, cfg)
        offset = self._clock_offset(ref_ns, north, east)
        track = log_to_track(self.log, self.frame, offset, ref_ns / NS, cfg.min_gps_level,
                             north, east)
        key_ns = np.where(self.key_idx >= 0, self.cam[np.clip(self.key_idx, 0, None)], self.grid)
        valid, pos, vel, yaw, gps = track.interpolate(
            (key_ns - ref_ns) / NS, cfg.max_log_gap_s, cfg.pose_time_eps_s)
        block_len, block_split = self._blocks()
        t_cam0 = int(self.cam[0])

        def block_of(ns):
            b = int(max(int(ns) - t_cam0, 0) / NS // block_len)
            return min(b, len(block_split) - 1)

        log_path = self.rec.flight_log_path
        cam_dir = self.rec.root / Recording.CAMERA_DIR
        radar_dir = self.rec.root / Recording.RADAR_DIR
        radar_pts_dir = self.out_dir / self.points_dir
        radar_pts_dir.mkdir(parents=True, exist_ok=True)
        fps = meta.camera_fps
        max_radar_age = ((cfg.num_radar_sweeps - 1 + cfg.radar_age_tolerance_periods)
                         / meta.radar_hz)

        for k in range(len(self.grid)):
            if self.progress is not None:
                self.progress.update()
            idx = int(self.key_idx[k])
            kns = int(key_ns[k])
            token = f'{self.path.name}_{kns}'
            if idx < 0:
                j = int(np.argmin(np.abs(self.cam - kns)))
                self._skip(token, 'missing_image', cam_dir, 'camera',
                           f'no camera frame within {cfg.key_tolerance_frames} frame period(s) '
                           f'of key grid time {kns} ns (nearest: {int(self.cam[j])}.jpg, '
                           f'{(int(self.cam[j]) - kns) / NS:+.4f} s) or it is already a key')
                continue
            hist, msg, bad = select_history(self.cam, idx, cfg.num_history, cfg.history_stride,
                                            fps, cfg.history_gap_tolerance)
            if hist is None:
                self._skip(token, 'missing_history', self.rec.camera_path(bad), 'img_sweeps', msg)
                continue
            sweeps, msg = select_radar(self.radar, kns, cfg.num_radar_sweeps,
                                       cfg.radar_tolerance_s, max_radar_age)
            if sweeps is None:
                self._skip(token, 'missing_radar', radar_dir, 'radar.sweeps', msg)
                continue
            if not valid[k]:
                t_sensor = kns / NS
                self._skip(token, 'no_valid_pose', log_path, 'gpslevel',
                           f'no log row with GPSLevel >= {cfg.min_gps_level} within '
                           f'{cfg.max_log_gap_s} s on both sides of sensor time '
                           f'{t_sensor:.3f} s (log time {t_sensor + offset:.3f} s, clock offset '
                           f'{offset} s)')
                continue
            start_ns = min(int(self.cam[hist[-1]]), int(self.radar[sweeps[-1]]))
            b0, b1 = block_of(start_ns), block_of(kns)
            spans = {block_split[b] for b in range(b0, b1 + 1)}
            if len(spans) > 1:
                self._skip(token, 'split_guard', self.rec.root, 'split',
                           f'history/radar window from {start_ns} ns reaches blocks of splits '
                           f'{sorted(spans)}')
                continue
            split = block_split[b1]
            centre = pos[k]
            box = [float(centre[0]), float(centre[1]), float(centre[2] - lwh[2] / 2),
                   float(lwh[0]), float(lwh[1]), float(lwh[2]), float(yaw[k])]
            uv, depth = project(self.K, self.lidar2cam, centre[None])
            u, v, d = float(uv[0, 0]), float(uv[0, 1]), float(depth[0])
            inside = d > cfg.min_depth_m and 0 <= u < width and 0 <= v < height
            if cfg.skip_outside_fov and not inside:
                self._skip(token, 'drone_outside_fov', self.rec.root / Recording.CALIB,
                           'cam2platform', f'drone centre projects to ({u:.1f}, {v:.1f}) at '
                           f'depth {d:.2f} m, outside the {width}x{height} image or behind')
                continue
            stamps = [int(self.cam[idx])] + [int(self.cam[i]) for i in hist]
            err = None
            for s in stamps:
                err = self._check_image(s, token)
                if err is not None:
                    break
            if err is not None:
                self._skip(token, 'bad_image', err.path, err.field, str(err), err)
                continue
            stacked, sweep_infos = [], []
            try:
                for i in sweeps:
                    sns = int(self.radar[i])
                    pts = self._read_radar(sns, token)
                    stacked.append(radar_to_platform(pts, calib.radar2platform, (sns - kns) / NS,
                                                     cfg.radar_constant_db,
                                                     cfg.min_radar_range_m))
                    rel = self._rel_file(Recording.RADAR_DIR, sns, '.bin')
                    sweep_infos.append({'data_path': rel, 'timestamp': sns / NS,
                                        'timestamp_ns': int(sns),
                                        'num_points': int(len(pts))})
            except RecordingError as e:
                self._skip(token, 'bad_radar', e.path, e.field, str(e), e)
                continue
            points = np.concatenate(stacked, 0).astype(np.float32)
            points_path = radar_pts_dir / f'{token}.bin'
            points.astype('<f4').tofile(points_path)
            n_in = int(points_in_box(points[:, :3], box, cfg.box_margin_m).sum())
            inst = {'bbox_3d': box, 'bbox_label_3d': 0,
                    'velocity': [float(vel[k, 0]), float(vel[k, 1])],
                    'velocity_z': float(vel[k, 2]),
                    'bbox': box_to_2d(box, self.K, self.lidar2cam, width, height, cfg.min_depth_m),
                    'bbox_label': 0, 'center_2d': [u, v], 'depth': d, 'num_radar_pts': n_in,
                    'drone_model': meta.drone_model, 'range': float(np.linalg.norm(centre)),
                    'gps_level': int(gps[k]), 'bbox_3d_isvalid': True}
            sample = {
                'token': token, 'recording': self.path.name, 'timestamp': kns / NS,
                'timestamp_ns': int(kns),
                'scene': meta.scene, 'lighting': meta.lighting, 'drone_model': meta.drone_model,
                'camera_pitch_deg': float(meta.camera_pitch_deg),
                'clock_offset_s': float(offset),
                'ego2global': _mat(np.eye(4)), 'lidar2ego': _mat(np.eye(4)),
                'images': {CAM: self._camera_info(stamps[0])},
                'img_sweeps': [{CAM: self._camera_info(s)} for s in stamps[1:]],
                'radar': {'points_path': f'{self.points_dir}/{token}.bin',
                          'num_pts_feats': NUM_PTS_FEATS,
                          'radar2lidar': _mat(calib.radar2platform), 'sweeps': sweep_infos},
                'instances': [inst]}
            samples[split].append(sample)
            self.stats['kept'] += 1
            self.stats['kept_per_split'][split] += 1
        return samples, self.stats


# ============================================================================ dataset
def convert(root_path, out_dir, extra_tag: str = 'uav', cfg=None, strict: bool = False,
            verbose: bool = True) -> dict:
    """Convert every recording under ``root_path`` into ``<out_dir>/<extra_tag>_infos_
    {train,val,test}.pkl`` plus ``<extra_tag>_summary.json``; returns the summary dict."""
    import mmengine
    cfg = cfg if cfg is not None else load_config()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t_start, cpu_start = time.perf_counter(), time.process_time()
    paths = list_recordings(root_path)
    # a re-run replaces this tag's radar files: none is left from an earlier conversion
    shutil.rmtree(out_dir / RADAR_POINTS_DIR.format(tag=extra_tag), ignore_errors=True)
    convs = [RecordingConverter(p, out_dir, cfg, strict, extra_tag=extra_tag) for p in paths]
    total = sum(c.stats['key_candidates'] for c in convs if c.load())
    bar = None
    if cfg.show_progress and verbose:
        from mmengine.utils import ProgressBar
        bar = ProgressBar(total)
    by_split = {s: [] for s in SPLITS}
    stats = []
    for c in convs:
        c.progress = bar
        samples, st = c.run()
        stats.append(st)
        for s in SPLITS:
            by_split[s].extend(samples[s])
    if bar is not None:
        print()
    elapsed = time.perf_counter() - t_start
    cpu = time.process_time() - cpu_start
    meta = {'dataset': 'srcf-uav', 'info_version': INFO_VERSION, 'classes': CLASSES,
            'categories': {c: i for i, c in enumerate(CLASSES)},
            'converter_cfg': config_utils.cfg_dict(cfg, DEFAULT_CONFIG),
            'clock_offsets': {st['recording']: st['clock'] for st in stats
                              if st.get('clock') is not None}}
    idx = 0
    files = {}
    for s in SPLITS:
        by_split[s].sort(key=lambda d: (d['recording'], d['timestamp']))
        for d in by_split[s]:
            d['sample_idx'] = idx
            idx += 1
        files[s] = str(out_dir / f'{extra_tag}_infos_{s}.pkl')
        mmengine.dump({'metainfo': meta, 'data_list': by_split[s]}, files[s])
    summary = summarize(stats, by_split, elapsed, cfg)
    summary['cpu_s'] = cpu
    summary['samples_per_cpu_s'] = summary['totals']['kept'] / cpu if cpu > 0 else float('nan')
    summary['files'] = files
    summary_path = out_dir / f'{extra_tag}_summary.json'
    summary['summary_file'] = str(summary_path)
    mmengine.dump(summary, str(summary_path), indent=1)
    if verbose:
        print(format_summary(summary))
    return summary


def summarize(stats: List[dict], by_split: Dict[str, list], elapsed: float, cfg) -> dict:
    """Totals per split, per condition and per reason; the coverage check of the splits."""
    totals = {'key_candidates': 0, 'kept': 0, 'skipped': {r: 0 for r in REASONS},
              RECORDING_REASON: 0}
    issues = defaultdict(int)
    warnings = []
    for st in stats:
        if st['error'] is not None:
            totals[RECORDING_REASON] += 1
            warnings.append(f"{st['recording']}: {RECORDING_REASON}: {st['error']}")
            continue
        totals['key_candidates'] += st['key_candidates']
        totals['kept'] += st['kept']
        for r in REASONS:
            totals['skipped'][r] += st['skipped'][r]
        for k, v in st['log_issues'].items():
            issues[k] += v
        warnings.extend(f"{st['recording']}: {w}" for w in st['warnings'])
    per_split = {}
    conds_all = set()
    for s in SPLITS:
        d = {'samples': len(by_split[s]), 'scene': defaultdict(int), 'lighting': defaultdict(int),
             'drone_model': defaultdict(int)}
        for smp in by_split[s]:
            for key in ('scene', 'lighting', 'drone_model'):
                d[key][smp[key]] += 1
        per_split[s] = {k: (dict(v) if isinstance(v, defaultdict) else v) for k, v in d.items()}
    for st in stats:
        if st['error'] is None:
            conds_all.add((st['scene'], st['lighting'], st['drone_model']))
    coverage = {}
    ratios = dict(cfg.split_ratios)
    for s in SPLITS:
        if ratios.get(s, 0) <= 0:
            continue
        have = {(d['scene'], d['lighting'], d['drone_model']) for d in by_split[s]}
        missing = sorted(conds_all - have)
        coverage[s] = [list(m) for m in missing]
        for m in missing:
            warnings.append(f'split {s} has no sample of (scene, lighting, drone) = {m}')
    clock = {'meta': 0, 'estimated': 0, 'assumed_zero': 0, 'refused': {}, 'warnings': {}}
    for st in stats:
        c = st.get('clock')
        if st['error'] is not None or c is None:
            continue
        clock[c['source']] += 1
        if c['source'] == 'assumed_zero':
            clock['refused'][c['status']] = clock['refused'].get(c['status'], 0) + 1
        elif c['source'] == 'estimated':
            for w in c.get('warnings', []):
                reason = w.split(':', 1)[0]          # warnings start with their reason
                clock['warnings'][reason] = clock['warnings'].get(reason, 0) + 1
    totals['clock_offset'] = clock
    n_cand = totals['key_candidates']
    return {'recordings': stats, 'totals': totals, 'per_split': per_split,
            'missing_conditions': coverage, 'log_issues': dict(issues), 'warnings': warnings,
            'elapsed_s': elapsed,
            'candidates_per_s': n_cand / elapsed if elapsed > 0 else float('nan'),
            'samples_per_s': totals['kept'] / elapsed if elapsed > 0 else float('nan')}


_ABBR = {'missing_image': 'no_img', 'missing_history': 'no_hist', 'missing_radar': 'no_rad',
         'no_valid_pose': 'no_pose', 'split_guard': 'guard', 'drone_outside_fov': 'out_fov',
         'bad_image': 'bad_img', 'bad_radar': 'bad_rad'}


def format_summary(summary: dict) -> str:
    """The end-of-run table as text."""
    cols = ['cam', 'radar', 'log', 'valid', 'cand', 'kept'] + [_ABBR[r] for r in REASONS]
    name_w = max([len('recording')] + [len(s['recording']) for s in summary['recordings']])
    lines = ['', 'Conversion summary (skip columns: ' +
             ', '.join(f'{_ABBR[r]}={r}' for r in REASONS) + ')']
    head = f"{'recording':<{name_w}} " + ' '.join(f'{c:>7}' for c in cols)
    lines += [head, '-' * len(head)]
    for st in summary['recordings']:
        if st['error'] is not None:
            lines.append(f"{st['recording']:<{name_w}} {RECORDING_REASON}: {st['error']}")
            continue
        vals = [st['camera_frames'], st['radar_sweeps'], st['log_rows'], st['valid_log_rows'],
                st['key_candidates'], st['kept']] + [st['skipped'][r] for r in REASONS]
        lines.append(f"{st['recording']:<{name_w}} " + ' '.join(f'{v:>7}' for v in vals))
    t = summary['totals']
    lines.append('-' * len(head))
    lines.append(f"{'total':<{name_w}} " + ' '.join(f'{"":>7}' for _ in range(4)) + ' ' +
                 ' '.join(f'{v:>7}' for v in [t['key_candidates'], t['kept']] +
                          [t['skipped'][r] for r in REASONS]))
    if t[RECORDING_REASON]:
        lines.append(f'{RECORDING_REASON}: {t[RECORDING_REASON]} recording(s) skipped')
    lines.append('')
    lines.append(f"{'split':<6} {'samples':>8}  scene / lighting / drone")
    for s, d in summary['per_split'].items():
        desc = '; '.join(', '.join(f'{k}={v}' for k, v in sorted(d[key].items()))
                         for key in ('scene', 'lighting', 'drone_model'))
        lines.append(f"{s:<6} {d['samples']:>8}  {desc}")
    for st in summary['recordings']:
        if st.get('log_issues'):
            lines.append(f"log issues {st['recording']}: " + ', '.join(
                f'{k}={v}' for k, v in sorted(st['log_issues'].items())))
    for st in summary['recordings']:
        c = st.get('clock')
        if c is None or c['source'] == 'meta':
            continue
        if c['source'] == 'estimated':
            mt = c['metrics']
            std = c.get('offset_std_s')
            da = mt.get('doppler_agreement')
            lines.append(f"clock {st['recording']}: estimated {c['offset_s']:+.4f} s "
                         f"(+- {'?' if std is None else f'{std:.4f}'} s, confidence "
                         f"{c['confidence']:.2f}, {mt.get('n_associated', 0)}/"
                         f"{mt.get('n_sweeps', 0)} sweeps, Doppler agreement "
                         f"{'n/a' if da is None else f'{da:.2f}'})")
        else:
            lines.append(f"clock {st['recording']}: assumed 0 s ({c['status']})")
    co = summary['totals'].get('clock_offset')
    if co:
        lines.append(f"clock offsets: meta={co['meta']}, estimated={co['estimated']}, "
                     f"assumed_zero={co['assumed_zero']}" + (
                         ' (' + ', '.join(f'{k}={v}' for k, v in sorted(co['refused'].items()))
                         + ')' if co['refused'] else '')
                     + ('; estimates with warnings: ' + ', '.join(
                         f'{k}={v}' for k, v in sorted(co['warnings'].items()))
                        if co.get('warnings') else ''))
    if summary['log_issues']:
        lines.append('log issues total: ' + ', '.join(f'{k}={v}' for k, v in
                                                      sorted(summary['log_issues'].items())))
    for w in summary['warnings']:
        lines.append(f'WARNING: {w}')
    lines.append(f"{t['kept']} samples from {t['key_candidates']} candidates in "
                 f"{summary['elapsed_s']:.2f} s: {summary['samples_per_s']:.1f} samples/s "
                 f"({summary['candidates_per_s']:.1f} candidates/s"
                 + (f", {summary['samples_per_cpu_s']:.1f} samples per CPU-s"
                    if 'samples_per_cpu_s' in summary else '') + ')')
    return '\n'.join(lines)


__all__ = ['REASONS', 'RECORDING_REASON', 'SPLITS', 'NS', 'load_config', 'grid_axes',
           'reference_ns', 'wrap_angle',
           'heading_to_yaw', 'PoseTrack', 'log_to_track', 'box_corners',
           'points_in_box', 'project', 'box_to_2d', 'radar_rcs', 'radar_to_platform',
           'key_grid', 'select_history', 'select_radar', 'assign_blocks', 'RecordingConverter',
           'convert', 'summarize', 'format_summary']
