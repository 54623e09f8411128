"""Which query source (uniform / radar / 2D proposal) gives a checkpoint's top detection, and
how close it and the sources' initial queries come to the drone.

    python tools/query_sources.py CONFIG CHECKPOINT [CHECKPOINT ...] --data-root DIR \
        [--split val] [--num-samples 40] [--threads 1] [--cfg-options K=V ...]

Runs the head of ``RadarImageQueryInit`` models (SRCF-UAV and its ablations) on
``--num-samples`` samples spread evenly over ``uav_infos_<split>.pkl`` (samples without a GT
drone are skipped and counted) and prints per checkpoint:

- the source of the top-scored query of the last layer, per source;
- the fraction of samples whose top query ends within 1 m / 2 m of the GT centre (the
  first GT box), and whose *closest* query of any score ends within 1 m: a detector that
  places a query on the drone but ranks another one first shows a gap between the two;
- the fraction of samples with an initial radar / proposal query within 2 m of the GT
  (the sources' own recall before the decoder) and the mean number of valid slots.

The distances are between box centres (gravity centres) in metres, as the metric's.
"""
import argparse
from typing import Dict, List, Sequence

import numpy as np
from mmengine.config import DictAction

NEAR_M = 1.0              # m: "on the drone" (the metric's 1 m threshold)
INIT_NEAR_M = 2.0         # m: an initial query "near" the drone
SOURCE_NAMES = ('uniform', 'radar', 'proposal', 'filled')   # query_init's SOURCE_* order


def sample_stats(source: np.ndarray, scores: np.ndarray, centres: np.ndarray,
                 init_centres: np.ndarray, gt_centre: np.ndarray) -> dict:
    """One sample. ``source (Q,)`` query sources (``SOURCE_NAMES`` indices), ``scores (Q,)``
    last-layer scores, ``centres`` / ``init_centres (Q, 3)`` final / initial query centres
    (m), ``gt_centre (3,)``."""
    d = np.linalg.norm(centres - gt_centre, axis=1)
    d0 = np.linalg.norm(init_centres - gt_centre, axis=1)
    top = int(np.argmax(scores))
    out = dict(top_source=int(source[top]), top_dist=float(d[top]), best_dist=float(d.min()))
    for i, name in enumerate(SOURCE_NAMES[1:3], start=1):
        mask = source == i
        out[f'{name}_valid'] = int(mask.sum())
        out[f'{name}_init_dist'] = float(d0[mask].min()) if mask.any() else float('inf')
    return out


def summarize(stats: Sequence[dict], skipped: int = 0) -> dict:
    """Fractions and counts over the samples' ``sample_stats``."""
    if not stats:
        raise SystemExit('no sample with a GT drone among the samples read')
    top_src = np.array([s['top_source'] for s in stats])
    top_d = np.array([s['top_dist'] for s in stats])
    best_d = np.array([s['best_dist'] for s in stats])
    res = dict(samples=len(stats), skipped_no_gt=skipped,
               top_source={n: int((top_src == i).sum()) for i, n in enumerate(SOURCE_NAMES)},
               top_within_1m=float((top_d < NEAR_M).mean()),
               top_within_2m=float((top_d < 2 * NEAR_M).mean()),
               any_within_1m=float((best_d < NEAR_M).mean()),
               top_within_1m_by_source={
                   n: float((top_d[top_src == i] < NEAR_M).mean())
                   for i, n in enumerate(SOURCE_NAMES) if (top_src == i).any()})
    for name in SOURCE_NAMES[1:3]:
        init = np.array([s[f'{name}_init_dist'] for s in stats])
        res[f'{name}_init_within_2m'] = float((init < INIT_NEAR_M).mean())
        res[f'{name}_valid_mean'] = float(np.mean([s[f'{name}_valid'] for s in stats]))
    return res


