"""Export an SRCF-UAV detector to ONNX and check it against PyTorch in onnxruntime.

    python tools/export_onnx.py CONFIG [--checkpoint CKPT] --data-root DIR [--split test]
        [--out work_dirs/srcf_uav.onnx] [--max-radar 128] [--num-samples 20]
        [--threads 2] [--compile] [--cfg-options k=v ...]

The graph (``srcf_uav.apis.onnx_export``) takes one preprocessed sample of the config's
test pipeline (its V frames, H x W input and radar rows padded to ``--max-radar``) and
returns the last decoder layer's scores and boxes; the coder, score threshold and circle
NMS run on the host (``decode_outputs``). The export traces the first test sample; then
``--num-samples`` samples of the split (the first one included) run through both
onnxruntime and ``model.predict``. Printed: the largest difference of the raw outputs,
the detections matched by count, score and box, and the median latency of each (the
host-side decoding included in both; batch 1, ``--threads``). Without ``--checkpoint``
the weights are random (a latency / parity check only) and every box is kept.
``--compile`` also times ``torch.compile`` of the same tensor-only module (inductor,
static shapes): its first call (the compilation) and its median against eager PyTorch.
"""
import argparse
import os
import os.path as osp
import statistics
import sys
import time

import numpy as np
import torch
from mmengine.config import Config, DictAction

REPO = osp.dirname(osp.dirname(osp.abspath(__file__)))
sys.path.insert(0, REPO)
RADAR_CHANNELS_KEY = 'radar_in_channels'    # the config variable of the radar's D


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('config')
    p.add_argument('--checkpoint')
    p.add_argument('--data-root', required=True)
    p.add_argument('--split', default='test')
    p.add_argument('--out', default=osp.join('work_dirs', 'srcf_uav.onnx'))
    p.add_argument('--max-radar', type=int, default=128, help='radar rows of the graph')
    p.add_argument('--num-samples', type=int, default=20)
    p.add_argument('--threads', type=int, default=2)
    p.add_argument('--compile', action='store_true',
                   help='also time torch.compile of the module against eager')
    p.add_argument('--cfg-options', nargs='+', action=DictAction)
    return p.parse_args(argv)


def build(args):
    from mmengine.registry import init_default_scope
    from mmengine.runner import load_checkpoint
    from mmengine.utils import import_modules_from_strings
    cfg = Config.fromfile(args.config)
    if args.cfg_options:
        cfg.merge_from_dict(args.cfg_options)
    import_modules_from_strings(**cfg.custom_imports)
    init_default_scope(cfg.get('default_scope', 'mmdet3d'))
    from mmdet3d.registry import DATASETS, MODELS
    ds_cfg = dict(cfg.test_dataloader.dataset, data_root=osp.join(args.data_root, ''),
                  ann_file=f'uav_infos_{args.split}.pkl', test_mode=True,
                  pipeline=cfg.test_pipeline)
    dataset = DATASETS.build(ds_cfg)
    # PyTorch's reference predict encodes every frame, as the graph does: consecutive test
    # samples share history frames, which the frame cache would serve (and flatter its time)
    cfg.model.frame_cache_size = 0
    model = MODELS.build(cfg.model)
    if args.checkpoint:
        load_checkpoint(model, args.checkpoint, map_location='cpu')
    else:
        model.init_weights()
        model.pts_bbox_head.bbox_coder.score_threshold = 0.0   # random weights: keep all
    return cfg, dataset, model.eval()


def compare(ours, ref) -> dict:
    """Detections of onnxruntime against PyTorch's: counts, largest score / box gaps."""
    n_ours, n_ref = len(ours.scores_3d), len(ref.scores_3d)
    out = dict(count_equal=n_ours == n_ref, score_gap=0.0, box_gap=0.0)
    if n_ours == n_ref and n_ref:
        out['score_gap'] = float((ours.scores_3d - ref.scores_3d).abs().max())
        out['box_gap'] = float((ours.bboxes_3d.tensor - ref.bboxes_3d.tensor).abs().max())
    return out


