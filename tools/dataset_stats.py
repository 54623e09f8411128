"""Statistics of a converted UAV dataset: radar points per drone per sweep and the drone's
pixel size, by range band and drone model (and lighting), from the info files; and a radar
report per scene (``radar_report``).

    python tools/dataset_stats.py data/uav/uav_infos_train.pkl [more .pkl] \
        [--bands 0 10 20 30 40] [--margin M] [--vel-thr V | --model-config CFG] \
        [--recordings DIR] [--json out.json]

The radar report reads the newest sweep of each sample (the rows of ``sweeps[0]`` in the
stacked point file, so no sweep counts twice) and prints per scene: points per sweep
(median, 95th percentile), the share of non-drone points with ``|v_r|`` above the
radar-query velocity threshold (drone points: inside the drone's box moved to the sweep's
time by the box velocity, or within ``--gate-deg`` 15 deg and ``--range-gate-m`` 1 m of its
centre, the clock alignment's gates), drone points per sweep and the angle error of drone
points (angle at the radar between the point and the box centre) by range band. The
threshold is the lower bound of ``radar_velocity_range`` in ``--model-config`` when it is
positive, else ``--vel-thr`` (0.5 m/s: the shipped configs use (0, 20), no real threshold).
The same figures print for a real dataset. ``--recordings`` (a simulated recordings folder)
adds the simulator's truth: mean points per sweep of each label (``sim_truth.npz``
``radar_label_counts``) per scene.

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


DEFAULT_VEL_THR = 0.5   # m/s; no positive threshold in the shipped model configs


def _find_key(obj, key):
    if isinstance(obj, dict):
        if key in obj:
            return obj[key]
        for v in obj.values():
            found = _find_key(v, key)
            if found is not None:
                return found
    elif isinstance(obj, (list, tuple)):
        for v in obj:
            found = _find_key(v, key)
            if found is not None:
                return found
    return None


def velocity_threshold(model_config=None, fallback: float = DEFAULT_VEL_THR):
    """(threshold m/s, where it came from): the positive lower bound of the model's
    ``radar_velocity_range``, else ``fallback``."""
    if model_config:
        from mmengine import Config
        cfg = Config.fromfile(model_config, import_custom_modules=False).to_dict()
        rng = _find_key(cfg, 'radar_velocity_range')
        if rng is not None and float(rng[0]) > 0:
            return float(rng[0]), f'{model_config}: radar_velocity_range {tuple(rng)}'
        return fallback, (f'{model_config}: radar_velocity_range {rng} has no positive lower '
                          f'bound; using {fallback:g} m/s')
    return fallback, f'--vel-thr {fallback:g} m/s'


# drone-point gates, as the clock alignment's (configs/converters/uav_default.py
# clock_align gate_angle_deg, assoc_range_gate_m)
DEFAULT_GATE_DEG = 15.0
DEFAULT_RANGE_GATE_M = 1.0


def radar_report(info_files, bands, vel_thr: float, margin=None,
                 gate_deg: float = DEFAULT_GATE_DEG,
                 range_gate_m: float = DEFAULT_RANGE_GATE_M):
    """Per scene: {'points': [...], 'moving_other': n, 'other': n, 'drone_pts': {band:
    [...]}, 'angle_err_deg': {band: [...]}} over the newest sweep of every sample. Drone
    points: inside the box (enlarged by ``margin``) at the sweep's time, or within
    ``gate_deg`` of its centre seen from the radar and ``range_gate_m`` of its range."""
    out = {}
    for f in info_files:
        infos = mmengine.load(f)
        m = infos['metainfo']['converter_cfg']['box_margin_m'] if margin is None else margin
        root = osp.dirname(osp.abspath(f))
        for s in infos['data_list']:
            rad = s['radar']
            pts = np.fromfile(osp.join(root, rad['points_path']),
                              dtype='<f4').reshape(-1, rad['num_pts_feats'])
            pts = pts[:rad['sweeps'][0]['num_points']].astype(np.float64)
            dt = rad['sweeps'][0]['timestamp'] - s['timestamp']
            origin = np.asarray(rad['radar2lidar'], np.float64)[:3, 3]
            st = out.setdefault(s['scene'], dict(points=[], moving_other=0, other=0,
                                                 drone_pts={}, angle_err_deg={}))
            st['points'].append(len(pts))
            drone = np.zeros(len(pts), bool)
            for inst in s['instances']:
                box = np.asarray(inst['bbox_3d'], np.float64).copy()
                vel = np.array(list(inst['velocity']) + [inst.get('velocity_z', 0.0)])
                box[:3] += vel * dt            # the box at the sweep's time
                centre = box[:3] + np.array([0.0, 0.0, box[5] / 2]) - origin
                d = pts[:, :3] - origin
                rd = np.linalg.norm(d, axis=1)
                rc = np.linalg.norm(centre)
                ang = np.degrees(np.arccos(np.clip(d @ centre / np.maximum(rd * rc, 1e-9),
                                                   -1, 1)))
                inside = points_in_box(pts[:, :3], box, m) | (
                    (ang <= gate_deg) & (np.abs(rd - rc) <= range_gate_m))
                drone |= inside
                band = band_name(inst['range'], bands)
                st['drone_pts'].setdefault(band, []).append(int(inside.sum()))
                st['angle_err_deg'].setdefault(band, []).extend(ang[inside].tolist())
            other = ~drone
            st['other'] += int(other.sum())
            st['moving_other'] += int((other & (np.abs(pts[:, 4]) > vel_thr)).sum())
    return out


def sim_label_report(recordings_dir):
    """Per scene: mean points per sweep of each simulator label (sim_truth.npz)."""
    import glob
    import json as _json
    acc = {}
    for truth in sorted(glob.glob(osp.join(recordings_dir, '*', 'sim_truth.npz'))):
        rec = osp.dirname(truth)
        with open(osp.join(rec, 'meta.json')) as fh:
            scene = _json.load(fh)['scene']
        t = np.load(truth)
        names = [str(n) for n in t['radar_label_names']]
        counts = t['radar_label_counts']
        a = acc.setdefault(scene, dict(sweeps=0, sums={}))
        a['sweeps'] += len(counts)
        for i, n in enumerate(names):
            a['sums'][n] = a['sums'].get(n, 0) + int(counts[:, i].sum())
    return {sc: {n: v / max(a['sweeps'], 1) for n, v in a['sums'].items()}
            for sc, a in acc.items()}


def _q(x, q):
    return float(np.percentile(x, q)) if len(x) else float('nan')


def print_radar_report(rep, bands, vel_thr, source):
    print(f'\nradar report per scene (newest sweep per sample; velocity threshold '
          f'{vel_thr:g} m/s: {source})')
    rows = []
    for scene in sorted(rep):
        st = rep[scene]
        n = np.asarray(st['points'])
        share = st['moving_other'] / max(st['other'], 1)
        print(f'  {scene}: {len(n)} sweeps, points/sweep median {np.median(n):.0f}, '
              f'p95 {_q(n, 95):.0f}; non-drone points with |v_r| > {vel_thr:g}: '
              f'{100 * share:.1f} % of {st["other"]}')
        row = dict(scene=scene, sweeps=len(n), pts_median=float(np.median(n)),
                   pts_p95=_q(n, 95), moving_non_drone_share=share, bands={})
        for band in sorted(st['drone_pts'], key=lambda b: float(b.split('-')[0].lstrip('>='))):
            d = np.asarray(st['drone_pts'][band])
            e = np.asarray(st['angle_err_deg'].get(band, []))
            print(f'    {band:10s} drone pts/sweep {d.mean():5.2f} (P>=1 {np.mean(d > 0):.2f}, '
                  f'n={len(d)}); angle error median {_q(e, 50):5.2f} deg, p90 {_q(e, 90):5.2f}')
            row['bands'][band] = dict(drone_pts_mean=float(d.mean()),
                                      detect=float(np.mean(d > 0)), sweeps=len(d),
                                      angle_err_median_deg=_q(e, 50),
                                      angle_err_p90_deg=_q(e, 90))
        rows.append(row)
    return rows


def main():
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('infos', nargs='+')
    p.add_argument('--bands', type=float, nargs='+', default=[0, 10, 20, 30, 40])
    p.add_argument('--margin', type=float, default=None,
                   help="box enlargement (m); default: the converter's box_margin_m")
    p.add_argument('--vel-thr', type=float, default=DEFAULT_VEL_THR,
                   help='radar-query |v_r| threshold (m/s) when --model-config has none')
    p.add_argument('--model-config', default=None,
                   help='model config whose radar_velocity_range gives the threshold')
    p.add_argument('--gate-deg', type=float, default=DEFAULT_GATE_DEG,
                   help='drone points: within this angle of the box centre (and the range '
                        'gate)')
    p.add_argument('--range-gate-m', type=float, default=DEFAULT_RANGE_GATE_M)
    p.add_argument('--recordings', default=None,
                   help='simulated recordings folder: add per-label truth counts')
    p.add_argument('--json', help='also write the tables as JSON')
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
    vel_thr, source = velocity_threshold(a.model_config, a.vel_thr)
    rep = radar_report(a.infos, a.bands, vel_thr, a.margin, a.gate_deg, a.range_gate_m)
    radar_rows = print_radar_report(rep, a.bands, vel_thr, source)
    labels = sim_label_report(a.recordings) if a.recordings else {}
    for scene in sorted(labels):
        cells = ', '.join(f'{k} {v:.2f}' for k, v in labels[scene].items() if v > 0)
        print(f'  simulator truth, {scene}: points per sweep by label: {cells}')
    if a.json:
        mmengine.mkdir_or_exist(osp.dirname(osp.abspath(a.json)))
        with open(a.json, 'w') as f:
            json.dump(dict(drone=rows, radar=radar_rows, sim_labels=labels), f, indent=2)


if __name__ == '__main__':
    main()
