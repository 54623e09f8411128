"""nuScenes-style detection scores on plain arrays, with the height error (AHE).

nuscenes-devkit's ``DetectionBox`` / ``DetectionConfig`` accept only the 10 nuScenes class
names, so its ``accumulate`` cannot take a ``uav`` class. This module rewrites only that
loop (same order of predictions, same greedy matching, same interpolation), over arrays
and with an optional 3D centre distance; everything that takes plain data is the
devkit's own: the TP error functions (``scale_iou``, ``yaw_diff``, ``velocity_l2``,
``center_distance``), ``cummean``, ``calc_ap``, ``calc_tp`` and the
``DetectionMetricData`` container (subclassed to carry ``height_err``).

Boxes here are ``(N, 9)`` arrays: x, y, z of the *gravity* centre, l, w, h, yaw, vx, vy
(mmdet3d LiDAR convention, metres, radians, m/s).
"""
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
from nuscenes.eval.common.utils import (center_distance, cummean, scale_iou, velocity_l2,
                                        yaw_diff)
from nuscenes.eval.detection.algo import calc_ap, calc_tp
from nuscenes.eval.detection.data_classes import DetectionMetricData
from pyquaternion import Quaternion

#: TP error names (DetectionMetricData attributes) -> the paper's abbreviations
TP_METRICS = {'trans_err': 'ATE', 'scale_err': 'ASE', 'orient_err': 'AOE',
              'vel_err': 'AVE', 'height_err': 'AHE'}
DIST_MODES = ('bev', '3d')
BOX_DIM = 9


class UAVMetricData(DetectionMetricData):
    """``DetectionMetricData`` plus ``height_err`` (101,), interpolated like the other TP
    errors, so the devkit's ``calc_tp(md, min_recall, 'height_err')`` applies."""

    def __init__(self, height_err: np.ndarray, **kwargs):
        super().__init__(**kwargs)
        assert len(height_err) == self.nelem
        self.height_err = height_err

    def serialize(self) -> dict:
        out = super().serialize()
        out['height_err'] = self.height_err.tolist()
        return out

    @classmethod
    def no_predictions(cls) -> 'UAVMetricData':
        """No match at all: precision 0 and TP errors 1 everywhere (the devkit's values)."""
        n = cls.nelem
        return cls(recall=np.linspace(0, 1, n), precision=np.zeros(n), confidence=np.zeros(n),
                   trans_err=np.ones(n), vel_err=np.ones(n), scale_err=np.ones(n),
                   orient_err=np.ones(n), attr_err=np.ones(n), height_err=np.ones(n))


@dataclass
class PlainBox:
    """The attributes the devkit's TP error functions read (``EvalBox`` duck type)."""
    translation: Tuple[float, float, float]
    size: Tuple[float, float, float]
    rotation: Tuple[float, float, float, float]
    velocity: Tuple[float, float]

    @classmethod
    def from_array(cls, box: np.ndarray) -> 'PlainBox':
        """``box`` (9,) -> devkit attributes; size is (w, l, h) as nuScenes stores it."""
        q = Quaternion(axis=[0.0, 0.0, 1.0], radians=float(box[6]))
        return cls(translation=tuple(map(float, box[:3])),
                   size=(float(box[4]), float(box[3]), float(box[5])),
                   rotation=tuple(q.elements), velocity=(float(box[7]), float(box[8])))


@dataclass
class SampleData:
    """One sample's boxes of one class: ``gt`` (G, 9), ``pred`` (P, 9), ``scores`` (P,)."""
    gt: np.ndarray
    pred: np.ndarray
    scores: np.ndarray


def centre_distances(pred: np.ndarray, gt: np.ndarray, mode: str = 'bev') -> np.ndarray:
    """Centre distances ``(P, G)`` between ``pred`` (P, >=3) and ``gt`` (G, >=3): x, y
    only (``'bev'``, nuScenes) or x, y, z (``'3d'``)."""
    if mode not in DIST_MODES:
        raise ValueError(f'distance mode {mode!r} is not one of {DIST_MODES}')
    dims = 2 if mode == 'bev' else 3
    diff = pred[:, None, :dims].astype(np.float64) - gt[None, :, :dims].astype(np.float64)
    d = np.linalg.norm(diff, axis=-1)
    # a NaN centre never matches (the devkit's `<` comparison skips it; argmin would not)
    return np.where(np.isnan(d), np.inf, d)


def _trans_err(gt: PlainBox, pred: PlainBox, mode: str) -> float:
    if mode == 'bev':
        return float(center_distance(gt, pred))
    return float(np.linalg.norm(np.array(pred.translation) - np.array(gt.translation)))