def main(argv=None):
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    import onnxruntime as ort
    from mmengine.dataset import pseudo_collate

    from srcf_uav.apis.onnx_export import (SRCFUAVExportModule, decode_outputs,
                                           export_inputs, export_onnx, run_onnxruntime)
    cfg, dataset, model = build(args)
    channels = int(getattr(model.radar_encoder, 'in_channels', None)
                   or cfg.get(RADAR_CHANNELS_KEY))
    n = min(args.num_samples, len(dataset))
    samples, feeds = [], []          # (preprocessed data, metas), the graph's inputs
    with torch.no_grad():
        for i in range(n):
            data = model.data_preprocessor(pseudo_collate([dataset[i]]), False)
            metas = model._build_metas(data['data_samples'], data['inputs']['imgs'])
            feed, static = export_inputs(data['inputs'], metas[0], args.max_radar, channels)
            samples.append((data, metas))
            feeds.append(feed)
    module = SRCFUAVExportModule(model, static)      # the split's samples share the layout
    os.makedirs(osp.dirname(osp.abspath(args.out)), exist_ok=True)
    t0 = time.perf_counter()
    export_onnx(module, feeds[0], args.out)
    print(f'exported {args.out} in {time.perf_counter() - t0:.1f} s '
          f'({osp.getsize(args.out) / 2 ** 20:.1f} MB)')
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = args.threads
    sess = ort.InferenceSession(args.out, opts, providers=['CPUExecutionProvider'])
    raw_gap, checks, t_ort, t_pt = 0.0, [], [], []
    with torch.no_grad():
        for (data, metas), inputs in zip(samples, feeds):
            t = time.perf_counter()
            outs = run_onnxruntime(args.out, inputs, session=sess)
            ours = decode_outputs(model, outs, metas)[0]
            t_ort.append(time.perf_counter() - t)
            t = time.perf_counter()
            ref = model.predict(data['inputs'], data['data_samples'])[0].pred_instances_3d
            t_pt.append(time.perf_counter() - t)
            want = module(*inputs)
            raw_gap = max(raw_gap, *(float(np.abs(a - b.numpy()).max())
                                     for a, b in zip(outs, want)))
            checks.append(compare(ours, ref))
    same = sum(c['count_equal'] for c in checks)
    print(f'{n} samples of {args.split}: raw outputs max |onnxruntime - PyTorch| '
          f'{raw_gap:.2e}; detections: same count in {same}/{n}, max score gap '
          f'{max(c["score_gap"] for c in checks):.2e}, max box gap '
          f'{max(c["box_gap"] for c in checks):.2e}')
    ms_ort, ms_pt = (1e3 * statistics.median(ts) for ts in (t_ort, t_pt))
    print(f'latency (median, {args.threads} threads, decoding included): onnxruntime '
          f'{ms_ort:.1f} ms, PyTorch predict {ms_pt:.1f} ms (ratio {ms_ort / ms_pt:.2f})')
    result = dict(raw_gap=raw_gap, checks=checks, ms_ort=ms_ort, ms_pt=ms_pt)
    if args.compile:
        result.update(time_compile(module, feeds))
    return result


def time_compile(module, feeds) -> dict:
    """Median latency of ``torch.compile(module)`` and of eager ``module`` on the graph
    inputs ``feeds``, the compiling first call apart, and the largest output difference."""
    compiled = torch.compile(module, dynamic=False)
    with torch.no_grad():
        t = time.perf_counter()
        compiled(*feeds[0])
        first_s = time.perf_counter() - t
        times = {}
        for name, f in (('eager', module), ('compiled', compiled)):
            ts = []
            for feed in feeds:
                t = time.perf_counter()
                out = f(*feed)
                ts.append(time.perf_counter() - t)
            times[name] = (1e3 * statistics.median(ts), out)
    eager_out, compiled_out = times['eager'][1], times['compiled'][1]
    gap = max(float((a - b).abs().max()) for a, b in zip(eager_out, compiled_out))
    ms_eager, ms_comp = times['eager'][0], times['compiled'][0]
    print(f'torch.compile: first call (compiling) {first_s:.0f} s; median eager '
          f'{ms_eager:.1f} ms, compiled {ms_comp:.1f} ms (ratio {ms_comp / ms_eager:.2f}); '
          f'max output gap {gap:.2e}')
    return dict(compile_first_s=first_s, ms_eager=ms_eager, ms_compiled=ms_comp,
                compile_gap=gap)


if __name__ == '__main__':
    main()
