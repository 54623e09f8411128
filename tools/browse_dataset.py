"""Browse an srcf-uav dataset: write PNGs of the key image with the GT boxes and the BEV
with the radar points, as mmdet3d's tools/misc/browse_dataset.py does for its datasets.

    python tools/browse_dataset.py configs/_base_/datasets/uav_radar_camera.py \
        --split train --out-dir work_dirs/browse --num 10 [--aug] \
        [--cfg-options train_dataloader.dataset.data_root=data/uav/]

What is drawn is what the model gets: the images after the pipeline (deterministic
test-mode augmentation unless --aug) and ``lidar2img`` after augmentation. Every split is
read with the training pipeline (which loads the GT) and without empty-GT filtering.
Writes ``<out-dir>/<index>_<token>_img.png`` and ``..._bev.png``.
"""
import argparse
import copy
import os
import os.path as osp
import sys

from mmengine.config import Config, DictAction
from mmengine.registry import init_default_scope

_SPLIT_LOADERS = {'train': 'train_dataloader', 'val': 'val_dataloader',
                  'test': 'test_dataloader'}
_AUG_TYPE = 'UAVImageAug3D'


def parse_args(argv=None):
    p = argparse.ArgumentParser(description='Write PNGs of srcf-uav samples')
    p.add_argument('config', help='config with the dataset (and optionally a visualizer)')
    p.add_argument('--split', choices=sorted(_SPLIT_LOADERS), default='train')
    p.add_argument('--out-dir', required=True, help='folder for the PNGs')
    p.add_argument('--num', type=int, default=10, help='number of samples (from the start)')
    p.add_argument('--start', type=int, default=0, help='first sample index')
    p.add_argument('--data-root', help='data root of the info files (overrides the config)')
    p.add_argument('--aug', action='store_true',
                   help='random training augmentation (default: deterministic)')
    p.add_argument('--cfg-options', nargs='+', action=DictAction, default={},
                   help='override config entries, key=value')
    return p.parse_args(argv)


def build_browse_dataset(cfg: Config, split: str, aug: bool, data_root: str = None):
    """The split's dataset with the training pipeline (GT loaded), no empty-GT filter."""
    from mmdet3d.registry import DATASETS
    ds_cfg = copy.deepcopy(cfg[_SPLIT_LOADERS[split]]['dataset'])
    if data_root is not None:
        ds_cfg['data_root'] = data_root
    pipeline = copy.deepcopy(cfg.train_dataloader.dataset.pipeline)
    for t in pipeline:
        if t['type'] == _AUG_TYPE and not aug:
            t['test_mode'] = True
    ds_cfg.update(pipeline=pipeline, test_mode=False, filter_empty_gt=False)
    return DATASETS.build(ds_cfg)


def build_visualizer(cfg: Config):
    from srcf_uav.visualization import build_uav_visualizer
    return build_uav_visualizer(cfg, f'browse_dataset_{os.getpid()}_{id(cfg)}')


def main(argv=None):
    args = parse_args(argv)
    cfg = Config.fromfile(args.config)
    if args.cfg_options:
        cfg.merge_from_dict(args.cfg_options)
    if cfg.get('custom_imports'):
        from mmengine.utils import import_modules_from_strings
        import_modules_from_strings(**cfg.custom_imports)
    init_default_scope(cfg.get('default_scope', 'mmdet3d'))
    from srcf_uav.visualization import write_png

    dataset = build_browse_dataset(cfg, args.split, args.aug, args.data_root)
    vis = build_visualizer(cfg)
    os.makedirs(args.out_dir, exist_ok=True)
    written = []
    stop = min(len(dataset), args.start + args.num)
    for idx in range(args.start, stop):
        item = dataset[idx]
        sample = item['data_samples']
        meta = sample.metainfo
        lidar2img = meta['lidar2img']
        lidar2img = lidar2img[0] if getattr(lidar2img, 'ndim', 2) == 3 else lidar2img
        img, bev = vis.draw_uav_sample(
            vis.key_image(item['inputs']), lidar2img,
            gt_boxes=sample.gt_instances_3d.get('bboxes_3d'),
            radar_points=item['inputs'].get('points'))
        stem = osp.join(args.out_dir, f'{idx:05d}_{meta.get("token", idx)}')
        for suffix, arr in (('img', img), ('bev', bev)):
            if arr is not None:
                write_png(f'{stem}_{suffix}.png', arr)
                written.append(f'{stem}_{suffix}.png')
    print(f'wrote {len(written)} PNGs for {stop - args.start} samples to {args.out_dir}')
    return written


if __name__ == '__main__':
    sys.exit(0 if main() else 1)   # nothing written (empty split) is a failure
