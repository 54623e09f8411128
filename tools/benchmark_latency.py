"""Forward latency of one or more detector configs, in the layout of the paper's Table III.

    python tools/benchmark_latency.py CONFIG [CONFIG ...] [--num-samples 500] [--warmup 10]
        [--device cpu|cuda] [--threads 2] [--data-root DIR] [--split test]
        [--precision fp32 [bf16 fp16]] [--cfg-options KEY=VALUE ...]

Batch 1, forward only (``model._forward``: backbone, radar encoder, head up to the
per-layer outputs; no data loading, no post-processing, no NMS-free decoding), after
``--warmup`` iterations, over ``--num-samples`` timed iterations (the paper: 500), with
``torch.cuda.synchronize`` around each one on CUDA. The inputs are real samples through
the config's test pipeline, loaded into memory once: from ``--data-root`` (info files of
``create_data.py``) or, without one, from a small recording simulated and converted on the
fly. Each config runs in its own process so that its peak memory (max RSS on CPU,
``max_memory_allocated`` on CUDA) is its own. Per-module times come from forward hooks on
the detector's parts and the decoder's sub-modules, summed per forward. ``--precision``
times each config once per precision in the same process (same inputs): ``fp32``, or the
forward under ``torch.autocast(device, dtype)`` with ``bf16`` / ``fp16`` (fp16 autocast is
for CUDA); the ratio line compares the first two configs at each precision, and each row
also gives its forward over its own backbone + neck. ``--cfg-options`` overrides every
config as ``mim test`` does (e.g. the decoder's settings before a change).
"""
import argparse
import json
import multiprocessing as mp
import os
import os.path as osp
import queue
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from typing import Dict, List

from mmengine.config import DictAction

REPO = osp.dirname(osp.dirname(osp.abspath(__file__)))
sys.path.insert(0, REPO)

# detector attribute -> row name; decoder sub-modules are matched by class name
TOP_PARTS = (('img_backbone', 'backbone'), ('img_neck', 'neck'),
             ('radar_encoder', 'radar encoder'))
HEAD_PARTS = ('RadarImageQueryInit', 'ScaleAdaptiveSelfAttention', 'RadarSelfAttention',
              'SpatialTemporalSampling', 'DVAFusion', 'RadarCrossAttentionFusion',
              'RARFusion', 'AdaptiveMixing',
              # the baselines' own parts (BEVFormer, RCM-Fusion, CenterFusion, RaCFormer)
              'BEVFormerEncoder', 'BEVFormerDecoder', 'RCMFusionEncoder',
              'InstanceLevelFusion', 'FrustumRadarAssociation', 'PolarQueryInit',
              'LSSViewTransform', 'RayBEVSampling', 'RaySpatialTemporalSampling')
ENCODER_PARTS = ('backbone', 'neck')     # the image encoder's rows, for the forward ratio
PRECISIONS = ('fp32', 'bf16', 'fp16')
AUTOCAST_DTYPES = dict(bf16='bfloat16', fp16='float16')     # torch dtype names


def make_data_root(tmp: str) -> str:
    """Simulate and convert one short recording (the data path users run)."""
    py = sys.executable
    rec = osp.join(tmp, 'recordings')
    subprocess.run([py, osp.join(REPO, 'data_converters/simulate.py'), '--config',
                    osp.join(REPO, 'configs/simulator/uav_sim_small.py'), '--out-dir', rec,
                    '--num-recordings', '1', '--duration-s', '4', "--cfg-options",
                    "drone_list=['m350rtk']"], check=True, stdout=subprocess.DEVNULL)
    subprocess.run([py, osp.join(REPO, 'data_converters/create_data.py'), 'uav',
                    '--root-path', rec, '--out-dir', tmp, '--extra-tag', 'uav',
                    '--cfg-options', 'show_progress=False',
                    "split_ratios={'train':0.0,'val':0.0,'test':1.0}"],
                   check=True, stdout=subprocess.DEVNULL)
    return tmp


def _sync(device):
    import torch
    if device == 'cuda':
        torch.cuda.synchronize()


def _hook_timers(model, device):
    """Forward hooks adding each part's wall time (s) into a dict, per call."""
    times = defaultdict(float)
    handles = []

    def attach(module, name):
        def pre(_m, _i):
            _sync(device)
            _m._bench_t0 = time.perf_counter()

        def post(_m, _i, _o):
            _sync(device)
            times[name] += time.perf_counter() - _m._bench_t0
        handles.append(module.register_forward_pre_hook(pre))
        handles.append(module.register_forward_hook(post))

    for attr, name in TOP_PARTS:
        if getattr(model, attr, None) is not None:
            attach(getattr(model, attr), name)
    for mod in model.modules():
        cls = type(mod).__name__
        if cls in HEAD_PARTS:
            attach(mod, cls)
    return times, handles


