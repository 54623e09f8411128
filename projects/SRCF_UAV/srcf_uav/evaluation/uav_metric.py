"""``UAVMetric``: the paper's scores (nuScenes mAP, ATE, ASE, AOE, AVE, plus AHE) for
``mim test`` / validation, with the breakdowns of its Table V.

GT comes from the data samples' ``eval_ann_info`` (the dataset in test mode with
``load_eval_anns=True``, mmdet3d's default); the conditions (drone model, lighting, scene)
from their metainfo (the pipeline's ``meta_keys``). The scores are those of
``uav_detection_eval`` (nuscenes-devkit's matching and functions on arrays).
"""
import logging
import os
import os.path as osp
from collections import OrderedDict
from typing import Dict, List, Optional, Sequence

import numpy as np
import torch
from mmdet3d.registry import METRICS
from mmengine.evaluator import BaseMetric
from mmengine.logging import MMLogger, print_log

from srcf_uav.recording import write_json

from .uav_detection_eval import (BOX_DIM, DIST_MODES, TP_METRICS, evaluate_class, filter_by_range,
                                 nds, split_by_class)

#: sample-level conditions the breakdown can group by (metainfo keys)
SAMPLE_CONDITIONS = ('drone_model', 'lighting', 'scene')
RANGE_GROUP = 'range'
TABLE_I_ERRORS = ('ATE', 'ASE', 'AOE', 'AVE', 'AHE')


def _np(x) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().numpy()
    return np.asarray(x)


def boxes_to_array(boxes) -> np.ndarray:
    """mmdet3d boxes (any ``BaseInstance3DBoxes``) -> ``(N, 9)`` float64: gravity centre,
    l, w, h, yaw, vx, vy (NaN velocity when the boxes carry none)."""
    n = len(boxes)
    out = np.full((n, BOX_DIM), np.nan)
    if n == 0:
        return out
    out[:, :3] = _np(boxes.gravity_center)
    out[:, 3:6] = _np(boxes.dims)
    out[:, 6] = _np(boxes.yaw)
    t = _np(boxes.tensor)
    if t.shape[1] >= BOX_DIM:
        out[:, 7:9] = t[:, 7:9]
    return out


