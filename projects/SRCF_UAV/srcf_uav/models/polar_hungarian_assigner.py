"""``PolarHungarianAssigner3D``: RaCFormer's matching cost with the azimuth term.

cost = ``UAVHungarianAssigner3D``'s (focal class cost + L1 box cost) +
``theta_cost_weight * |wrap(theta_pred - theta_gt)|`` (ThetaL1), the BEV azimuth about
``origin`` wrapped into [-pi, pi) by mmdet3d's ``limit_period``. The head hands the
assigner its regression vectors, whose first two components are the centre in metres
relative to ``pc_range``'s minimum (``SRCFUAVHead(metric_centre=True)``): ``x = reg_x +
x_min``. ``origin`` is the camera's position (a static platform: a config constant, not
per sample as RaCFormer's ego centre is).
"""
import math
from typing import Sequence

import torch
from mmdet3d.registry import TASK_UTILS
from mmdet3d.structures import limit_period
from torch import Tensor

from .hungarian_assigner import UAVHungarianAssigner3D

__all__ = ['PolarHungarianAssigner3D']


@TASK_UTILS.register_module()
class PolarHungarianAssigner3D(UAVHungarianAssigner3D):
    """Args (besides ``UAVHungarianAssigner3D``'s):
        theta_cost_weight (float): weight of ThetaL1 (RaCFormer 3.0).
        pc_range (6 floats): the head's range (restores the metric centre).
        origin (2 floats): (x, y) m of the azimuth's origin (the camera).
    """

    def __init__(self, theta_cost_weight: float = 3.0,
                 pc_range: Sequence[float] = (-36.0, 0.0, -2.0, 36.0, 36.0, 16.0),
                 origin: Sequence[float] = (0.0, 0.0), **kwargs) -> None:
        super().__init__(**kwargs)
        self.theta_cost_weight = float(theta_cost_weight)
        self.xy_min = (float(pc_range[0]), float(pc_range[1]))
        self.origin = (float(origin[0]), float(origin[1]))

    def azimuth(self, reg: Tensor) -> Tensor:
        """Azimuth (rad) of the centres of regression vectors ``(N, >=2)``."""
        x = reg[:, 0] + self.xy_min[0] - self.origin[0]
        y = reg[:, 1] + self.xy_min[1] - self.origin[1]
        return torch.atan2(y, x)

    def _reg_cost(self, bbox_pred: Tensor, gt_bboxes: Tensor) -> Tensor:
        cost = super()._reg_cost(bbox_pred, gt_bboxes)
        diff = self.azimuth(bbox_pred)[:, None] - self.azimuth(gt_bboxes)[None]
        theta = limit_period(diff, offset=0.5, period=2 * math.pi).abs()
        return cost + self.theta_cost_weight * theta