def run_one(config: str, args, out_q):
    import torch
    from mmengine.config import Config
    from mmengine.registry import init_default_scope
    from mmengine.utils import import_modules_from_strings
    torch.set_num_threads(args.threads)
    cfg = Config.fromfile(config)
    if args.cfg_options:
        cfg.merge_from_dict(args.cfg_options)
    if cfg.get('custom_imports'):
        import_modules_from_strings(**cfg.custom_imports)
    init_default_scope(cfg.get('default_scope', 'mmdet3d'))
    from mmdet3d.registry import DATASETS, MODELS
    from mmengine.dataset import pseudo_collate

    # the config's test pipeline on the requested split (the train loader's dataset
    # settings for a config without a test loader)
    loader = cfg.get('test_dataloader') or cfg.train_dataloader
    ds_cfg = dict(loader.dataset, data_root=args.data_root, test_mode=True,
                  ann_file=f'uav_infos_{args.split}.pkl', pipeline=cfg.test_pipeline)
    ds_cfg.pop('filter_empty_gt', None)
    dataset = DATASETS.build(ds_cfg)
    if len(dataset) == 0:
        raise SystemExit(f'{args.data_root}: split {args.split} has no samples')
    if 'frame_cache_size' in cfg.model:
        # Table III times the whole forward: consecutive test samples share history
        # frames, which the frame cache would not encode again
        cfg.model.frame_cache_size = 0
    model = MODELS.build(cfg.model).to(args.device)
    model.eval()
    n_in = min(len(dataset), args.num_inputs)
    batches = []
    with torch.no_grad():
        for i in range(n_in):
            data = model.data_preprocessor(pseudo_collate([dataset[i]]), False)
            batches.append(data)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    imgs = batches[0]['inputs']['imgs']
    meta = batches[0]['data_samples'][0].metainfo
    name = osp.splitext(osp.basename(config))[0]
    for precision in args.precision:
        if args.device == 'cuda':
            torch.cuda.reset_peak_memory_stats()
        handles = []
        try:
            with torch.no_grad(), precision_context(precision, args.device):
                for i in range(args.warmup):
                    b = batches[i % n_in]
                    model._forward(b['inputs'], b['data_samples'])
                times, handles = _hook_timers(model, args.device)
                lat = []
                for i in range(args.num_samples):
                    b = batches[i % n_in]
                    _sync(args.device)
                    t = time.perf_counter()
                    model._forward(b['inputs'], b['data_samples'])
                    _sync(args.device)
                    lat.append(time.perf_counter() - t)
        except Exception as e:      # one failing precision must not lose the other rows
            out_q.put(dict(config=config, name=name, precision=precision,
                           error=f'{type(e).__name__}: {e}'))
            continue
        finally:
            for h in handles:
                h.remove()
        if args.device == 'cuda':
            peak = torch.cuda.max_memory_allocated() / 2 ** 20
            peak_kind = 'CUDA max_memory_allocated, per precision'
        else:   # max RSS only grows: after the first precision it is the process's peak
            peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            peak_kind = 'max RSS of the process so far'
        out_q.put(dict(
            config=config, name=name, precision=precision,
            frames=int(meta.get('num_frames', imgs.shape[1])), input=list(imgs.shape),
            **summarize_latency(lat, times),
            peak_mb=peak, peak_kind=peak_kind, rss_before_timing_mb=rss0 / 1024,
            params_m=sum(p.numel() for p in model.parameters()) / 1e6))
    out_q.put(None)         # this config is done


def precision_context(precision: str, device: str):
    """``fp32``: no autocast; ``bf16`` / ``fp16``: ``torch.autocast`` on ``device``."""
    import contextlib

    import torch
    if precision == 'fp32':
        return contextlib.nullcontext()
    return torch.autocast(device, dtype=getattr(torch, AUTOCAST_DTYPES[precision]))


def summarize_latency(lat_s: List[float], parts_total_s: Dict[str, float]) -> dict:
    """Per-forward figures from the timed forwards ``lat_s`` (seconds each) and the
    per-module times summed over them: mean and median (ms), per-module ms per forward."""
    n = len(lat_s)
    return dict(mean_ms=1e3 * sum(lat_s) / n, median_ms=1e3 * statistics.median(lat_s),
                parts_ms={k: 1e3 * v / n for k, v in parts_total_s.items()})


