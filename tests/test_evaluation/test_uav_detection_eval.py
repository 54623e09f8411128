"""Parity of ``uav_detection_eval`` with nuscenes-devkit's own ``accumulate`` /
``calc_ap`` / ``calc_tp``, and hand-computed AHE / 3D-distance cases."""
import numpy as np
import pytest
from nuscenes.eval.common.data_classes import EvalBoxes
from nuscenes.eval.common.utils import center_distance
from nuscenes.eval.detection.algo import accumulate as devkit_accumulate
from nuscenes.eval.detection.algo import calc_ap, calc_tp
from nuscenes.eval.detection.data_classes import DetectionBox

from srcf_uav.evaluation.uav_detection_eval import (PlainBox, SampleData, accumulate,
                                                    centre_distances, evaluate_class, nds)

DEVKIT_CLASS = 'car'   # the devkit only takes nuScenes names; 'uav' is mapped onto one
THRESHOLDS = (0.5, 1.0, 2.0, 4.0)


def _box(rng, centre):
    lwh = rng.uniform(0.3, 1.2, 3)
    return np.concatenate([centre, lwh, [rng.uniform(-np.pi, np.pi)], rng.normal(0, 3, 2)])


def _scene(seed, n_samples=12):
    """Samples with 0-2 GT each; predictions near some GT (noise 0-3 m), duplicates,
    false positives far away, missed GT; some tied scores."""
    rng = np.random.default_rng(seed)
    samples = {}
    for s in range(n_samples):
        n_gt = int(rng.integers(0, 3))
        gt = np.array([_box(rng, rng.uniform([-15, 2, 1], [15, 35, 12])) for _ in range(n_gt)])
        gt = gt.reshape(-1, 9)
        preds = []
        for g in gt:
            if rng.random() < 0.2:
                continue                                   # missed
            for _ in range(int(rng.integers(1, 3))):       # duplicates
                p = g.copy()
                p[:3] += rng.normal(0, rng.uniform(0.05, 1.5), 3)
                p[3:6] *= rng.uniform(0.7, 1.3, 3)
                p[6] += rng.normal(0, 0.8)
                p[7:9] += rng.normal(0, 1.0, 2)
                preds.append(p)
        for _ in range(int(rng.integers(0, 3))):           # false positives
            preds.append(_box(rng, rng.uniform([-15, 2, 1], [15, 35, 12])))
        pred = np.array(preds).reshape(-1, 9)
        scores = np.round(rng.uniform(0.05, 1.0, len(pred)), 1)   # ties on purpose
        samples[f'tok{s:02d}'] = SampleData(gt=gt, pred=pred, scores=scores)
    return samples


def _devkit_boxes(samples, which):
    eb = EvalBoxes()
    for token, s in samples.items():
        boxes = []
        arr = s.gt if which == 'gt' else s.pred
        for i, b in enumerate(arr):
            # Written out here, independently of PlainBox: mmdet3d's (x, y, z, l, w, h, yaw,
            # vx, vy) -> nuScenes' size (w, l, h) and the yaw quaternion about z,
            # (cos yaw/2, 0, 0, sin yaw/2).
            score = -1.0 if which == 'gt' else float(s.scores[i])
            boxes.append(DetectionBox(
                sample_token=token, translation=(float(b[0]), float(b[1]), float(b[2])),
                size=(float(b[4]), float(b[3]), float(b[5])),
                rotation=(float(np.cos(b[6] / 2)), 0.0, 0.0, float(np.sin(b[6] / 2))),
                velocity=(float(b[7]), float(b[8])), detection_name=DEVKIT_CLASS,
                detection_score=score, attribute_name=''))
        eb.add_boxes(token, boxes)
    return eb


@pytest.mark.parametrize('seed', [0, 1, 2, 3, 4])
def test_parity_with_nuscenes_devkit(seed):
    samples = _scene(seed)
    if seed == 4:
        # NaN velocities (a model without them) and a sample with GT but no prediction
        for s in list(samples.values())[::2]:
            s.pred[:, 7:9] = np.nan
        first = next(iter(samples.values()))
        first.gt = np.concatenate([first.gt, _box(np.random.default_rng(9), [3, 20, 5])[None]])
        samples['nopred'] = SampleData(first.gt[-1:], np.zeros((0, 9)), np.zeros(0))
    gt, pred = _devkit_boxes(samples, 'gt'), _devkit_boxes(samples, 'pred')
    assert sum(len(s.gt) for s in samples.values()) > 5
    for th in THRESHOLDS:
        ref = devkit_accumulate(gt, pred, DEVKIT_CLASS, center_distance, th)
        ours = accumulate(samples, th, 'bev')
        np.testing.assert_allclose(ours.precision, ref.precision, atol=1e-9)
        np.testing.assert_allclose(ours.confidence, ref.confidence, atol=1e-9)
        assert calc_ap(ours, 0.1, 0.1) == pytest.approx(calc_ap(ref, 0.1, 0.1), abs=1e-6)
        for name in ('trans_err', 'scale_err', 'orient_err', 'vel_err'):
            assert calc_tp(ours, 0.1, name) == pytest.approx(calc_tp(ref, 0.1, name), abs=1e-6)
    res = evaluate_class(samples, THRESHOLDS, 2.0, 0.1, 0.1, 'bev')
    ref_aps = [calc_ap(devkit_accumulate(gt, pred, DEVKIT_CLASS, center_distance, th), 0.1, 0.1)
               for th in THRESHOLDS]
    assert res['mAP'] == pytest.approx(np.mean(ref_aps), abs=1e-6)
    ref2 = devkit_accumulate(gt, pred, DEVKIT_CLASS, center_distance, 2.0)
    assert res['ATE'] == pytest.approx(calc_tp(ref2, 0.1, 'trans_err'), abs=1e-6)
    assert res['AOE'] == pytest.approx(calc_tp(ref2, 0.1, 'orient_err'), abs=1e-6)
    assert 0 < res['mAP'] < 1


