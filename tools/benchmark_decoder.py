"""Forward latency of the SRCF-UAV decoder alone (no backbone / query init), per part.

Random image features for B samples x V images (1 camera x V frames), FPN levels of a
H x W input (strides 8, 16, 32, 64), C = 256; queries inside a camera's view. Times the
whole decoder (median of ``--repeats`` after ``--warmup`` runs, ``torch.inference_mode``)
and, with forward hooks, its parts: positional encoding + scale-adaptive self-attention,
spatial-temporal sampling, adaptive mixing, FFN + branches (the rest: refinement and
glue). Radar self-attention + DVA fusion are off unless ``--radar N`` (N radar points).

    PYTHONPATH=.:projects/SRCF_UAV python tools/benchmark_decoder.py
    PYTHONPATH=.:projects/SRCF_UAV python tools/benchmark_decoder.py --cases 900x6 \
        --groups 4 --points 4 --threads 2
    PYTHONPATH=.:projects/SRCF_UAV python tools/benchmark_decoder.py --cases 600x5 \
        --points 4 --out-points 32 --generator-dims 64 --radar 100   # SRCF-UAV-tiny
"""
import argparse
import math
import statistics
import time
from collections import defaultdict
from typing import Dict, List, Tuple

import numpy as np
import torch

PC_RANGE = [-36.0, 0.0, -2.0, 36.0, 36.0, 16.0]
PARTS = dict(self_attn=('pos_encoder', 'self_attn'), radar=('radar_attn', 'fusion'),
             sampling=('sampling',), mixing=('mixing',),
             ffn_branches=('ffn', 'ffn_norm', 'cls_branch', 'reg_branch'))


