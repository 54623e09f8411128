"""``UAVMetric`` on data samples as mmengine's evaluator passes them (dicts)."""
import json

import numpy as np
import pytest
import torch
from mmdet3d.registry import METRICS
from mmdet3d.structures import LiDARInstance3DBoxes

import srcf_uav  # noqa: F401  (registers UAVMetric)
from srcf_uav.evaluation.uav_detection_eval import SampleData, evaluate_class
from srcf_uav.evaluation.uav_metric import boxes_to_array, format_table_i

THRESHOLDS = (0.5, 1.0, 2.0, 4.0)


def _boxes(rows):
    """rows of (x, y, z_bottom, l, w, h, yaw, vx, vy) -> LiDARInstance3DBoxes (N, 9)."""
    t = torch.tensor(np.asarray(rows, np.float32).reshape(-1, 9))
    return LiDARInstance3DBoxes(t, box_dim=9, origin=(0.5, 0.5, 0.0))


def _sample(token, gt_rows, pred_rows, scores, drone='mavic3e', lighting='sunny',
            scene='playground'):
    return dict(token=token, drone_model=drone, lighting=lighting, scene=scene,
                eval_ann_info=dict(gt_bboxes_3d=_boxes(gt_rows),
                                   gt_labels_3d=np.zeros(len(gt_rows), np.int64)),
                pred_instances_3d=dict(bboxes_3d=_boxes(pred_rows),
                                       scores_3d=torch.tensor(scores, dtype=torch.float32),
                                       labels_3d=torch.zeros(len(pred_rows), dtype=torch.long)))