def test_plain_box_by_hand():
    # l = 0.5 (x_size), w = 0.4, h = 0.3; yaw 90 deg -> quaternion (cos 45, 0, 0, sin 45)
    pb = PlainBox.from_array(np.array([1.0, 2.0, 3.0, 0.5, 0.4, 0.3, np.pi / 2, 0.7, -0.2]))
    assert pb.translation == (1.0, 2.0, 3.0)
    assert pb.size == (0.4, 0.5, 0.3)                   # nuScenes order: w, l, h
    np.testing.assert_allclose(pb.rotation, [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-12)
    assert pb.velocity == (0.7, -0.2)


def _gt(x, y, z, yaw=0.0, v=(0.0, 0.0)):
    return np.array([x, y, z, 0.5, 0.5, 0.3, yaw, v[0], v[1]])


def test_ahe_single_match_is_height_difference():
    gt = _gt(0, 10, 5)[None]
    pred = _gt(0.3, 10, 5.4)[None]
    res = evaluate_class({'a': SampleData(gt, pred, np.array([0.9]))}, THRESHOLDS, 2.0,
                         0.1, 0.1)
    assert res['AHE'] == pytest.approx(0.4)
    assert res['ATE'] == pytest.approx(0.3)           # BEV: height not in ATE
    assert res['mAP'] == pytest.approx(1.0)           # matched at every threshold
    assert res['ASE'] == pytest.approx(0.0)


def test_ahe_two_matches_hand_computed():
    """Two samples, one GT each; matches with height errors 0.2 (score 0.9) and 0.6
    (score 0.5). Recall 0.5 at the first, 1.0 at the second; between, the errors are
    interpolated by confidence over the cumulative mean (0.2, then 0.4)."""
    s = {'a': SampleData(_gt(0, 10, 5)[None], _gt(0, 10, 5.2)[None], np.array([0.9])),
         'b': SampleData(_gt(5, 20, 8)[None], _gt(5, 20, 7.4)[None], np.array([0.5]))}
    md = accumulate(s, 2.0)
    r = md.recall
    conf = np.interp(r, [0.5, 1.0], [0.9, 0.5])        # left of 0.5: 0.9 (np.interp clamps)
    cum = np.interp(conf[::-1], [0.5, 0.9], [0.4, 0.2])[::-1]
    np.testing.assert_allclose(md.height_err, cum, atol=1e-12)
    # calc_tp averages indices 11..100 (recall > 0.1 up to the max recall)
    expected = float(np.mean(cum[11:101]))
    res = evaluate_class(s, THRESHOLDS, 2.0, 0.1, 0.1)
    assert res['AHE'] == pytest.approx(expected, abs=1e-12)
    # by hand: h(r) = 0.2 for r <= 0.5, 0.2 + 0.4 (r - 0.5) above; mean over r = 0.11..1.00
    assert expected == pytest.approx((40 * 0.2 + 50 * (0.2 + 0.4 * 0.255)) / 90, abs=1e-9)


def test_3d_distance_changes_matching():
    """A prediction 1.5 m above the GT (BEV 0 m) matches at 0.5 m in BEV, not in 3D."""
    s = {'a': SampleData(_gt(0, 10, 5)[None], _gt(0, 10, 6.5)[None], np.array([0.8]))}
    bev = evaluate_class(s, THRESHOLDS, 2.0, 0.1, 0.1, 'bev')
    d3 = evaluate_class(s, THRESHOLDS, 2.0, 0.1, 0.1, '3d')
    assert bev['ap'][0.5] == pytest.approx(1.0) and d3['ap'][0.5] == 0.0
    assert d3['ap'][2.0] == pytest.approx(1.0)
    assert d3['ATE'] == pytest.approx(1.5) and bev['ATE'] == pytest.approx(0.0)
    assert d3['AHE'] == pytest.approx(1.5)
    np.testing.assert_allclose(centre_distances(_gt(3, 4, 12)[None], _gt(0, 0, 0)[None], '3d'),
                               [[13.0]])


def test_no_gt_no_predictions_and_nds():
    res = evaluate_class({'a': SampleData(np.zeros((0, 9)), np.zeros((0, 9)), np.zeros(0))},
                         THRESHOLDS, 2.0, 0.1, 0.1)
    assert res['mAP'] == 0.0 and res['AHE'] == 1.0
    assert nds(0.8, {'ATE': 0.2, 'AVE': 1.5}, 5.0) == pytest.approx((4.0 + 0.8 + 0.0) / 7)
    with pytest.raises(ValueError, match='distance mode'):
        centre_distances(np.zeros((1, 9)), np.zeros((1, 9)), 'manhattan')