def format_summary(name: str, r: dict) -> str:
    src = ', '.join(f'{k} {v}' for k, v in r['top_source'].items())
    by = ', '.join(f'{k} {v:.2f}' for k, v in r['top_within_1m_by_source'].items())
    return '\n'.join([
        f'{name}: {r["samples"]} samples ({r["skipped_no_gt"]} without a GT drone skipped)',
        f'  top query from: {src}',
        f'  top within 1 m {r["top_within_1m"]:.2f}, 2 m {r["top_within_2m"]:.2f}; '
        f'any query within 1 m {r["any_within_1m"]:.2f}; top within 1 m by source: {by}',
        f'  initial radar query within 2 m {r["radar_init_within_2m"]:.2f} '
        f'({r["radar_valid_mean"]:.1f} valid slots), initial proposal point within 2 m '
        f'{r["proposal_init_within_2m"]:.2f} ({r["proposal_valid_mean"]:.1f} valid)'])


def model_stats(model, batches: List[tuple]) -> dict:
    """``batches``: ``(data, gt_centre (3,) or None)`` with ``data`` the data
    preprocessor's output for one sample; the model in eval mode."""
    import torch
    from srcf_uav.models.box_coding import query_centers
    pc_range = model.pts_bbox_head.query_init.pc_range
    stats, skipped = [], 0
    with torch.no_grad():
        for data, gt in batches:
            if gt is None:
                skipped += 1
                continue
            feats, radar, metas = model.extract_feat(data['inputs'], data['data_samples'])
            out = model.pts_bbox_head(feats, radar, metas)
            stats.append(sample_stats(
                out['init']['query_source'][0].numpy(),
                out['cls_scores'][-1][0].sigmoid().amax(-1).float().numpy(),
                query_centers(out['bbox_preds'][-1], pc_range)[0].float().numpy(),
                query_centers(out['init']['query_bbox'], pc_range)[0].float().numpy(),
                np.asarray(gt, np.float64)))
    return summarize(stats, skipped)


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('config')
    p.add_argument('checkpoints', nargs='+')
    p.add_argument('--data-root', required=True)
    p.add_argument('--split', default='val', help='info file read: uav_infos_<split>.pkl')
    p.add_argument('--num-samples', type=int, default=40)
    p.add_argument('--threads', type=int, default=1)
    p.add_argument('--cfg-options', nargs='+', action=DictAction, default={},
                   help='override config values (as mim train / test), e.g. the model '
                        'options a checkpoint was trained with')
    return p.parse_args(argv)


def main(argv=None) -> Dict[str, dict]:
    args = parse_args(argv)
    import torch
    from mmdet3d.registry import DATASETS, MODELS
    from mmengine.config import Config
    from mmengine.dataset import pseudo_collate
    from mmengine.registry import init_default_scope
    from mmengine.runner import load_checkpoint

    import srcf_uav  # noqa: F401  (registers the modules)
    torch.set_num_threads(args.threads)
    cfg = Config.fromfile(args.config)
    cfg.merge_from_dict(args.cfg_options)
    init_default_scope(cfg.get('default_scope', 'mmdet3d'))
    dcfg = cfg.test_dataloader.dataset
    dcfg.data_root = args.data_root
    dcfg.ann_file = f'uav_infos_{args.split}.pkl'
    ds = DATASETS.build(dcfg)
    step = max(1, len(ds) // max(1, args.num_samples))
    idxs = list(range(0, len(ds), step))[:args.num_samples]
    model = MODELS.build(cfg.model)
    # the data preprocessor has no learnt weights: the batches serve every checkpoint
    batches = []
    for i in idxs:
        boxes = ds.get_ann_info(i)['gt_bboxes_3d']
        gt = boxes.gravity_center[0].numpy() if len(boxes) else None
        batches.append((model.data_preprocessor(pseudo_collate([ds[i]]), False), gt))
    results = {}
    for ck in args.checkpoints:
        load_checkpoint(model, ck, map_location='cpu', logger='silent', strict=True)
        model.eval()
        results[ck] = model_stats(model, batches)
        print(format_summary(ck, results[ck]))
    return results


if __name__ == '__main__':
    main()