@METRICS.register_module()
class UAVMetric(BaseMetric):
    """nuScenes-style 3D detection metric for UAVs, with the height error AHE.

    Args:
        dist_thresholds (Sequence[float]): matching thresholds (m) averaged into mAP.
        tp_dist_threshold (float): threshold whose matches give the TP errors.
        min_recall, min_precision (float): the devkit's AP / TP clipping.
        dist_mode (str): ``'bev'`` (nuScenes: x, y) or ``'3d'`` centre distance, for
            matching and ATE.
        max_range (float, optional): GT and predictions with centre range beyond it are
            dropped before scoring (nuScenes' class range); None keeps all.
        range_dims (int): 3 (x, y, z) or 2 (x, y) for ranges (filter and bands).
        max_boxes_per_sample (int): top-scoring predictions kept per sample (the rest are
            counted in the output as ``dropped_predictions``).
        breakdown (Sequence[str]): groups for the Table V breakdown: any of
            ``SAMPLE_CONDITIONS`` and ``'range'``.
        range_bands (Sequence[float]): band edges (m) of the ``'range'`` breakdown.
        merged_breakdown (dict, optional): extra groups that merge a condition's values,
            ``name -> dict(key=<condition>, groups=dict(label=[values]))``, e.g. the paper's
            Daytime / Night from ``lighting``.
        nds_map_weight (float): weight of mAP in the NDS-style summary.
        table_row (dict): ``method``, ``modality``, ``backbone`` of the printed Table I row.
        out_dir (str, optional): where ``<json_name>`` is written; None: beside the log
            file of the current MMLogger (the work dir), else not written.
        json_name (str): file name of the JSON output.
        collect_device, prefix, collect_dir: see ``BaseMetric``.
    """

    default_prefix = 'UAV'

    def __init__(self,
                 dist_thresholds: Sequence[float] = (0.5, 1.0, 2.0, 4.0),
                 tp_dist_threshold: float = 2.0,
                 min_recall: float = 0.1,
                 min_precision: float = 0.1,
                 dist_mode: str = 'bev',
                 max_range: Optional[float] = None,
                 range_dims: int = 3,
                 max_boxes_per_sample: int = 500,
                 breakdown: Sequence[str] = ('drone_model', 'lighting', 'scene', 'range'),
                 range_bands: Sequence[float] = (0.0, 10.0, 20.0, 30.0, 40.0),
                 merged_breakdown: Optional[dict] = None,
                 nds_map_weight: float = 5.0,
                 table_row: Optional[dict] = None,
                 out_dir: Optional[str] = None,
                 json_name: str = 'uav_metric.json',
                 collect_device: str = 'cpu',
                 prefix: Optional[str] = None,
                 collect_dir: Optional[str] = None) -> None:
        super().__init__(collect_device=collect_device, prefix=prefix, collect_dir=collect_dir)
        if dist_mode not in DIST_MODES:
            raise ValueError(f'UAVMetric: dist_mode {dist_mode!r} is not one of {DIST_MODES}')
        if tp_dist_threshold <= 0 or any(t <= 0 for t in dist_thresholds):
            raise ValueError('UAVMetric: distance thresholds must be positive')
        unknown = set(breakdown) - set(SAMPLE_CONDITIONS) - {RANGE_GROUP}
        if unknown:
            raise ValueError(f'UAVMetric: unknown breakdown group(s) {sorted(unknown)}; '
                             f'choose from {SAMPLE_CONDITIONS + (RANGE_GROUP,)}')
        if list(range_bands) != sorted(range_bands) or len(range_bands) < 2:
            raise ValueError(f'UAVMetric: range_bands must be >= 2 increasing edges, '
                             f'got {range_bands}')
        self.dist_thresholds = [float(t) for t in dist_thresholds]
        self.tp_dist_threshold = float(tp_dist_threshold)
        self.min_recall, self.min_precision = float(min_recall), float(min_precision)
        self.dist_mode, self.max_range, self.range_dims = dist_mode, max_range, range_dims
        self.max_boxes_per_sample = int(max_boxes_per_sample)
        self.breakdown = list(breakdown)
        self.range_bands = [float(b) for b in range_bands]
        self.merged_breakdown = dict(merged_breakdown or {})
        for name, m in self.merged_breakdown.items():
            if m.get('key') not in SAMPLE_CONDITIONS or not isinstance(m.get('groups'), dict):
                raise ValueError(f'UAVMetric: merged_breakdown[{name!r}] needs key (one of '
                                 f'{SAMPLE_CONDITIONS}) and groups (label -> values), got {m}')
        self._missing_conditions = set()
        self.nds_map_weight = float(nds_map_weight)
        self.table_row = dict(method='SRCF-UAV', modality='Img+Rad', backbone='')
        self.table_row.update(table_row or {})
        self.out_dir, self.json_name = out_dir, json_name
        self.last_json_path: Optional[str] = None

    # ------------------------------------------------------------------ process
    def process(self, data_batch: dict, data_samples: Sequence[dict]) -> None:
        """Keep, per sample: token, conditions, GT (G, 9) + labels, predictions (P, 9) +
        scores + labels (top ``max_boxes_per_sample``), as numpy."""
        for ds in data_samples:
            token = ds.get('token', ds.get('sample_idx'))
            ann = ds.get('eval_ann_info')
            if ann is None or 'gt_bboxes_3d' not in ann:
                raise KeyError(
                    f'UAVMetric: sample {token!r} (ann file {ds.get("ann_file", "?")}) has no '
                    f'eval_ann_info.gt_bboxes_3d; build the dataset with test_mode=True and '
                    f'load_eval_anns=True')
            pred = ds['pred_instances_3d']
            scores = _np(pred['scores_3d']).astype(np.float64)
            order = np.argsort(-scores, kind='stable')
            kept = order[:self.max_boxes_per_sample]
            rec = dict(token=str(token),
                       gt=boxes_to_array(ann['gt_bboxes_3d']),
                       gt_labels=_np(ann['gt_labels_3d']).astype(np.int64),
                       pred=boxes_to_array(pred['bboxes_3d'])[kept],
                       scores=scores[kept],
                       labels=_np(pred['labels_3d']).astype(np.int64)[kept],
                       dropped=int(len(order) - len(kept)))
            for key in SAMPLE_CONDITIONS:
                if key not in ds and key not in self._missing_conditions:
                    self._missing_conditions.add(key)
                    print_log(f'UAVMetric: sample {token!r} has no {key!r} in its metainfo '
                              f'(add it to the pipeline\'s meta_keys); its {key} breakdown '
                              f'row is "unknown"', logger='current', level=logging.WARNING)
                rec[key] = str(ds.get(key, 'unknown'))
            self.results.append(rec)

    # ------------------------------------------------------------------ compute
    def _select(self, records: List[dict], lo: float, hi: Optional[float]) -> List[dict]:
        """``records`` with only the GT (G', 9) and predictions (P', 9) whose centre range
        is in ``[lo, hi)`` (each by its own centre, as nuScenes' range filter)."""
        out = []
        for r in records:
            mg = filter_by_range(r['gt'], lo, hi, self.range_dims)
            mp = filter_by_range(r['pred'], lo, hi, self.range_dims)
            out.append(dict(r, gt=r['gt'][mg], gt_labels=r['gt_labels'][mg], pred=r['pred'][mp],
                            scores=r['scores'][mp], labels=r['labels'][mp]))
        return out

    def score(self, records: List[dict]) -> dict:
        """Scores of ``records`` (already range-filtered): mAP, AP per threshold, TP
        errors, NDS, counts, per-class details. Means run over the classes with GT (the
        devkit: over all classes; the same for the one ``uav`` class); without any GT the
        scores are None (nothing to score), not the devkit's no-prediction values."""
        classes = list((self.dataset_meta or {}).get('classes', ['uav']))
        per_class = OrderedDict()
        for name, samples in zip(classes, split_by_class(records, len(classes))):
            per_class[name] = evaluate_class(samples, self.dist_thresholds,
                                             self.tp_dist_threshold, self.min_recall,
                                             self.min_precision, self.dist_mode)
        with_gt = [c for c in per_class.values() if c['num_gt'] > 0]
        keys = ['mAP', 'NDS'] + [f'AP@{th:g}m' for th in self.dist_thresholds] + list(
            TP_METRICS.values())
        out = dict.fromkeys(keys)
        if with_gt:
            out['mAP'] = float(np.mean([c['mAP'] for c in with_gt]))
            for th in self.dist_thresholds:
                out[f'AP@{th:g}m'] = float(np.mean([c['ap'][th] for c in with_gt]))
            for short in TP_METRICS.values():
                out[short] = float(np.mean([c[short] for c in with_gt]))
            out['NDS'] = nds(out['mAP'], {k: out[k] for k in TP_METRICS.values()},
                             self.nds_map_weight)
        out['num_samples'] = int(sum(len(r['gt']) > 0 for r in records))
        out['num_samples_total'] = len(records)
        out['num_gt'] = int(sum(len(r['gt']) for r in records))
        out['num_pred'] = int(sum(len(r['scores']) for r in records))
        out['per_class'] = per_class
        return out

    def compute_metrics(self, results: List[dict]) -> Dict[str, float]:
        """Overall scores, the breakdowns, the JSON file and the printed tables."""
        logger = MMLogger.get_current_instance()
        lo, hi = 0.0, self.max_range
        filtered = self._select(results, lo, hi)
        overall = self.score(filtered)
        overall['dropped_predictions'] = int(sum(r['dropped'] for r in results))
        overall['out_of_range_gt'] = int(sum(len(r['gt']) for r in results)) - overall['num_gt']
        groups = OrderedDict()
        for group in list(self.breakdown) + list(self.merged_breakdown):
            groups[group] = self._breakdown(group, filtered)
        report = dict(config=self._config(), overall=overall, breakdown=groups)
        self.last_report = report
        path = self._write_json(report, logger)
        print_log('\n' + format_table_i([dict(self.table_row, **overall)]), logger=logger)
        if groups:
            print_log('\n' + format_breakdown(groups), logger=logger)
        if path:
            print_log(f'UAVMetric: wrote {path}', logger=logger)

        metrics = OrderedDict()
        for key in ['mAP', 'NDS'] + list(TP_METRICS.values()):
            metrics[key] = overall[key]
        for th in self.dist_thresholds:
            metrics[f'AP@{th:g}m'] = overall[f'AP@{th:g}m']
        for group, rows in groups.items():
            for value, row in rows.items():
                for key in ('mAP', 'ATE', 'AVE', 'AHE'):
                    if row.get(key) is not None:
                        metrics[f'{group}/{value}/{key}'] = row[key]
        return metrics

    def _breakdown(self, group: str, records: List[dict]) -> Dict[str, dict]:
        """Scores per value of ``group``: samples split by a sample condition (or by the
        merged values of a ``merged_breakdown`` group), or GT and predictions split by
        range band; GT outside every band is the row ``outside`` (counts only)."""
        rows = OrderedDict()
        if group == RANGE_GROUP:
            edges = self.range_bands
            for a, b in zip(edges[:-1], edges[1:]):
                rows[f'{a:g}-{b:g}m'] = _summary(self.score(self._select(records, a, b)))
            n_in = sum(r['num_gt'] for r in rows.values())
            n_all = int(sum(len(r['gt']) for r in records))
            rows['outside'] = dict(dict.fromkeys(_SUMMARY_KEYS), num_gt=n_all - n_in,
                                   num_samples=None, num_pred=None)
            return rows
        if group in self.merged_breakdown:
            m = self.merged_breakdown[group]
            for label, values in m['groups'].items():
                values = set(map(str, values))
                rows[label] = _summary(self.score([r for r in records
                                                   if r[m['key']] in values]))
            return rows
        for value in sorted({r[group] for r in records}):
            rows[value] = _summary(self.score([r for r in records if r[group] == value]))
        return rows

    def _config(self) -> dict:
        return dict(dist_thresholds=self.dist_thresholds,
                    tp_dist_threshold=self.tp_dist_threshold, min_recall=self.min_recall,
                    min_precision=self.min_precision, dist_mode=self.dist_mode,
                    max_range=self.max_range, range_dims=self.range_dims,
                    max_boxes_per_sample=self.max_boxes_per_sample,
                    range_bands=self.range_bands, merged_breakdown=self.merged_breakdown,
                    table_row=self.table_row)

    def _write_json(self, report: dict, logger) -> Optional[str]:
        out_dir = self.out_dir
        if out_dir is None:
            files = [h.baseFilename for h in logger.handlers
                     if isinstance(h, logging.FileHandler)]
            out_dir = osp.dirname(files[0]) if files else None
        if out_dir is None:
            return None
        os.makedirs(out_dir, exist_ok=True)
        path = osp.join(out_dir, self.json_name)
        write_json(path, report)
        self.last_json_path = path
        return path


