"""``NMSFreeBBoxCoder``: set predictions -> ``LiDARInstance3DBoxes`` without NMS (DETR3D).

Sigmoid class scores, the top ``max_num`` (query, class) pairs, an optional score
threshold and post-centre range, and the 10-D query space decoded by
``box_coding.query_to_lidar`` (box_dim 9, bottom centre, with velocity).

Optionally (``circle_nms_radius``, off by default as in SparseBEV) CenterPoint's BEV circle
NMS (mmdet3d's ``circle_nms``) per class: a model trained for minutes rather than 36 epochs
has not yet learnt, through its one-to-one matching, to score duplicates low, and several
near-equal boxes on one drone cap the precision (measured in the CPU config's comments).
"""
from typing import Optional, Sequence

import torch
from mmdet3d.models.layers import circle_nms
from mmdet3d.registry import TASK_UTILS
from mmdet3d.structures import LiDARInstance3DBoxes
from mmdet.models.task_modules import BaseBBoxCoder
from torch import Tensor

from .box_coding import BOX_DIM, query_to_lidar


@TASK_UTILS.register_module()
class NMSFreeBBoxCoder(BaseBBoxCoder):
    """Decode the last decoder layer's outputs of one sample.

    Args:
        pc_range (sequence of 6 float): normalisation range of the query centres.
        num_classes (int): C.
        max_num (int): keep the top ``max_num`` scores over all (query, class) pairs
            (SparseBEV: 300; capped by Q x C).
        score_threshold (float, optional): drop predictions scoring below it.
        post_center_range (sequence of 6 float, optional): drop predictions whose
            metric centre (geometric, x, y, z) is outside ``(x0, y0, z0, x1, y1, z1)``.
        circle_nms_radius (float, optional): BEV radius (m) of a circle NMS per class
            after the threshold (None: NMS-free).

    ``decode(cls_scores (Q, C) logits, bbox_preds (Q, 10))`` returns
    ``dict(bboxes=LiDARInstance3DBoxes (M, 9), scores (M,), labels (M,))`` sorted by
    descending score.
    """

    def __init__(self,
                 pc_range: Sequence[float],
                 num_classes: int = 1,
                 max_num: int = 300,
                 score_threshold: Optional[float] = None,
                 post_center_range: Optional[Sequence[float]] = None,
                 circle_nms_radius: Optional[float] = None,
                 **kwargs) -> None:
        super().__init__(**kwargs)
        self.pc_range = [float(v) for v in pc_range]
        self.num_classes = num_classes
        self.max_num = max_num
        self.score_threshold = score_threshold
        self.post_center_range = (None if post_center_range is None else
                                  [float(v) for v in post_center_range])
        self.circle_nms_radius = circle_nms_radius

    def encode(self, *args, **kwargs):
        raise NotImplementedError('targets are encoded by box_coding.lidar_to_query')

    def decode_single(self, cls_scores: Tensor, bbox_preds: Tensor) -> dict:
        num_queries, num_classes = cls_scores.shape
        max_num = min(self.max_num, num_queries * num_classes)
        # decoded in fp32: under bf16 autocast (the bf16 inference mode, `test_cfg.fp16`)
        # the head's outputs arrive in bf16, which numpy (the metric) cannot hold and whose
        # 8-bit mantissa would round close scores to ties
        cls_scores, bbox_preds = cls_scores.float(), bbox_preds.float()
        scores = cls_scores.sigmoid().reshape(-1)
        scores, index = scores.topk(max_num)          # sorted, descending
        labels = index % num_classes
        query_idx = torch.div(index, num_classes, rounding_mode='floor')
        boxes = query_to_lidar(bbox_preds[query_idx], self.pc_range)   # (M, 9)

        keep = torch.ones_like(scores, dtype=torch.bool)
        if self.score_threshold is not None:
            keep &= scores >= self.score_threshold
        if self.post_center_range is not None:
            pcr = boxes.new_tensor(self.post_center_range)
            centre = boxes[:, :3].clone()
            centre[:, 2] = centre[:, 2] + 0.5 * boxes[:, 5]  # bottom -> geometric centre
            keep &= ((centre >= pcr[:3]) & (centre <= pcr[3:])).all(dim=1)
        boxes, scores, labels = boxes[keep], scores[keep], labels[keep]
        query_idx = query_idx[keep]
        if self.circle_nms_radius is not None and scores.numel() > 1:
            kept = self._circle_nms(boxes, scores, labels)
            boxes, scores, labels, query_idx = \
                boxes[kept], scores[kept], labels[kept], query_idx[kept]
        return dict(bboxes=LiDARInstance3DBoxes(boxes, box_dim=BOX_DIM, origin=(0.5, 0.5, 0.0)),
                    scores=scores, labels=labels, query_index=query_idx)

    def _circle_nms(self, boxes: Tensor, scores: Tensor, labels: Tensor) -> Tensor:
        """Indices (descending score) that survive the per-class BEV circle NMS."""
        kept = []
        for c in labels.unique():
            idx = torch.nonzero(labels == c, as_tuple=False).squeeze(1)
            dets = torch.cat([boxes[idx, :2], scores[idx, None]], 1).detach().float()
            # mmdet3d's circle_nms compares squared BEV distances with its threshold
            keep = circle_nms(dets.cpu().numpy(), float(self.circle_nms_radius) ** 2,
                              post_max_size=idx.numel())
            kept.append(idx[torch.as_tensor(keep, dtype=torch.long, device=idx.device)])
        kept = torch.cat(kept)
        return kept[scores[kept].argsort(descending=True)]

    def decode(self, cls_scores: Tensor, bbox_preds: Tensor):
        """One sample ``(Q, C), (Q, 10)`` -> dict; a batch ``(B, Q, C), (B, Q, 10)`` ->
        list of dicts."""
        if cls_scores.dim() == 3:
            return [self.decode_single(c, b) for c, b in zip(cls_scores, bbox_preds)]
        return self.decode_single(cls_scores, bbox_preds)
