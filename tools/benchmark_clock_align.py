"""Clock alignment accuracy: simulate recordings with injected, hidden clock offsets and
print the estimator's error and confidence per offset.

    python tools/benchmark_clock_align.py [--config configs/simulator/uav_sim_small.py]
        [--offsets -2 -1 -0.5 0 0.5 1 2] [--seeds 0 1 2] [--duration-s 20]
        [--sim-options k=v ...] [--conv-options k=v ...]

A benchmark, not a test: it prints figures. Each (offset, seed) simulates one recording
(``--num-recordings 1``; the seed picks the flight, scene and drone stay the config's first)
into a temp folder with ``hide_clock_offset=True`` and ``log.clock_offset_s=<offset>``; the
camera is shrunk (``image_size=(96,54)``, ``camera_fps=2``: alignment uses only the radar
and the log). The estimate comes from ``srcf_uav_converters.clock_align`` with the converter
config (``configs/converters/uav_default.py`` + ``--conv-options``).
"""
import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from srcf_uav.recording import Recording, list_recordings  # noqa: E402
from srcf_uav_converters import simulate  # noqa: E402
from srcf_uav_converters.clock_align import estimate_recording_offset  # noqa: E402
from srcf_uav_converters.converter_config import load_config  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FAST_CAMERA = ['image_size=(96,54)', 'camera_fps=2.0']


def main(argv=None):
    from mmengine.config import DictAction
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--config', default=str(ROOT / 'configs/simulator/uav_sim_small.py'))
    p.add_argument('--offsets', type=float, nargs='+', default=[-2, -1, -0.5, 0, 0.5, 1, 2])
    p.add_argument('--seeds', type=int, nargs='+', default=[0, 1, 2])
    p.add_argument('--duration-s', type=float, default=20.0)
    p.add_argument('--sim-options', nargs='*', default=[],
                   help='extra simulator --cfg-options, e.g. "drone_list=[\'m350rtk\']"')
    p.add_argument('--conv-options', nargs='+', action=DictAction, default={},
                   help='converter config overrides (mmengine --cfg-options syntax), e.g. '
                        'clock_align.search_s=3.0')
    args = p.parse_args(argv)
    conv = load_config(options=dict(args.conv_options, show_progress=False))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for off in args.offsets:
            for seed in args.seeds:
                out = Path(tmp) / f'o{off:+.2f}_s{seed}'
                simulate.main(['--config', args.config, '--out-dir', str(out), '--seed',
                               str(seed), '--num-recordings', '1', '--duration-s',
                               str(args.duration_s), '--cfg-options', *FAST_CAMERA,
                               'hide_clock_offset=True', f'log.clock_offset_s={off}',
                               *args.sim_options])
                path = list_recordings(out)[0]
                rec = Recording(path)
                t = time.perf_counter()
                res = estimate_recording_offset(path, conv)
                dt = time.perf_counter() - t
                true = float(rec.meta.extra['true_clock_offset_s'])
                rows.append(dict(offset=true, seed=seed, drone=rec.meta.drone_model,
                                 period=1.0 / rec.meta.radar_hz, res=res, time=dt))
    print()
    head = (f"{'offset_s':>8} {'seed':>4} {'drone':>8} {'status':>18} {'estimate_s':>10} "
            f"{'error_ms':>9} {'std_ms':>7} {'conf':>5} {'peak_r':>6} {'doppler':>7} "
            f"{'assoc':>9} {'motion_s':>8} {'time_s':>6}")
    print(head)
    print('-' * len(head))
    errs = []
    for r in rows:
        res, m = r['res'], r['res'].metrics
        est = f"{res.offset_s:+.4f}" if res.ok else '-'
        err = f"{(res.offset_s - r['offset']) * 1e3:+.1f}" if res.ok else '-'
        std = f"{res.offset_std_s * 1e3:.1f}" if res.ok else '-'
        if res.ok:
            errs.append(abs(res.offset_s - r['offset']))
        da = m.get('doppler_agreement')
        print(f"{r['offset']:>+8.2f} {r['seed']:>4} {r['drone']:>8} {res.status:>18} {est:>10} "
              f"{err:>9} {std:>7} {res.confidence:>5.2f} {m.get('peak_ratio', float('nan')):>6.2f}"
              f" {da if da is None else round(da, 2)!s:>7} "
              f"{m.get('n_associated', 0):>4}/{m.get('n_sweeps', 0):<4} "
              f"{m.get('motion_s', float('nan')):>8.1f} {r['time']:>6.2f}")
    n_ok = len(errs)
    period = rows[0]['period'] if rows else float('nan')
    if errs:
        errs = np.asarray(errs)
        print(f'\n{n_ok}/{len(rows)} aligned; |error| median {np.median(errs) * 1e3:.1f} ms, '
              f'max {errs.max() * 1e3:.1f} ms; within one radar frame ({period * 1e3:.0f} ms): '
              f'{int((errs < period).sum())}/{n_ok}')
    else:
        print(f'\n0/{len(rows)} aligned')
    return rows


if __name__ == '__main__':
    main()
