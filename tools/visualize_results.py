"""Qualitative results of trained detectors (the paper's Figs. 5 and 6): one PNG per sample
with the key image (GT green, the main method's predictions red, projected) above a BEV
with the radar points, the GT and every method's boxes in distinct colours and a legend.

    python tools/visualize_results.py CONFIG CKPT [--name SRCF-UAV] \
        [--method BEVFormer CONFIG2 CKPT2] [--method RCM CONFIG3 CKPT3 ...] \
        --data-root work_dirs/main_job/data/ --split test --out-dir work_dirs/vis \
        [--num 8 | --sample-idx 3 17 ...] [--lighting night] [--drone mavic3e] \
        [--scene rooftop] [--score-thr 0.3] [--topk 5] [--device cpu] \
        [--color BEVFormer=0,90,255] [--save-panels] [--cfg-options key=value ...]

The positional CONFIG CKPT is the main method (drawn on the image and first in the
legend); every ``--method NAME CONFIG CKPT`` adds one to the BEV only. Each model is built
from its config (``custom_imports`` register the srcf_uav modules), its checkpoint loaded
with ``mmengine.runner.load_checkpoint`` and run with ``model.test_step`` on a batch of one
sample from its own config's ``test_pipeline`` (a dataset per distinct pipeline, so methods
with other input sizes get their own inputs). The dataset is the config's test (else
train) loader dataset with ``pipeline=test_pipeline``, ``test_mode=True`` and
``ann_file=<data-root>/<tag>_infos_<split>.pkl`` (the converter's names; ``--ann-file``
overrides). The image panel is the main method's key frame as the model gets it
(undistorted, resized and cropped by the test pipeline, before normalisation) with the
boxes projected by its post-augmentation ``lidar2img``; GT comes from the info's
``eval_ann_info``.

Samples: ``--sample-idx`` (dataset indices) or all, then restricted by the info's
per-sample metadata (``--lighting``, ``--scene``, ``--drone`` = ``drone_model``,
``--recording``), then the first ``--num``. Colours: GT ``GT_COLOR``, the main method
``PRED_COLOR``, the others ``METHOD_COLORS[1:]`` in order (blue, yellow, indigo: Fig. 6's
BEVFormer, RCM, SparseBEV), ``--color NAME=R,G,B`` overrides (``--color SRCF-UAV=255,0,255``
gives Fig. 6's magenta, then also on the image); BEV range, resolution and
style come from the main config's ``visualizer`` (a ``UAVLocalVisualizer``;
``--bev-range`` / ``--bev-resolution`` zoom in).
Writes ``<out-dir>/<index>_<token>.png`` (``--save-panels``: also ``_img``, ``_bev`` and the
undrawn key frame ``_raw``) and ``<out-dir>/results.json`` (per sample: metadata, file, and
each method's kept boxes and scores).
"""
import argparse
import copy
import json
import os
import os.path as osp
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from mmengine.config import Config, DictAction

#: info metadata fields that select samples: CLI option -> per-sample info key
CONDITIONS = {'lighting': 'lighting', 'scene': 'scene', 'drone': 'drone_model',
              'recording': 'recording'}
