"""Statistics of a converted UAV dataset: radar points per drone per sweep and the drone's
pixel size, by range band and drone model (and lighting), from the info files.

    python tools/dataset_stats.py data/uav/uav_infos_train.pkl [more .pkl] \
        [--bands 0 10 20 30 40] [--margin M] [--json out.json]

Radar points per sweep count the stacked points (platform frame) inside the drone's box
enlarged by ``--margin`` metres (default: the converter's ``box_margin_m`` recorded in the
info file, so that the counts add up to the instances' ``num_radar_pts``), per stacked
sweep; the pixel size is the width of the 2D box of the projected 3D box in the original
image.
"""
import argparse
import json
import os.path as osp
import sys
from collections import defaultdict

import mmengine
import numpy as np

sys.path.insert(0, osp.dirname(osp.dirname(osp.abspath(__file__))))
from srcf_uav_converters.sample_geometry import points_in_box  # noqa: E402


def band_name(r: float, bands) -> str:
    for lo, hi in zip(bands[:-1], bands[1:]):
        if lo <= r < hi:
            return f'{lo:g}-{hi:g} m'
    return f'>={bands[-1]:g} m'


def collect(info_files, bands, margin=None):
    """Per (drone model, range band): drone points in each stacked sweep and the 2D box
    widths. ``margin`` None: each info file's converter ``box_margin_m``."""
    pts = defaultdict(list)    # (model, band) -> points per drone per sweep
    pix = defaultdict(list)    # (model, band) -> pixel width
    for f in info_files:
        infos = mmengine.load(f)
        m = infos['metainfo']['converter_cfg']['box_margin_m'] if margin is None else margin
        root = osp.dirname(osp.abspath(f))
        for s in infos['data_list']:
            radar = np.fromfile(osp.join(root, s['radar']['points_path']),
                                dtype='<f4').reshape(-1, s['radar']['num_pts_feats'])
            # the stacked file holds the sweeps in info order, num_points rows each
            ends = np.cumsum([sw['num_points'] for sw in s['radar']['sweeps']])
            for inst in s['instances']:
                key = (inst['drone_model'], band_name(inst['range'], bands))
                inside = points_in_box(radar[:, :3], inst['bbox_3d'], m)
                pts[key].extend(int(c.sum()) for c in np.split(inside, ends[:-1]))
                x1, _, x2, _ = inst['bbox']
                pix[key].append(x2 - x1)
    return pts, pix


def main():
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('infos', nargs='+')
    p.add_argument('--bands', type=float, nargs='+', default=[0, 10, 20, 30, 40])
    p.add_argument('--margin', type=float, default=None,
                   help="box enlargement (m); default: the converter's box_margin_m")
    p.add_argument('--json', help='also write the table as JSON')
    a = p.parse_args()
    pts, pix = collect(a.infos, a.bands, a.margin)
    rows = []
    print(f'{"drone":10s} {"range":10s} {"boxes":>6s} {"radar pts/sweep":>16s} '
          f'{"P(>=1 pt)":>10s} {"px width (median)":>18s}')
    for key in sorted(pts):
        n = np.asarray(pts[key])
        w = np.asarray(pix[key])
        row = dict(drone=key[0], band=key[1], boxes=len(w), pts_mean=float(n.mean()),
                   pts_detect=float((n > 0).mean()), px_median=float(np.median(w)))
        rows.append(row)
        print(f'{key[0]:10s} {key[1]:10s} {len(w):6d} {n.mean():16.2f} '
              f'{(n > 0).mean():10.2f} {np.median(w):18.1f}')
    if a.json:
        mmengine.mkdir_or_exist(osp.dirname(osp.abspath(a.json)))
        with open(a.json, 'w') as f:
            json.dump(rows, f, indent=2)


if __name__ == '__main__':
    main()