def _dataset(seed=0, n=16):
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        r = rng.uniform(3, 38)
        gt = [[0.0, r, 4.0, 0.4, 0.4, 0.2, 0.3, 2.0, -1.0]]
        err = rng.normal(0, 0.2 + 0.05 * r, 3)
        pred = [[err[0], r + err[1], 4.0 + err[2], 0.45, 0.4, 0.25, 0.5, 1.5, -1.0],
                list(rng.uniform([-15, 0, 0, .3, .3, .2, 0, 0, 0],
                                 [15, 40, 9, .5, .5, .3, 3, 1, 1]))]
        out.append(_sample(f's{i}', gt, pred, [0.9 - 0.01 * i, rng.uniform(0.05, 0.6)],
                           drone=('m350', 'mavic3e')[i % 2],
                           lighting=('sunny', 'cloudy', 'night')[i % 3],
                           scene=('playground', 'campus')[(i // 8) % 2]))
    return out


def _metric(tmp_path, **kw):
    m = METRICS.build(dict(type='UAVMetric', out_dir=str(tmp_path),
                           table_row=dict(method='SRCF-UAV-test', backbone='R-18'), **kw))
    m.dataset_meta = dict(classes=('uav',))
    return m


def test_metric_matches_core_and_writes_json(tmp_path, monkeypatch):
    from srcf_uav.evaluation import uav_metric
    logged = []
    monkeypatch.setattr(uav_metric, 'print_log', lambda msg, logger=None: logged.append(msg))
    data = _dataset()
    m = _metric(tmp_path)
    m.process({}, data)
    out = m.evaluate(len(data))
    core = evaluate_class(
        {d['token']: SampleData(boxes_to_array(d['eval_ann_info']['gt_bboxes_3d']),
                                boxes_to_array(d['pred_instances_3d']['bboxes_3d']),
                                d['pred_instances_3d']['scores_3d'].numpy().astype(float))
         for d in data}, THRESHOLDS, 2.0, 0.1, 0.1)
    assert out['UAV/mAP'] == pytest.approx(core['mAP'])
    for k in ('ATE', 'ASE', 'AOE', 'AVE', 'AHE'):
        assert out[f'UAV/{k}'] == pytest.approx(core[k])
    assert 0 < out['UAV/mAP'] < 1
    report = json.loads((tmp_path / 'uav_metric.json').read_text())
    assert report['overall']['num_gt'] == 16 and report['overall']['num_samples'] == 16
    assert set(report['breakdown']) == {'drone_model', 'lighting', 'scene', 'range'}
    printed = '\n'.join(logged)
    assert 'SRCF-UAV-test' in printed and 'mAP(%)' in printed and '[lighting]' in printed


def test_nds_and_group_scores_by_hand(tmp_path):
    """Sunny: one GT, one prediction 0.3 m off in x, 0.4 m higher, yaw +0.2 rad,
    velocity 0.5 m/s off, same size: matched at every threshold, so mAP 1, ATE 0.3 (BEV),
    ASE 0, AOE 0.2, AVE 0.5, AHE 0.4, NDS (5 * 1 + 0.7 + 1 + 0.8 + 0.5 + 0.6) / 10 = 0.86.
    Night: one GT, one prediction 3 m off: matched only at 4 m, so mAP 1/4, and no TP
    within the 2 m TP threshold, so every TP error is 1."""
    data = [_sample('day', [[0, 10, 2, 0.4, 0.4, 0.2, 0.1, 1.0, 0.0]],
                    [[0.3, 10, 2.4, 0.4, 0.4, 0.2, 0.3, 1.0, 0.5]], [0.9], lighting='sunny'),
            _sample('night', [[5, 20, 3, 0.4, 0.4, 0.2, 0.0, 0.0, 0.0]],
                    [[8, 20, 3, 0.4, 0.4, 0.2, 0.0, 0.0, 0.0]], [0.8], lighting='night')]
    m = _metric(tmp_path)
    m.process({}, data)
    m.evaluate(len(data))
    rows = m.last_report['breakdown']['lighting']
    day, night = rows['sunny'], rows['night']
    assert day['mAP'] == pytest.approx(1.0)
    for k, v in dict(ATE=0.3, ASE=0.0, AOE=0.2, AVE=0.5, AHE=0.4).items():
        assert day[k] == pytest.approx(v, abs=1e-5), k
    assert day['NDS'] == pytest.approx(0.86, abs=1e-5)
    assert night['mAP'] == pytest.approx(0.25)
    assert all(night[k] == pytest.approx(1.0) for k in ('ATE', 'ASE', 'AOE', 'AVE', 'AHE'))
    assert night['NDS'] == pytest.approx(5 * 0.25 / 10)


def test_gravity_centre_from_bottom_centre():
    arr = boxes_to_array(_boxes([[1.0, 2.0, 3.0, 0.4, 0.5, 0.6, 0.1, 0.7, 0.8]]))
    np.testing.assert_allclose(arr[0], [1, 2, 3.3, 0.4, 0.5, 0.6, 0.1, 0.7, 0.8], atol=1e-6)


def test_breakdowns_add_up(tmp_path):
    data = _dataset(seed=1, n=24)
    far = [[0.0, 45.0, 2.0, 0.4, 0.4, 0.2, 0.0, 0.0, 0.0]]
    data.append(_sample('far', far, far, [0.5], lighting='night'))   # beyond the last band
    day_night = dict(key='lighting', groups=dict(daytime=['sunny', 'cloudy'], night=['night']))
    m = _metric(tmp_path, range_bands=(0, 10, 20, 30, 40),
                merged_breakdown=dict(day_night=day_night))
    m.process({}, data)
    m.evaluate(len(data))
    rep = m.last_report
    total = rep['overall']
    assert total['num_samples'] == 25 and total['num_gt'] == 25
    for group in ('drone_model', 'lighting', 'scene'):
        rows = rep['breakdown'][group].values()
        assert sum(r['num_samples'] for r in rows) == total['num_samples']
        assert sum(r['num_gt'] for r in rows) == total['num_gt']
        assert sum(r['num_pred'] for r in rows) == total['num_pred']
    assert set(rep['breakdown']['lighting']) == {'sunny', 'cloudy', 'night'}
    bands = rep['breakdown']['range']
    assert sum(r['num_gt'] for r in bands.values()) == total['num_gt']
    assert bands['outside']['num_gt'] == 1 and bands['outside']['mAP'] is None
    assert rep['breakdown']['day_night']['night']['num_samples'] == \
        rep['breakdown']['lighting']['night']['num_samples']
    assert sum(r['num_gt'] for r in rep['breakdown']['day_night'].values()) == total['num_gt']


def test_band_without_gt_has_no_scores(tmp_path):
    near = [[0.0, 5.0, 2.0, 0.4, 0.4, 0.2, 0.0, 0.0, 0.0]]
    m = _metric(tmp_path, range_bands=(0, 10, 20))
    m.process({}, [_sample('a', near, near, [0.9])])
    out = m.evaluate(1)
    band = m.last_report['breakdown']['range']['10-20m']
    assert band['num_gt'] == 0 and band['mAP'] is None and band['ATE'] is None
    assert 'UAV/range/10-20m/mAP' not in out
    assert out['UAV/range/0-10m/mAP'] == pytest.approx(1.0)


def test_repeated_tokens_stay_apart(tmp_path):
    near = [[0.0, 5.0, 2.0, 0.4, 0.4, 0.2, 0.0, 0.0, 0.0]]
    m = _metric(tmp_path)
    m.process({}, [_sample('same', near, near, [0.9]), _sample('same', near, [], [])])
    out = m.evaluate(2)
    assert m.last_report['overall']['num_gt'] == 2
    assert out['UAV/AP@4m'] < 1.0          # the second sample's GT is a miss, not lost


def test_range_filter_and_max_boxes(tmp_path):
    near = [[0.0, 10.0, 2.0, 0.4, 0.4, 0.2, 0.0, 0.0, 0.0]]
    far = [[0.0, 60.0, 2.0, 0.4, 0.4, 0.2, 0.0, 0.0, 0.0]]
    data = [_sample('a', near, near, [0.9]), _sample('b', far, [], [])]
    m = _metric(tmp_path, max_range=50.0)
    m.process({}, data)
    out = m.evaluate(2)
    assert out['UAV/mAP'] == pytest.approx(1.0)      # the far, missed GT is out of range
    assert m.last_report['overall']['out_of_range_gt'] == 1
    m2 = _metric(tmp_path)
    m2.process({}, data)
    assert m2.evaluate(2)['UAV/AP@4m'] < 1.0          # without the filter it is a miss
    # a duplicate beyond max_boxes_per_sample is dropped and counted
    dup = [_sample('a', near, near * 3, [0.9, 0.8, 0.7])]
    m3 = _metric(tmp_path, max_boxes_per_sample=1)
    m3.process({}, dup)
    m3.evaluate(1)
    assert m3.last_report['overall']['dropped_predictions'] == 2
    assert m3.last_report['overall']['num_pred'] == 1


def test_bad_input_errors(tmp_path):
    s = _sample('tokX', [], [], [])
    s['eval_ann_info'] = None
    m = _metric(tmp_path)
    with pytest.raises(KeyError, match='tokX.*eval_ann_info.*load_eval_anns'):
        m.process({}, [s])
    with pytest.raises(ValueError, match='breakdown'):
        _metric(tmp_path, breakdown=('weather',))
    with pytest.raises(ValueError, match='dist_mode'):
        _metric(tmp_path, dist_mode='2d')


def test_table_i_layout():
    row = dict(method='SRCF-UAV-tiny', modality='Img+Rad', backbone='R-50', mAP=0.832,
               ATE=0.317, ASE=0.298, AOE=1.09, AVE=1.03, AHE=0.212, NDS=0.5)
    lines = format_table_i([row]).splitlines()
    assert lines[0].split()[:4] == ['Methods', 'Modality', 'Backbone', 'mAP(%)']
    assert lines[2].split() == ['SRCF-UAV-tiny', 'Img+Rad', 'R-50', '83.20', '0.317', '0.298',
                                '1.090', '1.030', '0.212', '0.500']