def _camera(h, w):
    f = 0.9 * w
    k = np.array([[f, 0, w / 2, 0], [0, f, h / 2, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    l2c = np.array([[1, 0, 0, 0], [0, 0, -1, 1.5], [0, 1, 0, 0], [0, 0, 0, 1]], float)
    return (k @ l2c).astype(np.float32)        # facing north (+y) from 1.5 m height


def build(args, num_layers, device):
    from srcf_uav.models.srcf_uav_decoder import SRCFUAVDecoder
    layer = dict(embed_dims=256, num_classes=1, num_images=args.views, num_heads=8,
                 dropout=0.1, num_groups=args.groups, num_points=args.points,
                 num_levels=len(args.strides), out_points=args.out_points,
                 generator_dims=args.generator_dims,
                 ffn_hidden=512, ffn_drop=0.1)
    if args.radar:
        layer.update(radar_attn=dict(type='RadarSelfAttention', embed_dims=256,
                                     num_heads=8, dropout=0.1, pc_range=PC_RANGE),
                     fusion=dict(type='DVAFusion', embed_dims=256, num_heads=8,
                                 num_points=32, alpha=0.5, beta=0.5, dropout=0.1))
    dec = SRCFUAVDecoder(num_layers=num_layers, pc_range=PC_RANGE, share_weights=True,
                         layer_cfg=layer)
    dec.init_weights()
    return dec.to(device).eval()


def inputs(args, Q, device):
    g = torch.Generator().manual_seed(0)
    B, V, H, W = args.batch, args.views, args.height, args.width
    feats = [torch.randn(B, V, 256, H // s, W // s, generator=g).to(device)
             for s in args.strides]
    l2i = _camera(H, W)
    metas = [dict(lidar2img=np.stack([l2i] * V), img_timestamp=1.7e9 - np.arange(V) / 10.0,
                  pad_shape=(H, W), num_views=V, num_cams=1, num_frames=V,
                  radar_origin=np.zeros(3, np.float32)) for _ in range(B)]
    # centres in the camera's field of view: x in [-y/2, y/2], y in [5, 35], z in [0, 12]
    r = torch.rand(B, Q, 3, generator=g)
    y = 5 + 30 * r[..., 1]
    xyz = torch.stack([(r[..., 0] - 0.5) * y, y, 12 * r[..., 2]], -1)
    pcr = torch.tensor(PC_RANGE)
    qb = torch.cat([(xyz - pcr[:3]) / (pcr[3:] - pcr[:3]),
                    torch.tensor([math.log(0.4), math.log(0.4), math.log(0.15), 0, 1,
                                  0, 0]).expand(B, Q, 7)], -1).to(device)
    qf = torch.randn(B, Q, 256, generator=g).to(device)
    radar = None
    if args.radar:
        from srcf_uav.models.radar_encoder import RadarFeatures
        N = args.radar
        radar = RadarFeatures(
            feats=torch.randn(B, N, 256, generator=g).to(device),
            xyz=(torch.rand(B, N, 3, generator=g) * torch.tensor([40., 35., 12.])
                 - torch.tensor([20., 0., 0.])).to(device),
            vr=torch.randn(B, N, generator=g).to(device),
            conf=torch.randn(B, N, generator=g).to(device),
            mask=torch.ones(B, N, dtype=torch.bool, device=device))
    return qb, qf, feats, metas, radar


def _sync(device):
    if device.type == 'cuda':
        torch.cuda.synchronize()


class PartTimer:
    """Forward pre/post hooks on the layer's sub-modules, summed per part."""

    def __init__(self, dec, device):
        self.device, self.acc, self.start = device, defaultdict(float), {}
        self.handles = []
        for layer in dec.layers:
            for part, names in PARTS.items():
                for n in names:
                    m = getattr(layer, n, None)
                    if m is not None:
                        self.handles.append(m.register_forward_pre_hook(self._pre(part, m)))
                        self.handles.append(m.register_forward_hook(self._post(part, m)))

    def _pre(self, part, m):
        def hook(*_):
            _sync(self.device)
            self.start[id(m)] = time.perf_counter()
        return hook

    def _post(self, part, m):
        def hook(*_):
            _sync(self.device)
            self.acc[part] += time.perf_counter() - self.start.pop(id(m))
        return hook

    def reset(self):
        self.acc = defaultdict(float)


def run_case(args, Q, L, device):
    dec = build(args, L, device)
    qb, qf, feats, metas, radar = inputs(args, Q, device)
    timer = PartTimer(dec, device)
    totals, parts = [], defaultdict(list)
    with torch.inference_mode():
        for i in range(args.warmup + args.repeats):
            timer.reset()
            _sync(device)
            t = time.perf_counter()
            dec(qb, qf, feats, metas, radar=radar)
            _sync(device)
            if i >= args.warmup:
                totals.append(time.perf_counter() - t)
                for k, v in timer.acc.items():
                    parts[k].append(v)
    total, med = median_parts(totals, parts)
    return total, med, totals


def median_parts(totals: List[float], parts: Dict[str, List[float]]
                 ) -> Tuple[float, Dict[str, float]]:
    """Median of the whole-decoder runs and of each part's runs; ``other`` is what the
    parts' medians leave of the total (never below 0)."""
    total = statistics.median(totals)
    med = {k: statistics.median(v) for k, v in parts.items()}
    med['other'] = max(0.0, total - sum(med.values()))
    return total, med


def format_parts(med: Dict[str, float], total: float) -> List[str]:
    """One line per part in PARTS order, then ``other``: ms and % of the total."""
    return [f'    {k:13s} {med[k] * 1e3:8.1f} ms  {100 * med[k] / total:5.1f} %'
            for k in list(PARTS) + ['other'] if k in med]


def main():
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--cases', nargs='+', default=['900x6', '300x5'],
                   help='QxL pairs (queries x layers)')
    p.add_argument('--batch', type=int, default=1)
    p.add_argument('--views', type=int, default=4, help='V = 1 camera x frames')
    p.add_argument('--height', type=int, default=320)
    p.add_argument('--width', type=int, default=832)
    p.add_argument('--strides', type=int, nargs='+', default=[8, 16, 32, 64])
    p.add_argument('--groups', type=int, default=4)
    p.add_argument('--points', type=int, default=8)
    p.add_argument('--out-points', type=int, default=128)
    p.add_argument('--generator-dims', type=int, default=None,
                   help='low-rank mixing generators of rank r (default: full rank)')
    p.add_argument('--radar', type=int, default=0, help='N radar points (0 = image only)')
    p.add_argument('--warmup', type=int, default=2)
    p.add_argument('--repeats', type=int, default=5)
    p.add_argument('--threads', type=int, default=None)
    p.add_argument('--device', default='cpu')
    args = p.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    import srcf_uav.models  # noqa: F401  (registers the modules)
    from srcf_uav.models.adaptive_mixing import AdaptiveMixing

    print(f'device {device} threads {torch.get_num_threads()} torch {torch.__version__}; '
          f'B={args.batch} V={args.views} {args.height}x{args.width} strides '
          f'{args.strides} C=256 G={args.groups} P={args.points} '
          f'Pout={args.out_points} r={args.generator_dims or "full"} '
          f'radar={args.radar or "off"}; median of {args.repeats}')
    mac = AdaptiveMixing.flops_per_query(256, args.views * args.points, args.out_points,
                                         args.groups, args.generator_dims)['total']
    for case in args.cases:
        Q, L = (int(v) for v in case.lower().split('x'))
        total, med, totals = run_case(args, Q, L, device)
        print(f'Q={Q} L={L}: {total * 1e3:.1f} ms  (runs ' +
              ' '.join(f'{t * 1e3:.0f}' for t in totals) + ' ms; mixing '
              f'{mac * Q * L / 1e9:.1f} GMAC)')
        print('\n'.join(format_parts(med, total)))


if __name__ == '__main__':
    main()
