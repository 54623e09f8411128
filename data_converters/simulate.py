"""Simulate radar-camera UAV recordings in the raw layout (docs/data_format.md).

    python data_converters/simulate.py --config configs/simulator/uav_sim_small.py \
        --out-dir data/sim --seed 0 [--split train|val|test] [--num-recordings N] \
        [--duration-s S] [--workers W] [--cfg-options k=v ...]

One recording per (scene, lighting, drone) combination, cycled from the config lists so
every combination appears; the camera pitch alternates. Deterministic by seed: recording
``i`` draws from ``numpy.random.SeedSequence([seed, i])`` (independent streams for the
flight, radar, camera, log and stamps), whatever the number of workers. ``--split`` tags
every recording with its split (meta.json ``extra.split``, name prefix ``<split>_``) and
takes ``num_recordings`` / ``duration_s`` from the config's ``split_sizes[<split>]`` (the
command line's still win), so that train / val / test simulated from separate seeds go whole
to their split in the converter.

Timing (docs/data_format.md "Timing"): each sensor captures on its own regular clock
(radar with a random phase); a ROS driver stamps on arrival, so a stamp is the capture time +
``<sensor>_latency_s`` + Gaussian ``<sensor>_jitter_s``, while the content (drone pose,
rendered image, radar returns) is that of the capture time. Sweeps without a point are not
written unless ``write_empty_sweeps`` (the TI ROS 2 driver publishes no empty cloud).
"""
import argparse
import math
import os
import shutil
import time
from pathlib import Path
from typing import Dict, List

import numpy as np

from srcf_uav.recording import LIGHTINGS, SCENES, Calibration, RecordingMeta, RecordingWriter
from srcf_uav_converters.converter_config import SPLITS
from srcf_uav_converters.drones import get_drone
from srcf_uav_converters.geo import PlatformFrame
from srcf_uav_converters.simulator import rig as rig_mod
from srcf_uav_converters.simulator.flight_log import (make_flight_log, sample_clock_offset,
                                                      write_flight_log)
from srcf_uav_converters.simulator.movers import Movers
from srcf_uav_converters.simulator.radar import LABEL_IDS, LABELS, RadarModel, radar_constant_db
from srcf_uav_converters.simulator.scene import build_scene
from srcf_uav_converters.simulator.trajectory import Flight

SOFTWARE = 'srcf-uav simulator'
_TOP_REQUIRED = ('num_recordings', 'duration_s', 'camera_fps', 'radar_hz', 'key_hz',
                 'image_size', 'jpeg_quality', 'scene_list', 'drone_list', 'pitch_list',
                 'start_epoch_s', 'recording_spacing_s', 'camera_jitter_s', 'radar_jitter_s',
                 'camera_latency_s', 'radar_latency_s', 'write_empty_sweeps',
                 'hide_clock_offset', 'summary_range_bands', 'scenes', 'camera', 'radar',
                 'flight', 'log', 'rig')


def check_config(cfg: dict, source: str):
    missing = [k for k in _TOP_REQUIRED if k not in cfg]
    if missing:
        raise KeyError(f'{source}: missing fields {missing}')
    for name, allowed in (('scene_list', SCENES), ('lighting_list', LIGHTINGS)):
        bad = [v for v in cfg.get(name, allowed) if v not in allowed]
        if bad:
            raise ValueError(f'{source}: field {name}: {bad} not in {allowed}')
    for name in ('camera_fps', 'radar_hz', 'key_hz', 'duration_s'):
        if not cfg[name] > 0:
            raise ValueError(f'{source}: field {name}: must be positive, got {cfg[name]}')
    for name in ('camera_latency_s', 'radar_latency_s', 'camera_jitter_s', 'radar_jitter_s'):
        if not cfg[name] >= 0:
            raise ValueError(f'{source}: field {name}: must be >= 0, got {cfg[name]}')
    split = cfg.get('split')
    if split is not None and split not in SPLITS:
        raise ValueError(f'{source}: field split: {split!r} not in {SPLITS}')