RESERVED_NAMES = ('GT', 'pred')   # layer names of draw_uav_sample
DEFAULT_NUM = 8


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('config', help='config of the main method')
    p.add_argument('checkpoint', help='checkpoint (.pth) of the main method')
    p.add_argument('--name', default='SRCF-UAV', help='legend name of the main method')
    p.add_argument('--method', nargs=3, action='append', default=[],
                   metavar=('NAME', 'CONFIG', 'CKPT'),
                   help='another method for the BEV comparison (repeatable)')
    p.add_argument('--data-root', help='folder of the info files (default: the config\'s)')
    p.add_argument('--split', default='test', help='info file <tag>_infos_<split>.pkl')
    p.add_argument('--info-tag', default='uav', help='the converter\'s --extra-tag')
    p.add_argument('--ann-file', help='info file path (overrides --split / --info-tag)')
    p.add_argument('--out-dir', required=True, help='folder for the PNGs')
    p.add_argument('--num', type=int, help=f'at most this many samples (default: every '
                   f'--sample-idx, else {DEFAULT_NUM})')
    p.add_argument('--sample-idx', type=int, nargs='+', help='dataset indices to draw')
    p.add_argument('--spread', action='store_true',
                   help='take --num samples evenly spaced over the matches, not the first')
    for opt, key in CONDITIONS.items():
        p.add_argument(f'--{opt}', nargs='+', help=f'keep samples whose info {key} is one '
                       'of these')
    p.add_argument('--score-thr', type=float, default=0.3, help='min score of a drawn box')
    p.add_argument('--topk', type=int, help='at most this many boxes per method (by score)')
    p.add_argument('--device', default=None, help='cpu / cuda (default: cuda if available)')
    p.add_argument('--color', nargs='+', default=[], metavar='NAME=R,G,B',
                   help='RGB colour of a method (overrides the palette)')
    p.add_argument('--bev-range', type=float, nargs=4, metavar=('X0', 'Y0', 'X1', 'Y1'),
                   help='BEV extent in metres (default: the config\'s visualizer)')
    p.add_argument('--bev-resolution', type=float, help='BEV metres per pixel')
    p.add_argument('--save-panels', action='store_true',
                   help='also write the image, BEV and raw key frame separately')
    p.add_argument('--cfg-options', nargs='+', action=DictAction, default={},
                   help='override entries of every method\'s config, key=value')
    return p.parse_args(argv)


# ---------------------------------------------------------------------------- building
def load_config(path: str, cfg_options: Optional[dict] = None) -> Config:
    """Config with ``cfg_options`` merged and its ``custom_imports`` imported."""
    from mmengine.registry import init_default_scope
    from mmengine.utils import import_modules_from_strings
    cfg = Config.fromfile(path)
    if cfg_options:
        cfg.merge_from_dict(cfg_options)
    if cfg.get('custom_imports'):
        import_modules_from_strings(**cfg.custom_imports)
    init_default_scope(cfg.get('default_scope', 'mmdet3d'))
    return cfg


def dataset_cfg(cfg: Config, data_root: Optional[str], ann_file: str) -> dict:
    """The config's test (else train) dataset with the test pipeline over ``ann_file``
    (absolute, or relative to the data root), in test mode with the eval annotations."""
    loader = cfg.get('test_dataloader') or cfg.train_dataloader
    ds = copy.deepcopy(loader.dataset)
    if data_root is not None:
        ds['data_root'] = osp.join(data_root, '')
    ds.update(ann_file=ann_file, pipeline=copy.deepcopy(cfg.test_pipeline), test_mode=True,
              load_eval_anns=True)
    ds.pop('filter_empty_gt', None)
    return ds


def build_detector(cfg: Config, checkpoint: str, device: str):
    """The config's model with ``checkpoint`` loaded, in eval mode on ``device``."""
    from mmdet3d.registry import MODELS
    from mmengine.runner import load_checkpoint
    model = MODELS.build(cfg.model)
    load_checkpoint(model, checkpoint, map_location='cpu', strict=True)
    return model.to(device).eval()


def build_visualizer(cfg: Config):
    from srcf_uav.visualization import build_uav_visualizer
    return build_uav_visualizer(cfg, f'visualize_results_{os.getpid()}_{id(cfg)}')


def method_colors(names: Sequence[str], overrides: Sequence[str] = ()) -> Dict[str, tuple]:
    """name -> RGB: the first (main) ``PRED_COLOR``, the others ``METHOD_COLORS[1:]``
    cycled; ``overrides`` are ``NAME=R,G,B`` strings."""
    from srcf_uav.visualization.uav_visualizer import METHOD_COLORS, PRED_COLOR
    palette = METHOD_COLORS[1:]
    colors = {n: tuple(PRED_COLOR) if k == 0 else tuple(palette[(k - 1) % len(palette)])
              for k, n in enumerate(names)}
    for item in overrides:
        name, sep, rgb = item.rpartition('=')
        vals = rgb.split(',')
        if not sep or name not in colors or len(vals) != len(PRED_COLOR):
            raise SystemExit(f'--color {item!r}: expected NAME=R,G,B with NAME one of '
                             f'{list(names)}')
        colors[name] = tuple(int(v) for v in vals)
    return colors