def _label(r: dict) -> str:
    """A row's name, with its precision where it is not fp32."""
    p = r.get('precision', 'fp32')
    return r['name'] if p == 'fp32' else f'{r["name"]} [{p}]'


def format_table_iii(results: List[dict], header: str) -> str:
    """Table III layout (one row per config and precision), the first / second config's
    mean ratio at each precision, and each row's per-module breakdown as a share of its
    mean forward."""
    lines = [header,
             f'{"Methods":48s} {"Image Frames":>12s} {"Latency (ms)":>13s} {"median":>8s} '
             f'{"peak MB":>8s} {"params M":>9s}']
    for r in results:
        if 'error' in r:
            lines.append(f'{_label(r):48s} FAILED: {r["error"]}')
            continue
        lines.append(f'{_label(r):48s} {r["frames"]:12d} {r["mean_ms"]:13.1f} '
                     f'{r["median_ms"]:8.1f} {r["peak_mb"]:8.0f} {r["params_m"]:9.1f}')
    results = [r for r in results if 'error' not in r]
    if not results:
        return '\n'.join(lines)
    names = list(dict.fromkeys(r['name'] for r in results))
    if len(names) >= 2:
        for p in dict.fromkeys(r.get('precision', 'fp32') for r in results):
            a, b = (next((r for r in results if r['name'] == n
                          and r.get('precision', 'fp32') == p), None) for n in names[:2])
            if a is not None and b is not None:
                lines.append(f'ratio {_label(a)} / {_label(b)}: '
                             f'{a["mean_ms"] / b["mean_ms"]:.2f}')
    for r in results:
        encode = sum(r['parts_ms'].get(k, 0.0) for k in ENCODER_PARTS)
        if encode > 0:
            lines.append(f'forward / (backbone + neck) {_label(r)}: '
                         f'{r["mean_ms"] / encode:.2f}')
    lines.append(f'(peak memory: {results[0]["peak_kind"]})')
    for r in results:
        lines.append(f'\n{_label(r)}: per-module (ms per forward, % of the forward)')
        for k, v in sorted(r['parts_ms'].items(), key=lambda kv: -kv[1]):
            lines.append(f'  {k:32s} {v:9.2f}  {100 * v / r["mean_ms"]:5.1f} %')
    return '\n'.join(lines)


def main():
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('configs', nargs='+')
    p.add_argument('--num-samples', type=int, default=500, help='timed forwards')
    p.add_argument('--warmup', type=int, default=10)
    p.add_argument('--num-inputs', type=int, default=8, help='distinct samples cycled')
    p.add_argument('--device', default='cpu', choices=['cpu', 'cuda'])
    p.add_argument('--threads', type=int, default=os.cpu_count())
    p.add_argument('--data-root', help='converted data (default: simulate a small one)')
    p.add_argument('--split', default='test')
    p.add_argument('--json', help='also write the results here')
    p.add_argument('--precision', nargs='+', default=['fp32'], choices=list(PRECISIONS),
                   help='each config is timed at each (bf16 / fp16: autocast)')
    p.add_argument('--cfg-options', nargs='+', action=DictAction,
                   help='override settings of every config (mmengine DictAction)')
    args = p.parse_args()
    tmp = None
    if args.data_root is None:
        tmp = tempfile.TemporaryDirectory()
        args.data_root = make_data_root(tmp.name)
        args.split = 'test'
    args.data_root = osp.join(args.data_root, '')
    ctx = mp.get_context('spawn')
    results = []
    for c in args.configs:
        q = ctx.Queue()
        proc = ctx.Process(target=run_one, args=(c, args, q))
        proc.start()
        while True:             # one result per precision, then None
            try:
                res = q.get(timeout=5)
            except queue.Empty:
                if not proc.is_alive():   # died without its results: say so, go on
                    results.append(dict(
                        config=c, name=osp.splitext(osp.basename(c))[0], precision='all',
                        error=f'benchmark process exited with code {proc.exitcode} (see '
                              'its traceback above)'))
                    break
                continue
            if res is None:
                break
            results.append(res)
        proc.join()

    print(format_table_iii(results, f'\nPer-sample forward latency (batch 1, {args.device}, '
                                    f'{args.threads} threads, {args.num_samples} samples after '
                                    f'{args.warmup} warm-up; '
                                    f'{", ".join(args.precision)})'))
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(results, f, indent=2)
    if tmp is not None:
        tmp.cleanup()
    failed = [_label(r) for r in results if 'error' in r]
    if failed:
        raise SystemExit(f'benchmark_latency: {len(failed)} row(s) failed: {", ".join(failed)}')


if __name__ == '__main__':
    main()