_SUMMARY_KEYS = ['mAP', 'NDS', 'num_samples', 'num_gt', 'num_pred'] + list(TP_METRICS.values())


def _summary(row: dict) -> dict:
    return {k: row[k] for k in _SUMMARY_KEYS}


def _fmt(v, spec: str, width: int) -> str:
    """``v`` formatted, or ``-`` for None (a row without GT)."""
    return f'{"-":>{width}}' if v is None else f'{v:>{width}{spec}}'


def format_table_i(rows: List[dict]) -> str:
    """Rows (``method``, ``modality``, ``backbone``, ``mAP`` in [0, 1], errors) in the
    layout of the paper's Table I, with AHE (its Table II) and NDS as extra columns."""
    w = max([len('Methods')] + [len(str(r.get('method', ''))) for r in rows])
    head = (f"{'Methods':<{w}} {'Modality':<9} {'Backbone':<9} {'mAP(%)':>7} "
            + ' '.join(f'{k:>6}' for k in TABLE_I_ERRORS) + f" {'NDS':>6}")
    lines = [head, '-' * len(head)]
    for r in rows:
        m_ap = None if r['mAP'] is None else 100 * r['mAP']
        lines.append(f"{r.get('method', ''):<{w}} {r.get('modality', ''):<9} "
                     f"{r.get('backbone', ''):<9} {_fmt(m_ap, '.2f', 7)} "
                     + ' '.join(_fmt(r[k], '.3f', 6) for k in TABLE_I_ERRORS)
                     + f" {_fmt(r['NDS'], '.3f', 6)}")
    return '\n'.join(lines)


def format_breakdown(groups: Dict[str, Dict[str, dict]]) -> str:
    """The breakdowns in the layout of Table V (setting, mAP, ATE, AVE) plus counts."""
    head = (f"{'Setting':<22} {'samples':>7} {'GT':>6} {'mAP(%)':>7} {'ATE':>6} {'AVE':>6} "
            f"{'AHE':>6}")
    lines = [head, '-' * len(head)]
    for group, rows in groups.items():
        lines.append(f'[{group}]')
        for value, r in rows.items():
            m_ap = None if r['mAP'] is None else 100 * r['mAP']
            lines.append(f"  {value:<20} {_fmt(r['num_samples'], 'd', 7)} "
                         f"{_fmt(r['num_gt'], 'd', 6)} {_fmt(m_ap, '.2f', 7)} "
                         + ' '.join(_fmt(r[k], '.3f', 6) for k in ('ATE', 'AVE', 'AHE')))
    return '\n'.join(lines)


__all__ = ['UAVMetric', 'boxes_to_array', 'format_table_i', 'format_breakdown',
           'SAMPLE_CONDITIONS']