# ---------------------------------------------------------------------------- samples
def select_samples(dataset, indices: Optional[Sequence[int]], conditions: Dict[str, list],
                   num: int, spread: bool = False) -> List[int]:
    """Dataset indices: ``indices`` (or all) whose info matches every condition
    (info key -> allowed values), at most ``num``: the first ones, or with ``spread``
    evenly spaced over all matches (so that a split's recordings, scenes and lightings
    all show up)."""
    n = len(dataset)
    candidates = list(indices) if indices else list(range(n))
    bad = [i for i in candidates if not 0 <= i < n]
    if bad:
        raise SystemExit(f'--sample-idx {bad} out of range: the split has {n} samples')
    out = []
    for i in candidates:
        info = dataset.get_data_info(i)
        if all(str(info.get(key)) in map(str, allowed) for key, allowed in conditions.items()):
            out.append(i)
        if len(out) >= num and not spread:
            break
    if spread and len(out) > num:
        out = [out[int(k)] for k in np.linspace(0, len(out) - 1, num).round()]
    return out


def filter_predictions(pred, score_thr: float, topk: Optional[int] = None):
    """``pred_instances_3d`` -> (boxes (K, box_dim) ``LiDARInstance3DBoxes``, scores (K,)):
    score >= ``score_thr``, highest first, at most ``topk``."""
    import torch
    boxes, scores = pred.bboxes_3d, pred.scores_3d.detach().cpu()
    order = torch.argsort(scores, descending=True)
    order = order[scores[order] >= score_thr]
    if topk is not None:
        order = order[:topk]
    return boxes[order.to(boxes.tensor.device)].to('cpu'), scores[order]


def predict(model, item: dict):
    """``test_step`` on a batch of the one pipeline output ``item``: its
    ``pred_instances_3d`` (``bboxes_3d`` (N, 9), ``scores_3d`` (N,), ``labels_3d`` (N,))."""
    import torch
    from mmengine.dataset import pseudo_collate
    with torch.no_grad():
        return model.test_step(pseudo_collate([item]))[0].pred_instances_3d


def key_lidar2img(meta: dict):
    """(4, 4) projection of the key frame from the (V, 4, 4) / (4, 4) ``lidar2img``."""
    m = np.asarray(meta['lidar2img'], np.float64)
    return m[0] if m.ndim == 3 else m


def render_sample(vis, key_img, lidar2img, gt_boxes, radar_points,
                  preds: Dict[str, object], colors: Dict[str, tuple], main: str):
    """The figure of one sample.

    Args:
        vis: ``UAVLocalVisualizer`` (BEV range, resolution, style).
        key_img: (H, W, 3) uint8 RGB key frame or None; lidar2img: (4, 4).
        gt_boxes: (G, 7 / 9) boxes or ``LiDARInstance3DBoxes``, bottom centre.
        radar_points: (N, >=3) platform-frame points (x, y, z, rcs, v_r, ...).
        preds: method name -> (K, 7 / 9) boxes, in legend order; colors: name -> RGB.
        main: the method drawn on the image (with the GT).

    Returns:
        (figure (H + H_b, W, 3): image above the BEV scaled to W, image (H, W, 3) or None,
        BEV (H_bev, W_bev, 3)), uint8 RGB.
    """
    from srcf_uav.visualization import stack_panels
    img, bev = vis.draw_uav_sample(key_img, lidar2img, gt_boxes, None, radar_points,
                                   methods=preds, method_colors=colors, image_methods=[main])
    return stack_panels(img, bev), img, bev


# ---------------------------------------------------------------------------- main
def parse_methods(args) -> List[Tuple[str, str, str]]:
    methods = [(args.name, args.config, args.checkpoint)] + [tuple(m) for m in args.method]
    names = [m[0] for m in methods]
    if len(set(names)) != len(names) or set(names) & set(RESERVED_NAMES):
        raise SystemExit(f'method names must be distinct and not {RESERVED_NAMES}: {names}')
    for _, cfg_path, ckpt in methods:
        for path in (cfg_path, ckpt):
            if not osp.isfile(path):
                raise SystemExit(f'no such file: {path}')
    return methods


def _box_record(boxes, scores) -> dict:
    return dict(bboxes_3d=boxes.tensor.tolist(), scores_3d=scores.tolist())


