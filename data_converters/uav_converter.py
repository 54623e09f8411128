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
4. put the sample in its split: ``split_mode='recording'`` (default) sends the whole
   recording to one split (its meta.json ``extra.split`` tag, else dealt per condition by
   :func:`assign_recordings`); ``'block'`` assigns contiguous time blocks to train/val/test
   and drops samples whose data window comes within ``split_guard_s / 2`` of a block of
   another split (``split_guard``).

Every key-frame candidate is either kept or counted under exactly one skip reason
(``REASONS``), with examples naming the file and field at fault in the summary.

This module runs the steps per recording and writes the info files; the parts live in their
own modules: the config and its names (:mod:`~srcf_uav_converters.converter_config`), the
pose track (:mod:`~srcf_uav_converters.pose_track`), key-frame timing
(:mod:`~srcf_uav_converters.key_frames`), box, projection and radar-point geometry
(:mod:`~srcf_uav_converters.sample_geometry`), clock alignment
(:mod:`~srcf_uav_converters.clock_align`) and the summary
(:mod:`~srcf_uav_converters.conversion_summary`).

Paths in the info files are relative to ``out_dir`` (the dataset's ``data_root``):
recordings stored under ``<out_dir>/recordings/<name>`` give ``recordings/<name>/camera/...``
as the contract shows; recordings elsewhere are referenced with ``os.path.relpath`` (e.g.
``../sim/<name>/camera/...``), which the dataset resolves against ``data_root`` the same way.
The stacked radar files are written to ``<out_dir>/radar_points/<token>.bin``.
"""
import os
import shutil
import time
import zlib
from collections import OrderedDict, defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from srcf_uav.recording import (Recording, RecordingError, check_jpeg, list_recordings,
                                read_radar_file)

from . import config_utils
from .clock_align import align_recording
from .conversion_summary import format_summary, summarize
from .converter_config import (DEFAULT_CONFIG, REASONS, RECORDING_REASON, SPLIT_MODES, SPLITS,
                               load_config)
from .dji_log_layouts import KEPT_ROW_ISSUES
from .dji_log_reader import read_flight_log
from .drones import get_drone
from .key_frames import NS, key_grid, missing_sweeps, reference_ns, select_history, select_radar
from .pose_track import grid_axes, log_to_track
from .sample_geometry import NUM_PTS_FEATS, box_to_2d, points_in_box, project, radar_to_platform

CLASSES = ('uav',)
CAM = 'CAM_FRONT'
INFO_VERSION = '1.0'
RADAR_POINTS_DIR = '{tag}_radar_points'   # per-sample stacked radar files under out_dir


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


def assign_recordings(recordings: Sequence[Tuple[str, tuple, Optional[str]]],
                      ratios: Dict[str, float], seed: int,
                      use_tags: bool = True) -> Dict[str, Tuple[str, str]]:
    """Split of whole recordings: ``recordings`` is ``(name, condition, tag)`` with the
    condition ``(scene, lighting, drone)`` and the meta.json ``extra.split`` tag (None: none).
    A tagged recording goes to its tag (source ``'tag'``, when ``use_tags``); the others are
    dealt per condition with :func:`assign_blocks` (source ``'dealt'``: each split of
    positive ratio gets one recording of a condition before any gets a second, the order
    seeded by ``seed`` and the condition). Returns ``{name: (split, source)}``."""
    out = {}
    groups = defaultdict(list)
    for name, cond, tag in recordings:
        if use_tags and tag is not None:
            out[name] = (str(tag), 'tag')
        else:
            groups[tuple(cond)].append(name)
    for cond in sorted(groups, key=str):
        names = sorted(groups[cond])
        labels = assign_blocks(len(names), ratios, seed, '/'.join(str(c) for c in cond))
        for name, split in zip(names, labels):
            out[name] = (split, 'dealt')
    return out


# ============================================================================ per recording
# clock_align.on_failure: what a refused clock-offset estimate leads to
CLOCK_ON_FAILURE = ('assume_zero', 'skip_recording', 'drone_median')
_UNRESOLVED = object()     # RecordingConverter's clock offset before resolve_clock()


def clock_on_failure(cfg) -> str:
    """The converter config's ``clock_align.on_failure`` (checked)."""
    on_failure = (cfg.get('clock_align') or {}).get('on_failure', 'assume_zero')
    if on_failure not in CLOCK_ON_FAILURE:
        raise ValueError(f'converter config clock_align.on_failure: {on_failure!r} not in '
                         f'{CLOCK_ON_FAILURE}')
    return on_failure


def drone_medians(convs: Sequence['RecordingConverter'], min_estimates: int,
                  max_spread_s: float) -> Dict[str, Tuple[Optional[float], str]]:
    """Per ``drone_model``: the median of the accepted clock-offset estimates of ``convs``
    and how it was formed, or None and why not (fewer than ``min_estimates`` estimates, or
    their median absolute deviation above ``max_spread_s``: not one clock)."""
    est: Dict[str, List[float]] = {}
    for c in convs:
        clock = c.stats.get('clock') or {}
        if clock.get('source') == 'estimated':
            est.setdefault(c.stats['drone_model'], []).append(float(clock['offset_s']))
    out = {}
    for drone, offs in est.items():
        med = float(np.median(offs))
        mad = float(np.median(np.abs(np.asarray(offs) - med)))
        if len(offs) < min_estimates:
            out[drone] = (None, f'{len(offs)} accepted estimate(s) of {drone} < {min_estimates}')
        elif mad > max_spread_s:
            out[drone] = (None, f'the {len(offs)} estimates of {drone} spread {mad:.4f} s '
                                f'(median absolute deviation) > {max_spread_s} s')
        else:
            out[drone] = (med, f'median of {len(offs)} accepted estimates of {drone}, '
                               f'median absolute deviation {mad:.4f} s')
    return out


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
                          blocks={s: 0 for s in SPLITS}, split=None, split_source=None,
                          split_tag=None, radar_missing_sweeps=0, log_issues={}, warnings=[],
                          examples={}, error=None, clock=None)
        self.split: Optional[str] = None   # recording mode: set by convert() (else dealt alone)
        self._radar_cache: 'OrderedDict[int, np.ndarray]' = OrderedDict()
        self._image_ok: Dict[int, Optional[RecordingError]] = {}
        self.loaded: Optional[bool] = None   # None: load() not tried yet
        self._resolved_offset = _UNRESOLVED  # resolve_clock()
        self._refused_reason: Optional[str] = None

    def _bad_recording(self, err: RecordingError) -> None:
        """Count the whole recording as ``bad_recording`` with ``err`` (or raise it under
        ``strict``)."""
        if self.strict and RECORDING_REASON in self.strict_reasons:
            raise err
        self.stats['error'] = str(err)
        self.stats['error_path'] = err.path
        self.stats['error_field'] = err.field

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
            self.log = read_flight_log(rec.flight_log_path, strict=self.strict)
            self.cam = rec.camera_stamps()
            self.radar = rec.radar_stamps()
            from .geo import PlatformFrame
            c = rec.calib
            self.frame = PlatformFrame(c.origin_lat, c.origin_lon, c.origin_alt)
        except RecordingError as e:
            self._bad_recording(e)
            self.loaded = False
            return False
        self.rec = rec
        m = rec.meta
        self.stats.update(scene=m.scene, lighting=m.lighting, drone_model=m.drone_model,
                          camera_frames=int(len(self.cam)), radar_sweeps=int(len(self.radar)))
        tag = (m.extra or {}).get('split')
        if tag is not None and tag not in SPLITS:
            self.stats['warnings'].append(
                f'{rec.root / Recording.META}: extra.split {tag!r} is not one of {SPLITS}; '
                f'ignored (the recording is dealt like an untagged one)')
            tag = None
        self.stats['split_tag'] = tag
        n_miss = missing_sweeps(self.radar, m.radar_hz, self.cfg.radar_gap_periods)
        self.stats['radar_missing_sweeps'] = n_miss
        if n_miss:
            self.stats['warnings'].append(
                f'{rec.root / Recording.RADAR_DIR}: {n_miss} radar sweep(s) missing at '
                f'{m.radar_hz} Hz (stamp gaps > {self.cfg.radar_gap_periods} periods: empty '
                f'clouds not published or messages dropped)')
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

    def _recording_split(self) -> str:
        """Recording mode: the split given by convert(), else this recording dealt alone."""
        if self.split is None:
            st = self.stats
            cond = (st['scene'], st['lighting'], st['drone_model'])
            self.split, src = assign_recordings(
                [(self.path.name, cond, st['split_tag'])], dict(self.cfg.split_ratios),
                self.cfg.seed, self.cfg.use_split_tags)[self.path.name]
            st['split_source'] = src
        self.stats['split'] = self.split
        return self.split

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

    def _clock_offset(self, ref_ns: int, north: np.ndarray, east: np.ndarray
                      ) -> Optional[float]:
        """meta.json's ``clock_offset_s`` when set (it wins); else the estimate of
        :mod:`clock_align` when ``clock_align.enabled``; else (or when that refuses) 0 s
        with a warning, or None (the recording skipped, counted as ``bad_recording``) when
        ``clock_align.on_failure='skip_recording'``, or the same drone's median
        (:meth:`apply_drone_median`, set before :meth:`run`) when
        ``on_failure='drone_median'``. Records ``stats['clock']``: ``source``
        (meta | estimated | drone_median | assumed_zero | refused), ``offset_s`` and the
        estimator's result."""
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
        res = align_recording(self.rec, self.log, self.frame, self.cfg, north, east, ref_ns,
                              self.radar)
        if res.ok:
            self.stats['clock'] = dict(source='estimated', **res.as_dict())
            self.stats['warnings'].extend(
                f'{meta_path}: clock_offset_s estimated {res.offset_s:+.4f} s with a warning: '
                f'{w}' for w in res.warnings)
            return float(res.offset_s)
        refused = (f'clock_offset_s is null and clock alignment refused ({res.status}: '
                   f'{res.reason})')
        on_failure = clock_on_failure(self.cfg)
        if on_failure == 'drone_median':
            # decided by convert() over all recordings (apply_drone_median)
            self.stats['clock'] = dict(res.as_dict(), source='refused', offset_s=None)
            self._refused_reason = refused
            return None
        if on_failure == 'skip_recording':
            # a counted bad recording rather than labels shifted by the unknown offset
            self.stats['clock'] = dict(res.as_dict(), source='refused', offset_s=None)
            err = RecordingError(meta_path, 'clock_offset_s', f'{refused}; recording skipped '
                                                              '(clock_align.on_failure)')
            self._bad_recording(err)
            return None
        self.stats['clock'] = dict(res.as_dict(), source='assumed_zero', offset_s=0.0)
        self.stats['warnings'].append(
            f'{meta_path}: {refused}; assuming 0 s (drone log clock = sensor clock)')
        return 0.0

    def resolve_clock(self) -> Optional[float]:
        """The clock offset (s) of a loaded recording (:meth:`_clock_offset`), computed once;
        None while it is refused (or the recording has no key candidates)."""
        if self._resolved_offset is _UNRESOLVED and self.loaded and len(self.grid):
            self._resolved_offset = self._clock_offset(
                reference_ns(self.cam), *grid_axes(self.frame, self.cfg))
        return None if self._resolved_offset is _UNRESOLVED else self._resolved_offset

    def apply_drone_median(self, median: Optional[float], why: str) -> None:
        """``on_failure='drone_median'`` for a refused recording: take ``median`` (the
        median of the accepted estimates of the same drone, from :func:`convert`), or skip
        the recording (counted as ``bad_recording``) when it is None; ``why`` says how the
        median was formed or why there is none."""
        meta_path = self.path / Recording.META
        if median is None:
            self._bad_recording(RecordingError(
                meta_path, 'clock_offset_s', f'{self._refused_reason}; no drone median: {why}; '
                                             'recording skipped (clock_align.on_failure)'))
            return
        self.stats['clock'] = dict(self.stats['clock'], source='drone_median',
                                   offset_s=float(median))
        self.stats['warnings'].append(f'{meta_path}: {self._refused_reason}; took the drone '
                                      f'median {median:+.4f} s ({why})')
        self._resolved_offset = float(median)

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
        offset = self.resolve_clock()
        if offset is None:                 # refused and skipped: counted as bad_recording
            if self.stats['error'] is None:  # refused, drone median never applied
                self.apply_drone_median(None, 'convert() did not apply one')
            return samples, self.stats
        track = log_to_track(self.log, self.frame, offset, ref_ns / NS, cfg.min_gps_level,
                             north, east)
        key_ns = np.where(self.key_idx >= 0, self.cam[np.clip(self.key_idx, 0, None)], self.grid)
        # capture times = stamps - the drivers' latencies (the pose and dt are those of capture)
        lat = dict(cfg.get('sensor_latency_s') or {})
        lat_cam = int(round(float(lat.get('camera', 0.0)) * NS))
        lat_rad = int(round(float(lat.get('radar', 0.0)) * NS))
        radar_cap = self.radar - lat_rad
        valid, pos, vel, yaw, gps = track.interpolate(
            (key_ns - lat_cam - ref_ns) / NS, cfg.max_log_gap_s, cfg.pose_time_eps_s)
        mode = cfg.split_mode
        if mode not in SPLIT_MODES:
            raise ValueError(f'converter config split_mode: {mode!r} not in {SPLIT_MODES}')
        if mode == 'recording':
            rec_split = self._recording_split()
        else:
            block_len, block_split = self._blocks()
        guard_ns = int(round(cfg.split_guard_s * NS / 2))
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
            sweeps, msg = select_radar(radar_cap, kns - lat_cam, cfg.num_radar_sweeps,
                                       cfg.radar_tolerance_s, max_radar_age)
            if sweeps is None:
                self._skip(token, 'missing_radar', radar_dir, 'radar.sweeps', msg)
                continue
            if not valid[k]:
                t_sensor = (kns - lat_cam) / NS
                self._skip(token, 'no_valid_pose', log_path, 'gpslevel',
                           f'no log row with GPSLevel >= {cfg.min_gps_level} within '
                           f'{cfg.max_log_gap_s} s on both sides of sensor time '
                           f'{t_sensor:.3f} s (log time {t_sensor + offset:.3f} s, clock offset '
                           f'{offset} s)')
                continue
            start_ns = min(int(self.cam[hist[-1]]), int(self.radar[sweeps[-1]]))
            end_ns = max(kns, int(self.radar[sweeps[0]]))
            if mode == 'recording':
                split = rec_split
            else:
                b0, b1 = block_of(start_ns - guard_ns), block_of(end_ns + guard_ns)
                spans = {block_split[b] for b in range(b0, b1 + 1)}
                if len(spans) > 1:
                    self._skip(token, 'split_guard', self.rec.root, 'split',
                               f'history/radar window {start_ns}..{end_ns} ns within '
                               f'{cfg.split_guard_s / 2} s of blocks of splits {sorted(spans)}')
                    continue
                split = block_split[block_of(kns)]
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
            n_gap = missing_sweeps(self.radar[sweeps[::-1]], meta.radar_hz,
                                   cfg.radar_gap_periods)
            stacked, sweep_infos = [], []
            try:
                for i in sweeps:
                    sns = int(self.radar[i])
                    pts = self._read_radar(sns, token)
                    dt = ((sns - lat_rad) - (kns - lat_cam)) / NS      # capture times
                    stacked.append(radar_to_platform(pts, calib.radar2platform, dt,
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
                          'radar2lidar': _mat(calib.radar2platform), 'sweeps': sweep_infos,
                          'missing_sweeps': int(n_gap)},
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
    if cfg.split_mode == 'recording':
        ok = [c for c in convs if c.loaded]
        assigned = assign_recordings(
            [(c.path.name, (c.stats['scene'], c.stats['lighting'], c.stats['drone_model']),
              c.stats['split_tag']) for c in ok],
            dict(cfg.split_ratios), cfg.seed, cfg.use_split_tags)
        for c in ok:
            c.split, c.stats['split_source'] = assigned[c.path.name]
    ca = cfg.get('clock_align') or {}
    if ca.get('enabled', False) and clock_on_failure(cfg) == 'drone_median':
        ok = [c for c in convs if c.loaded]
        for c in ok:
            c.resolve_clock()
        medians = drone_medians(ok, int(ca.get('median_min_estimates', 3)),
                                float(ca.get('median_max_spread_s', 0.02)))
        for c in ok:
            if (c.stats.get('clock') or {}).get('source') == 'refused' and \
                    c.stats['error'] is None:
                drone = c.stats['drone_model']
                c.apply_drone_median(*medians.get(
                    drone, (None, f'no accepted estimate of {drone}')))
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


__all__ = ['CLASSES', 'CAM', 'INFO_VERSION', 'RADAR_POINTS_DIR', 'CLOCK_ON_FAILURE',
           'clock_on_failure', 'assign_blocks', 'assign_recordings', 'drone_medians', 'Skip',
           'RecordingConverter', 'convert']