def accumulate(samples: Dict[str, SampleData], dist_th: float,
               dist_mode: str = 'bev') -> UAVMetricData:
    """The devkit's ``accumulate`` for one class and one threshold, on arrays.

    Predictions of all samples in descending score (ties: the later one first, as the
    devkit's ``sorted(...)[::-1]``) each take the nearest not yet matched GT of their sample;
    a match needs distance ``< dist_th``. Returns precision / confidence / TP errors
    interpolated at the 101 recall points.
    """
    npos = sum(len(s.gt) for s in samples.values())
    if npos == 0:
        return UAVMetricData.no_predictions()
    tokens, index, scores = [], [], []
    for token, s in samples.items():
        tokens += [token] * len(s.scores)
        index += list(range(len(s.scores)))
        scores += [float(v) for v in s.scores]
    order = [i for (_, i) in sorted((v, i) for i, v in enumerate(scores))][::-1]

    dists = {t: centre_distances(s.pred, s.gt, dist_mode) for t, s in samples.items()}
    taken = {t: np.zeros(len(s.gt), bool) for t, s in samples.items()}
    tp, fp, conf = [], [], []
    match = {k: [] for k in TP_METRICS}
    match['attr_err'], match['conf'] = [], []
    for i in order:
        token, p = tokens[i], index[i]
        d = np.where(taken[token], np.inf, dists[token][p]) if len(taken[token]) else []
        g = int(np.argmin(d)) if len(d) else -1
        if g >= 0 and d[g] < dist_th:
            taken[token][g] = True
            tp.append(1)
            fp.append(0)
            gt_box = PlainBox.from_array(samples[token].gt[g])
            pred_box = PlainBox.from_array(samples[token].pred[p])
            match['trans_err'].append(_trans_err(gt_box, pred_box, dist_mode))
            match['vel_err'].append(float(velocity_l2(gt_box, pred_box)))
            match['scale_err'].append(1.0 - float(scale_iou(gt_box, pred_box)))
            match['orient_err'].append(float(yaw_diff(gt_box, pred_box, period=2 * np.pi)))
            match['height_err'].append(abs(pred_box.translation[2] - gt_box.translation[2]))
            match['attr_err'].append(np.nan)    # no attributes for UAVs (devkit: NaN -> 1)
            match['conf'].append(scores[i])
        else:
            tp.append(0)
            fp.append(1)
        conf.append(scores[i])
    if not match['trans_err']:
        return UAVMetricData.no_predictions()

    tp = np.cumsum(tp).astype(float)
    fp = np.cumsum(fp).astype(float)
    prec = tp / (fp + tp)
    rec = tp / float(npos)
    rec_interp = np.linspace(0, 1, DetectionMetricData.nelem)
    prec = np.interp(rec_interp, rec, prec, right=0)
    conf = np.interp(rec_interp, rec, np.array(conf), right=0)
    errs = {}
    for key in list(TP_METRICS) + ['attr_err']:
        tmp = cummean(np.array(match[key]))
        errs[key] = np.interp(conf[::-1], match['conf'][::-1], tmp[::-1])[::-1]
    return UAVMetricData(recall=rec_interp, precision=prec, confidence=conf, **errs)


def filter_by_range(boxes: np.ndarray, lo: float, hi: Optional[float],
                    range_dims: int = 3) -> np.ndarray:
    """Mask (N,) of boxes whose centre range from the platform origin (x, y for
    ``range_dims=2``, x, y, z for 3) is in ``[lo, hi)`` (``hi=None``: no upper bound)."""
    r = box_ranges(boxes, range_dims)
    keep = r >= lo
    if hi is not None:
        keep &= r < hi
    return keep


def box_ranges(boxes: np.ndarray, range_dims: int = 3) -> np.ndarray:
    """Centre ranges (N,) of ``boxes`` (N, >=3) over the first ``range_dims`` axes."""
    if range_dims not in (2, 3):
        raise ValueError(f'range_dims must be 2 or 3, got {range_dims}')
    return np.linalg.norm(np.asarray(boxes, np.float64)[:, :range_dims], axis=-1)


def evaluate_class(samples: Dict[str, SampleData], dist_ths: Sequence[float],
                   tp_dist_th: float, min_recall: float, min_precision: float,
                   dist_mode: str = 'bev') -> dict:
    """AP at every threshold, their mean, and the TP errors at ``tp_dist_th``.

    Returns ``dict(ap={th: AP}, mAP, ATE, ASE, AOE, AVE, AHE, num_gt, num_pred,
    metric_data={th: serialised UAVMetricData})``.
    """
    out = dict(ap={}, metric_data={},
               num_gt=int(sum(len(s.gt) for s in samples.values())),
               num_pred=int(sum(len(s.scores) for s in samples.values())))
    mds = {}
    for th in list(dist_ths) + ([tp_dist_th] if tp_dist_th not in dist_ths else []):
        mds[th] = accumulate(samples, th, dist_mode)
    for th in dist_ths:
        out['ap'][float(th)] = calc_ap(mds[th], min_recall, min_precision)
        out['metric_data'][float(th)] = mds[th].serialize()
    out['mAP'] = float(np.mean(list(out['ap'].values())))
    for name, short in TP_METRICS.items():
        out[short] = calc_tp(mds[tp_dist_th], min_recall, name)
    return out


def nds(m_ap: float, tp_errors: Dict[str, float], map_weight: float) -> float:
    """nuScenes detection score over the given TP errors: ``(w mAP + sum(1 - min(1, e)))
    / (w + n)`` (the devkit's formula with w = 5; its five TP errors end with the attribute
    error, which UAVMetric replaces by AHE)."""
    scores = [max(0.0, 1.0 - float(e)) for e in tp_errors.values()]
    return float((map_weight * m_ap + sum(scores)) / (map_weight + len(scores)))


def split_by_class(records: List[dict], num_classes: int) -> List[Dict[str, SampleData]]:
    """Per-sample records (``gt`` (G, 9), ``gt_labels`` (G,), ``pred`` (P, 9),
    ``scores`` (P,), ``labels`` (P,)) -> one ``{key: SampleData}`` per class, keyed by
    position (and ``token``), so that samples with a repeated or missing token stay apart."""
    out = []
    for c in range(num_classes):
        per = {}
        for i, r in enumerate(records):
            g, p = r['gt_labels'] == c, r['labels'] == c
            key = f'{i}:{r.get("token")}'
            per[key] = SampleData(gt=r['gt'][g], pred=r['pred'][p], scores=r['scores'][p])
        out.append(per)
    return out


__all__ = ['UAVMetricData', 'PlainBox', 'SampleData', 'accumulate', 'evaluate_class',
           'centre_distances', 'filter_by_range', 'box_ranges', 'nds', 'split_by_class',
           'TP_METRICS', 'DIST_MODES', 'BOX_DIM']
