"""PolarHungarianAssigner3D: the ThetaL1 (wrapped azimuth) term of RaCFormer's cost."""
import math

import torch

PCR = (-36.0, 0.0, -2.0, 36.0, 36.0, 16.0)


def _assigner(w=3.0):
    from mmdet3d.registry import TASK_UTILS

    import srcf_uav.models  # noqa: F401
    return TASK_UTILS.build(dict(type='PolarHungarianAssigner3D', theta_cost_weight=w,
                                 pc_range=PCR, origin=(0.0, 0.0),
                                 cls_cost=dict(type='mmdet.FocalLossCost', weight=2.0),
                                 reg_cost_weight=0.25))


def _reg(xy):
    """Metric (x, y) -> the head's regression vectors (centre relative to pc_range min)."""
    xy = torch.as_tensor(xy, dtype=torch.float32)
    out = torch.zeros(xy.shape[0], 10)
    out[:, 0] = xy[:, 0] - PCR[0]
    out[:, 1] = xy[:, 1] - PCR[1]
    return out


def test_theta_cost_is_the_wrapped_azimuth_difference():
    a = _assigner()
    # azimuths 179 and -179 deg about the origin: 2 deg apart, not 358
    p = _reg([[-10 * math.cos(math.radians(1)), 10 * math.sin(math.radians(1))]])
    g = _reg([[-10 * math.cos(math.radians(1)), -10 * math.sin(math.radians(1))]])
    l1 = 0.25 * float((p - g).abs().sum())
    cost = float(a._reg_cost(p, g))
    assert abs(cost - l1 - 3.0 * math.radians(2)) < 1e-4


def test_theta_cost_decides_between_equal_l1_costs():
    """Two predictions 2 m from the GT at (0, 10) in L1: the one on the GT's ray (radially
    off) wins over the sideways one; without the theta term the tie goes to query 0."""
    gt = _reg([[0.0, 10.0]])
    pred = _reg([[2.0, 10.0], [0.0, 12.0]])          # sideways, radial
    cls = torch.zeros(2, 1)
    labels = torch.zeros(1, dtype=torch.long)
    res = _assigner(3.0).assign(pred, cls, gt, labels)
    assert res.gt_inds.tolist() == [0, 1]
    res = _assigner(0.0).assign(pred, cls, gt, labels)
    assert res.gt_inds.tolist() == [1, 0]