def combination(cfg: dict, index: int) -> Dict:
    """Recording ``index``'s (scene, lighting, drone, pitch): a mixed-radix count over the
    scene, lighting and drone lists (all combinations within the first product), pitch
    alternating so each scene and lighting sees every pitch."""
    scenes = list(cfg['scene_list'])
    lights = list(cfg.get('lighting_list', LIGHTINGS))
    drones = list(cfg['drone_list'])
    pitches = list(cfg['pitch_list'])
    i = index
    scene = scenes[i % len(scenes)]
    i //= len(scenes)
    light = lights[i % len(lights)]
    i //= len(lights)
    drone = drones[i % len(drones)]
    pitch = pitches[(index + index // len(scenes)) % len(pitches)]
    return dict(scene=scene, lighting=light, drone=drone, pitch=float(pitch))


def recording_name(index: int, combo: dict, split=None) -> str:
    return ((f'{split}_' if split else '')
            + f'sim{index:03d}_{combo["scene"]}_{combo["lighting"]}_{combo["drone"]}'
            f'_p{int(round(combo["pitch"])):02d}')


def _stamps(rng, t0: float, duration: float, hz: float, latency: float, jitter: float,
            phase: bool):
    """Capture times and driver stamps, (N,) int64 ns each: captures on a regular ``hz``
    clock over ``[t0, t0 + duration)`` (``phase``: a random start phase within one period),
    stamps = capture + ``latency`` + Gaussian ``jitter`` (never before the capture), strictly
    increasing (jitter << period; a tie is pushed 1 ns later)."""
    n = int(math.floor(duration * hz))
    k = np.arange(n)
    off = rng.uniform(0, 1 / hz) if phase else 0.0
    t0_ns = np.int64(round(t0)) * 1_000_000_000
    capture = t0_ns + np.round((off + k / hz) * 1e9).astype(np.int64)
    delay = np.maximum(latency + jitter * rng.standard_normal(n), 0.0)
    stamp = capture + np.round(delay * 1e9).astype(np.int64)
    order = np.argsort(stamp, kind='stable')
    capture, stamp = capture[order], stamp[order]
    for i in range(1, n):
        if stamp[i] <= stamp[i - 1]:
            stamp[i] = stamp[i - 1] + 1
    return capture, stamp


def simulate_recording(cfg: dict, out_dir, seed: int, index: int) -> dict:
    """Write one recording; returns its summary (name, counts, per-sweep drone points)."""
    from srcf_uav_converters.simulator.camera import CameraModel  # the camera engineer's module
    combo = combination(cfg, index)
    split = cfg.get('split')
    name = recording_name(index, combo, split)
    root = Path(out_dir) / name
    if root.exists():
        shutil.rmtree(root)
    streams = np.random.SeedSequence([int(seed), int(index)]).spawn(6)
    r_flight, r_radar, r_cam, r_log, r_stamp, r_movers = (np.random.default_rng(s)
                                                          for s in streams)

    scene = build_scene(combo['scene'], cfg['scenes'])
    drone = get_drone(combo['drone'], source='config drone_list')
    duration = float(cfg['duration_s'])
    t0 = float(cfg['start_epoch_s'] + index * cfg['recording_spacing_s'])

    fcfg = dict(cfg['flight'], ground_z=scene.ground_z,
                speed_cap_mps=min(cfg['flight']['speed_cap_mps'], drone.max_speed))
    flight = Flight.sample(fcfg, r_flight, duration, t0, camera_pitch_deg=combo['pitch'])
    movers = Movers.sample(cfg.get('movers', dict(enable=False, kinds={})), r_movers, duration,
                           t0, scene)
    offset = sample_clock_offset(cfg['log'], r_log)

    width, height = (int(v) for v in cfg['image_size'])
    calib_cam = rig_mod.camera_calib(cfg['rig'], width, height)
    c2p = rig_mod.cam2platform(cfg['rig'], combo['pitch'])
    r2p = rig_mod.radar2platform(cfg['rig'])
    org = cfg['log']['origin']
    frame = PlatformFrame(org['lat'], org['lon'], org['alt'])
    calib = Calibration(calib_cam, c2p, r2p, org['lat'], org['lon'], org['alt'])

    log, log_info = make_flight_log(flight, drone, frame, cfg['log'], r_log, offset)
    extra = dict(seed=int(seed), index=int(index), true_clock_offset_s=offset,
                 camera_latency_s=float(cfg['camera_latency_s']),
                 radar_latency_s=float(cfg['radar_latency_s']),
                 **({} if split is None else dict(split=split)),
                 radar_constant_db=radar_constant_db(cfg['radar']),
                 flight_time_s=[flight.t_start, flight.t_end], **log_info)
    meta = RecordingMeta(scene=combo['scene'], lighting=combo['lighting'],
                         drone_model=combo['drone'], camera_pitch_deg=combo['pitch'],
                         camera_fps=float(cfg['camera_fps']), radar_hz=float(cfg['radar_hz']),
                         log_hz=float(drone.log_hz),
                         clock_offset_s=None if cfg['hide_clock_offset'] else offset,
                         software={'simulator': SOFTWARE}, extra=extra)
    writer = RecordingWriter(root, meta, calib, jpeg_quality=int(cfg['jpeg_quality']))
    home = frame.to_platform(log.lat, log.lon, log.alt)
    write_flight_log(writer.flight_log_path, log, cfg['log'], home_xyz=home)

    # radar sweeps
    radar = RadarModel(cfg['radar'], r2p, scene, drone)
    # content at the capture time, files named by the driver's stamp
    r_cap, r_ns = _stamps(r_stamp, t0, duration, cfg['radar_hz'], cfg['radar_latency_s'],
                          cfg['radar_jitter_s'], True)
    r_st = flight.states_at(r_cap * 1e-9)
    r_written = np.zeros(len(r_ns), bool)
    counts = np.zeros((len(r_ns), len(LABELS)), np.int32)
    for i, ns in enumerate(r_ns):
        pts, lab = radar.sweep(r_st.state(i), r_radar, return_labels=True,
                               movers=movers.states_at(float(r_cap[i]) * 1e-9))
        if len(pts) or cfg['write_empty_sweeps']:     # the TI driver publishes no empty cloud
            writer.write_radar(int(ns), pts)
            r_written[i] = True
        counts[i] = np.bincount(lab, minlength=len(LABELS))

    # camera frames
    # the exposure cap follows the sensor's rate (camera.sensor_fps); textures vary per
    # recording
    cam = CameraModel(calib_cam, c2p, scene, combo['lighting'], drone,
                      dict(cfg['camera'], fps=float(cfg['camera_fps'])),
                      seed=int(r_cam.integers(np.iinfo(np.int32).max)))
    c_cap, c_ns = _stamps(r_stamp, t0, duration, cfg['camera_fps'], cfg['camera_latency_s'],
                          cfg['camera_jitter_s'], False)
    c_st = flight.states_at(c_cap * 1e-9)
    for ns, cap in zip(c_ns, c_cap):
        writer.write_image(int(ns), cam.render(flight.state_at, float(cap) * 1e-9, r_cam,
                                               movers=movers.states_at(float(cap) * 1e-9)))

    np.savez_compressed(
        root / 'sim_truth.npz',
        t=c_st.t, position=c_st.position, velocity=c_st.velocity, yaw=c_st.yaw,
        pitch=c_st.pitch, roll=c_st.roll, camera_stamp_ns=c_ns, camera_capture_ns=c_cap,
        clock_offset_s=np.float64(offset),
        radar_t=r_st.t, radar_stamp_ns=r_ns, radar_capture_ns=r_cap, radar_written=r_written,
        radar_position=r_st.position,
        radar_velocity=r_st.velocity, radar_yaw=r_st.yaw,
        radar_label_counts=counts, radar_label_names=np.asarray(LABELS))
    drone_pts = counts[:, LABEL_IDS['body']] + counts[:, LABEL_IDS['micro_doppler']]
    rng_r = np.linalg.norm(r_st.position - r2p[:3, 3], axis=1)
    return dict(name=name, drone=combo['drone'], frames=len(c_ns), sweeps=int(r_written.sum()),
                empty_sweeps=int((~r_written).sum()),
                points=int(counts.sum()), drone_points=drone_pts, body_points=counts[
                    :, LABEL_IDS['body']], range=rng_r, movers=movers.kinds)


def _worker(args):
    cfg, out_dir, seed, index = args
    return simulate_recording(cfg, out_dir, seed, index)


def summarize(results: List[dict], cfg: dict, wall: float) -> str:
    bands = list(cfg['summary_range_bands']) + [math.inf]
    frames = sum(r['frames'] for r in results)
    sweeps = sum(r['sweeps'] for r in results)
    key_frames = frames * cfg['key_hz'] / cfg['camera_fps']
    empty = sum(r.get('empty_sweeps', 0) for r in results)
    lines = [f'{len(results)} recordings, {frames} frames, {sweeps} sweeps written '
             f'({empty} empty not written), '
             f'{sum(r["points"] for r in results)} radar points, wall {wall:.1f} s, '
             f'{key_frames / max(wall, 1e-9):.2f} key frames/s',
             'radar points per drone per sweep (body + micro-Doppler; body-only detection '
             'rate) by range band:']
    for drone in sorted({r['drone'] for r in results}):
        rs = [r for r in results if r['drone'] == drone]
        rng_ = np.concatenate([r['range'] for r in rs])
        pts = np.concatenate([r['drone_points'] for r in rs])
        body = np.concatenate([r['body_points'] for r in rs])
        cells = []
        for lo, hi in zip(bands[:-1], bands[1:]):
            m = (rng_ >= lo) & (rng_ < hi)
            label = f'{lo:g}-{hi:g} m' if math.isfinite(hi) else f'{lo:g}+ m'
            if m.any():
                cells.append(f'{label}: {pts[m].mean():.2f} (Pd {np.mean(body[m] > 0):.2f}, '
                             f'n={int(m.sum())})')
            else:
                cells.append(f'{label}: -')
        lines.append(f'  {drone}: ' + ' | '.join(cells))
    return '\n'.join(lines)


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--config', required=True)
    p.add_argument('--out-dir', required=True)
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--split', choices=SPLITS, default=None,
                   help='tag every recording with this split (meta.json extra.split, name '
                        'prefix); simulate each split from its own seed')
    p.add_argument('--num-recordings', type=int, default=None)
    p.add_argument('--duration-s', type=float, default=None)
    p.add_argument('--workers', type=int, default=1)
    from mmengine.config import DictAction
    p.add_argument('--cfg-options', nargs='+', action=DictAction, default=None,
                   help='override config entries, e.g. radar.max_points=200')
    return p.parse_args(argv)


def main(argv=None):
    from mmengine.config import Config
    from mmengine.utils import ProgressBar
    args = parse_args(argv)
    cfg = Config.fromfile(args.config)
    if args.cfg_options:
        cfg.merge_from_dict(args.cfg_options)
    cfg = cfg.to_dict()
    if args.split is not None:
        cfg['split'] = args.split
        # the config's size for this split (split_sizes), under the command line's
        cfg.update((cfg.get('split_sizes') or {}).get(args.split, {}))
    if args.num_recordings is not None:
        cfg['num_recordings'] = args.num_recordings
    if args.duration_s is not None:
        cfg['duration_s'] = args.duration_s
    check_config(cfg, args.config)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    n = int(cfg['num_recordings'])
    jobs = [(cfg, str(out), args.seed, i) for i in range(n)]
    start = time.perf_counter()
    bar = ProgressBar(n)
    results = []
    if args.workers > 1 and n > 1:
        import multiprocessing as mp
        with mp.get_context('spawn' if os.name == 'nt' else 'fork').Pool(args.workers) as pool:
            for res in pool.imap(_worker, jobs):
                results.append(res)
                bar.update()
    else:
        for job in jobs:
            results.append(_worker(job))
            bar.update()
    wall = time.perf_counter() - start
    print()
    print(summarize(results, cfg, wall))
    return results


def cli() -> None:
    """Console-script entry point (``main`` returns its results to Python callers)."""
    main()


if __name__ == '__main__':
    main()
