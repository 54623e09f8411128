"""``UAVHungarianAssigner3D``: one-to-one matching of queries to GT boxes (SparseBEV / DETR3D).

cost = w_cls * focal class cost (mmdet's ``FocalLossCost``) + w_reg * L1 box cost, both
between the predictions of one sample and its GT; the box cost is computed on the 10-D
regression vectors the head hands in (velocity included), optionally weighted per
component; ``scipy.optimize.linear_sum_assignment`` solves the matching.
"""
from typing import Optional, Sequence

import numpy as np
import torch
from mmdet.models.task_modules.assigners import AssignResult, BaseAssigner
from mmengine.structures import InstanceData
from scipy.optimize import linear_sum_assignment
from torch import Tensor

from mmdet3d.registry import TASK_UTILS


@TASK_UTILS.register_module()
class UAVHungarianAssigner3D(BaseAssigner):
    """Hungarian matching between queries and GT boxes.

    Args:
        cls_cost (dict): config of the class cost, built from ``TASK_UTILS``; default
            ``mmdet.FocalLossCost`` (alpha 0.25, gamma 2) with weight 2.0 (SparseBEV).
        reg_cost_weight (float): weight of the L1 box cost (SparseBEV: 0.25).
        reg_code_weights (sequence of float, optional): per-component weights of the L1
            cost (``None``: all ones).
        reg_dims (int, optional): use only the first ``reg_dims`` components of the box
            vectors in the cost (``None``: all; 10 includes the velocity).

    ``assign(bbox_pred (Q, D), cls_pred (Q, C) logits, gt_bboxes (G, D), gt_labels (G,))``
    returns an mmdet ``AssignResult`` with ``gt_inds`` (0 = background, i + 1 = GT i),
    ``labels`` (-1 for background) and ``max_overlaps`` (1 matched, 0 else). Queries beyond
    the number of GTs stay background; with more GTs than queries only ``Q`` GTs are
    matched (the cheapest assignment of the rectangular problem).
    """

    def __init__(self,
                 cls_cost: dict = dict(type='mmdet.FocalLossCost', weight=2.0),
                 reg_cost_weight: float = 0.25,
                 reg_code_weights: Optional[Sequence[float]] = None,
                 reg_dims: Optional[int] = None) -> None:
        self.cls_cost = TASK_UTILS.build(cls_cost)
        self.reg_cost_weight = float(reg_cost_weight)
        self.reg_code_weights = (None if reg_code_weights is None else
                                 [float(w) for w in reg_code_weights])
        self.reg_dims = reg_dims

    def _reg_cost(self, bbox_pred: Tensor, gt_bboxes: Tensor) -> Tensor:
        if self.reg_dims is not None:
            bbox_pred = bbox_pred[:, :self.reg_dims]
            gt_bboxes = gt_bboxes[:, :self.reg_dims]
        if self.reg_code_weights is not None:
            w = bbox_pred.new_tensor(self.reg_code_weights[:bbox_pred.shape[-1]])
            bbox_pred = bbox_pred * w
            gt_bboxes = gt_bboxes * w
        return torch.cdist(bbox_pred, gt_bboxes, p=1) * self.reg_cost_weight

    @torch.no_grad()
    def assign(self,
               bbox_pred: Tensor,
               cls_pred: Tensor,
               gt_bboxes: Tensor,
               gt_labels: Tensor,
               **kwargs) -> AssignResult:
        num_gts, num_queries = gt_bboxes.size(0), bbox_pred.size(0)
        device = bbox_pred.device
        gt_inds = torch.zeros(num_queries, dtype=torch.long, device=device)
        labels = torch.full((num_queries,), -1, dtype=torch.long, device=device)
        max_overlaps = bbox_pred.new_zeros(num_queries)
        if num_gts == 0 or num_queries == 0:
            return AssignResult(num_gts, gt_inds, max_overlaps, labels=labels)

        cls_cost = self.cls_cost(InstanceData(scores=cls_pred.float()),
                                 InstanceData(labels=gt_labels.long()))
        reg_cost = self._reg_cost(bbox_pred.float(), gt_bboxes.float())
        cost = (cls_cost + reg_cost).detach().cpu().numpy()
        # guard the solver against inf / nan from degenerate predictions
        cost = np.nan_to_num(cost, nan=1e8, posinf=1e8, neginf=-1e8)
        rows, cols = linear_sum_assignment(cost)
        rows = torch.from_numpy(rows).long().to(device)
        cols = torch.from_numpy(cols).long().to(device)
        gt_inds[rows] = cols + 1
        labels[rows] = gt_labels.long()[cols]
        max_overlaps[rows] = 1.0
        return AssignResult(num_gts, gt_inds, max_overlaps, labels=labels)