def main(argv=None) -> List[dict]:
    """Run the tool; returns one record per written sample (index, token, metadata, png,
    and ``preds``: name -> kept ``bboxes_3d`` (K, 9) / ``scores_3d`` (K,) lists)."""
    args = parse_args(argv)
    methods = parse_methods(args)
    import torch

    from srcf_uav.visualization import write_png
    device = args.device or ('cuda' if torch.cuda.is_available() else 'cpu')
    # relative to the data root (mmengine joins them), as the converter writes it
    ann_file = args.ann_file or f'{args.info_tag}_infos_{args.split}.pkl'
    from mmdet3d.registry import DATASETS

    cfgs = [load_config(c, args.cfg_options) for _, c, _ in methods]
    datasets, ds_of = {}, []           # one dataset per distinct dataset config
    for cfg in cfgs:
        ds_cfg = dataset_cfg(cfg, args.data_root, ann_file)
        key = repr(ds_cfg)
        if key not in datasets:
            datasets[key] = DATASETS.build(ds_cfg)
        ds_of.append(datasets[key])
    main_ds = ds_of[0]
    if any(len(d) != len(main_ds) for d in ds_of):
        raise SystemExit('the methods\' datasets differ in length (same info file?)')
    conditions = {CONDITIONS[o]: getattr(args, o) for o in CONDITIONS if getattr(args, o)}
    num = args.num if args.num is not None else (
        len(args.sample_idx) if args.sample_idx else DEFAULT_NUM)
    indices = select_samples(main_ds, args.sample_idx, conditions, num, args.spread)
    if not indices:
        raise SystemExit(f'no sample of {main_ds.ann_file} matches {conditions or "-"} '
                         f'(sample-idx {args.sample_idx or "all"})')
    models = [build_detector(cfg, ckpt, device) for cfg, (_, _, ckpt) in zip(cfgs, methods)]
    names = [m[0] for m in methods]
    colors = method_colors(names, args.color)
    vis = build_visualizer(cfgs[0])
    if args.bev_range is not None:
        vis.bev_range = tuple(args.bev_range)
    if args.bev_resolution is not None:
        vis.bev_resolution = args.bev_resolution
    os.makedirs(args.out_dir, exist_ok=True)

    records = []
    for idx in indices:
        items = {id(d): d[idx] for d in ds_of}
        main_item = items[id(main_ds)]
        info = main_ds.get_data_info(idx)
        key_img = vis.key_image(main_item['inputs'])   # before the model's normalisation
        gt = info['eval_ann_info']['gt_bboxes_3d']
        preds, kept = {}, {}
        for name, model, ds in zip(names, models, ds_of):
            boxes, scores = filter_predictions(predict(model, items[id(ds)]),
                                               args.score_thr, args.topk)
            preds[name], kept[name] = boxes, _box_record(boxes, scores)
        fig, img, bev = render_sample(
            vis, key_img, key_lidar2img(main_item['data_samples'].metainfo), gt,
            main_item['inputs'].get('points'), preds, colors, names[0])
        stem = osp.join(args.out_dir, f'{idx:05d}_{info.get("token", idx)}')
        write_png(f'{stem}.png', fig)
        if args.save_panels:
            for suffix, arr in (('img', img), ('bev', bev), ('raw', key_img)):
                if arr is not None:
                    write_png(f'{stem}_{suffix}.png', arr)
        records.append(dict(
            index=idx, token=info.get('token'), png=f'{stem}.png',
            **{k: info.get(k) for k in CONDITIONS.values()},
            gt_bboxes_3d=gt.tensor.tolist(), preds=kept))
        print(f'{idx:5d} {info.get("token")}: ' + ', '.join(
            f'{n} {len(kept[n]["scores_3d"])}' for n in names) + f' boxes -> {stem}.png')
    with open(osp.join(args.out_dir, 'results.json'), 'w') as f:
        json.dump(dict(methods=[dict(name=n, config=c, checkpoint=k, color=colors[n])
                                for n, c, k in methods],
                       score_thr=args.score_thr, topk=args.topk, samples=records), f, indent=1)
    print(f'wrote {len(records)} figures to {args.out_dir}')
    return records


if __name__ == '__main__':
    main()
