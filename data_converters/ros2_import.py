"""Import a ROS 2 bag (TI mmWave radar + Azure Kinect) into the raw recording layout.

:func:`import_bag` reads a rosbag2 folder (sqlite3 or mcap storage, through
``rosbags.highlevel.AnyReader``) and writes one recording folder
(``docs/data_format.md``, ``docs/ros2_import.md``):

* radar, images: the messages are decoded by :mod:`~srcf_uav_converters.ros2_messages`
  (``sensor_msgs/msg/PointCloud2`` -> float32 ``(N, 6)`` rows ``(x, y, z, v_r, snr, noise)``
  in the recording's TI radar frame, ``CompressedImage`` JPEG bytes validated and written
  unchanged, ``Image`` decoded and encoded to JPEG);
* ``sensor_msgs/msg/CameraInfo`` -> calib.json's camera block (K, distortion, size);
  extrinsics and origin come from the user's calib JSON, scene/lighting/drone/pitch from the
  user's meta JSON, the flight log CSV is copied in;
* stamps: the header stamp, or the bag's log time when the header stamp is near the epoch
  (each fallback counted).

Nothing is skipped silently: every message of every topic in the bag is written, used
(camera_info after the first: compared with it) or counted under a reason in the summary
(:data:`~srcf_uav_converters.ros2_messages.SKIP_REASONS`; topics the config does not import:
``unused_topic``), so per topic ``messages == written + used + sum(skipped)``; input that
makes the recording unusable raises
:class:`~srcf_uav.recording.RecordingError` naming the bag, the message and the field.

The reverse (a recording -> a bag) is :mod:`~srcf_uav_converters.ros2_export`.
"""
import shutil
import time
from collections import defaultdict
from dataclasses import asdict
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import numpy as np

from srcf_uav.recording import (Calibration, CameraCalib, Recording, RecordingError, RecordingMeta,
                                RecordingWriter, write_json)

from . import config_utils
from .key_frames import NS
from .ros2_messages import (CAMERA_INFO, MSGTYPES, _FieldError, _Skip, _typestore, axes_matrix,
                            camera_calib_from_info, check_jpeg_bytes, header_stamp_ns, image_to_rgb,
                            pointcloud2_fields, radar_rows, vector_fields)

DEFAULT_CONFIG = config_utils.config_path('converters', 'ros2_ti_kinect.py')
IMPORTER = 'srcf-uav ros2_bag'


# ============================================================================ config
def load_config(path=None, options: Optional[dict] = None):
    """The importer config (``configs/converters/ros2_ti_kinect.py`` unless ``path``) with
    ``options`` (``{'key': value}``, dotted keys allowed) merged in."""
    return config_utils.load_config(DEFAULT_CONFIG, path, options)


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
    from .dji_log_reader import read_flight_log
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


__all__ = ['DEFAULT_CONFIG', 'IMPORTER', 'load_config', 'import_bag', 'format_summary',
           'pick_stamp']
