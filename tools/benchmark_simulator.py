"""Simulator speed: radar sweeps/s, camera render time per frame, key frames/s end to end.

    python tools/benchmark_simulator.py [--config configs/simulator/uav_sim_small.py]
        [--sizes 960x540 1920x1080] [--repeats 25] [--recording-s 4]

A benchmark, not a test: it prints figures. The end-to-end row simulates one recording of
``--recording-s`` seconds with the config (camera, radar, log, files) into a temp folder.
"""
import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from srcf_uav_converters import simulate  # noqa: E402
from srcf_uav_converters.drones import get_drone  # noqa: E402
from srcf_uav_converters.simulator import rig  # noqa: E402
from srcf_uav_converters.simulator.camera import CameraModel  # noqa: E402
from srcf_uav_converters.simulator.radar import RadarModel  # noqa: E402
from srcf_uav_converters.simulator.scene import build_scene  # noqa: E402
from srcf_uav_converters.simulator.state import DroneState  # noqa: E402


def _median_ms(fn, repeats):
    fn()  # warm-up (caches, allocations)
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return 1e3 * float(np.median(ts))


def main(argv=None):
    from mmengine import Config
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--config', default='configs/simulator/uav_sim_small.py')
    p.add_argument('--sizes', nargs='+', default=['960x540', '1920x1080'])
    p.add_argument('--repeats', type=int, default=25)
    p.add_argument('--range-m', type=float, nargs='+', default=[10.0, 35.0])
    p.add_argument('--recording-s', type=float, default=4.0)
    a = p.parse_args(argv)
    cfg = Config.fromfile(a.config)
    rng = np.random.default_rng(0)
    drone = get_drone('m350rtk')

    print('radar (rooftop, M350 moving):')
    scene = build_scene('rooftop', cfg.scenes)
    radar = RadarModel(cfg.radar, rig.radar2platform(cfg.rig), scene, drone)
    st = DroneState(0.0, np.array([3.0, 15.0, 2.0]), np.array([2.0, 3.0, 0.0]), 0.3)
    ms = _median_ms(lambda: radar.sweep(st, rng), a.repeats * 8)
    print(f'  {ms:.3f} ms/sweep = {1e3 / ms:.0f} sweeps/s')

    print('camera render (rooftop, M350 at 8 m/s), median ms per frame:')
    for size in a.sizes:
        w, h = (int(v) for v in size.split('x'))
        cam = rig.camera_calib(cfg.rig, w, h)
        c2p = rig.cam2platform(cfg.rig, 0.0)
        for lighting in ('sunny', 'night'):
            model = CameraModel(cam, c2p, scene, lighting, drone,
                                dict(cfg.camera, fps=float(cfg.camera_fps)))
            row = []
            for r in a.range_m:
                s = DroneState(0.0, np.array([0.0, r, 1.0]), np.array([8.0, 0.0, 0.0]), 0.0)
                row.append(_median_ms(lambda: model.render(lambda t: s, 0.0, rng), a.repeats))
            print(f'  {size:>9s} {lighting:6s} ' + '  '.join(
                f'{r:.0f} m: {m:6.1f}' for r, m in zip(a.range_m, row)))

    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        res = simulate.simulate_recording(
            dict(cfg.to_dict(), duration_s=a.recording_s), tmp, seed=0, index=0)
        wall = time.perf_counter() - t
    keys = res['frames'] * cfg.key_hz / cfg.camera_fps
    print(f'end to end ({a.config}): {res["frames"]} frames, {res["sweeps"]} sweeps in '
          f'{wall:.1f} s = {keys / wall:.1f} key frames/s')


if __name__ == '__main__':
    main()
