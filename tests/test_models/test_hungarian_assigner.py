"""UAVHungarianAssigner3D: hand-checked matchings."""
import itertools

import numpy as np
import torch
from mmdet3d.registry import TASK_UTILS

import srcf_uav.models  # noqa: F401  (registers the modules)
from srcf_uav.models.hungarian_assigner import UAVHungarianAssigner3D


def _reg_only(**kw):
    # class cost weight 0: the matching is decided by the L1 box cost alone
    return UAVHungarianAssigner3D(cls_cost=dict(type='mmdet.FocalLossCost', weight=0.0),
                                  reg_cost_weight=1.0, **kw)


def test_builds_from_registry():
    a = TASK_UTILS.build(dict(type='UAVHungarianAssigner3D',
                              cls_cost=dict(type='mmdet.FocalLossCost', weight=2.0),
                              reg_cost_weight=0.25))
    assert isinstance(a, UAVHungarianAssigner3D)


def test_optimal_assignment_3x2():
    # 3 queries, 2 GTs, 1-D boxes (put in column 0 of 10-D vectors). L1 costs:
    #            gt0(0.0) gt1(1.0)
    # q0 (0.4)     0.4      0.6
    # q1 (0.9)     0.9      0.1
    # q2 (0.1)     0.1      0.9
    # (greedy matching finds the optimum here too: test_beats_greedy is the case where it
    # does not)
    pred = torch.zeros(3, 10)
    gt = torch.zeros(2, 10)
    pred[:, 0] = torch.tensor([0.45, 0.05, 0.5])
    gt[:, 0] = torch.tensor([0.0, 1.0])
    cls = torch.zeros(3, 1)
    res = _reg_only().assign(pred, cls, gt, torch.zeros(2, dtype=torch.long))
    cost = (pred[:, None, 0] - gt[None, :, 0]).abs().numpy()
    best = min(((cost[p[0], 0] + cost[p[1], 1]), p)
               for p in itertools.permutations(range(3), 2))
    q_for_gt0, q_for_gt1 = best[1]
    expect = np.zeros(3, np.int64)
    expect[q_for_gt0], expect[q_for_gt1] = 1, 2
    assert res.gt_inds.tolist() == expect.tolist() == [0, 1, 2]
    assert res.num_gts == 2
    assert res.labels.tolist() == [-1, 0, 0]


def test_beats_greedy():
    # 2-D boxes in columns 0, 1 of 10-D vectors; L1 costs (hand-computed):
    #               gt0 (1, 0)  gt1 (0, 2)
    # q0 (0, 0)         1           2
    # q1 (3, 0)         2           5
    # q2 (50, 50)      99          98
    # Smallest-cost-first greedy (and greedy per GT in order) takes q0 -> gt0 (1), then
    # q1 -> gt1 (5): total 6. The optimum is q0 -> gt1, q1 -> gt0: total 4.
    pred = torch.zeros(3, 10)
    pred[:, :2] = torch.tensor([[0., 0.], [3., 0.], [50., 50.]])
    gt = torch.zeros(2, 10)
    gt[:, :2] = torch.tensor([[1., 0.], [0., 2.]])
    res = _reg_only().assign(pred, torch.zeros(3, 1), gt, torch.zeros(2, dtype=torch.long))
    assert res.gt_inds.tolist() == [2, 1, 0]
    assert res.max_overlaps.tolist() == [1.0, 1.0, 0.0]


def test_class_cost_and_velocity_matter():
    # identical positions: the class cost picks the confident query for the GT
    pred = torch.zeros(2, 10)
    gt = torch.zeros(1, 10)
    cls = torch.tensor([[-5.0], [5.0]])
    a = UAVHungarianAssigner3D(reg_cost_weight=0.25)
    assert a.assign(pred, cls, gt, torch.zeros(1, dtype=torch.long)).gt_inds.tolist() == [0, 1]
    # identical classes and positions: the velocity (last components) decides
    pred[1, 8] = 3.0
    gt[0, 8] = 3.0
    res = _reg_only().assign(pred, torch.zeros(2, 1), gt, torch.zeros(1, dtype=torch.long))
    assert res.gt_inds.tolist() == [0, 1]
    # ... unless reg_dims cuts it off (then the tie goes to either; cost must be equal)
    a8 = _reg_only(reg_dims=8)
    assert torch.allclose(a8._reg_cost(pred, gt)[0], a8._reg_cost(pred, gt)[1])


def test_zero_gt():
    res = UAVHungarianAssigner3D().assign(torch.rand(5, 10), torch.rand(5, 1),
                                          torch.zeros(0, 10), torch.zeros(0, dtype=torch.long))
    assert res.num_gts == 0
    assert res.gt_inds.tolist() == [0] * 5
    assert res.labels.tolist() == [-1] * 5


def test_more_gt_than_queries():
    pred = torch.zeros(2, 10)
    pred[:, 0] = torch.tensor([0.0, 1.0])
    gt = torch.zeros(3, 10)
    gt[:, 0] = torch.tensor([1.1, 5.0, -0.1])
    res = _reg_only().assign(pred, torch.zeros(2, 1), gt, torch.tensor([0, 0, 0]))
    # q0 -> gt2 (-0.1), q1 -> gt0 (1.1); gt1 unmatched
    assert res.gt_inds.tolist() == [3, 1]
    assert res.num_gts == 3


def test_nan_predictions_do_not_crash():
    pred = torch.full((3, 10), float('nan'))
    res = UAVHungarianAssigner3D().assign(pred, torch.zeros(3, 1), torch.zeros(1, 10),
                                          torch.zeros(1, dtype=torch.long))
    assert (res.gt_inds > 0).sum() == 1
