"""``QueryDenoising``: noisy GT queries beside the matching queries (DN-DETR / SparseBEV /
RaCFormer), training only.

Symbols: B samples, G groups (``num_groups``), M the batch's largest GT count, Q matching
queries, C feature channels, 10 = ``QUERY_DIM`` (the query space of ``box_coding``).

``forward(batch_gt_instances_3d)``: ``G`` copies of every GT box in the query space, the
centre moved by a uniform ``[-centre_noise, centre_noise]`` m per axis and the log sizes by
``[-size_noise, size_noise]``, yaw / velocity kept, feature = a learned class embedding.
The head puts them in front of its matching queries (``prepend``); the self-attention mask
(``attn_mask``) keeps each group to itself and hides all of them from the matching
queries (and the padding slots of samples with fewer GTs from everyone), so the matching
queries' outputs do not change; each denoising query is trained on its own GT (no
matching) by the head's focal + L1 losses on every layer (``SRCFUAVHead.dn_loss``).

Written here rather than taken from mmdet's ``CdnQueryGenerator``: that one noises 2D
``(cx, cy, w, h)`` boxes in inverse-sigmoid space with label flipping and contrastive
negatives; these are 10-dim 3D query boxes with metric centre noise.
"""
from typing import List, Optional, Sequence, Tuple

import torch
from mmdet3d.registry import MODELS
from mmengine.model import BaseModule
from mmengine.structures import InstanceData
from torch import Tensor, nn

from .box_coding import CENTER, COS, LOG_SIZE, QUERY_DIM, lidar_to_query

__all__ = ['QueryDenoising']

# normalised query centres stay this far inside (0, 1) (the decoder's inverse sigmoid)
_CENTRE_EPS = 1e-3


@MODELS.register_module()
class QueryDenoising(BaseModule):
    """Args:
        num_classes (int): classes of the class embedding.
        embed_dims (int): C.
        pc_range (6 floats): the query-centre normalisation range (the head's).
        num_groups (int): G >= 1 noisy copies of every GT.
        centre_noise (float): uniform centre noise per axis (m).
        size_noise (float): uniform log-size noise.
    """

    def __init__(self, num_classes: int, embed_dims: int, pc_range: Sequence[float],
                 num_groups: int, centre_noise: float, size_noise: float,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        if int(num_groups) < 1:
            raise ValueError(f'QueryDenoising: num_groups={num_groups} must be >= 1')
        if centre_noise < 0 or size_noise < 0:
            raise ValueError(f'QueryDenoising: centre_noise={centre_noise} and '
                             f'size_noise={size_noise} must be >= 0')
        self.num_classes = int(num_classes)
        self.num_groups = int(num_groups)
        self.centre_noise = float(centre_noise)
        self.size_noise = float(size_noise)
        self.pc_range = [float(v) for v in pc_range]
        self.embed = nn.Embedding(self.num_classes, embed_dims)

    def forward(self, batch_gt_instances_3d: List[InstanceData], device) -> Optional[dict]:
        """Noisy GT queries, group-major, or None when the batch has no GT.

        Returns:
            dict: ``query_bbox (B, G*M, 10)`` noisy, ``query_feat (B, G*M, C)``,
            ``target (B, G*M, 10)`` the clean GT (query space), ``labels (B, G*M)`` long,
            ``valid (B, G*M)`` bool (False = a padding slot).
        """
        q10 = []
        for gt in batch_gt_instances_3d:
            boxes = gt.bboxes_3d
            boxes = boxes.tensor if hasattr(boxes, 'tensor') else boxes
            boxes = boxes.to(device=device, dtype=torch.float32)
            q10.append(lidar_to_query(boxes, self.pc_range) if len(boxes)
                       else boxes.new_zeros(0, QUERY_DIM))
        M = max(q.shape[0] for q in q10)
        if M == 0:
            return None
        B, G = len(q10), self.num_groups
        clean = torch.zeros(B, M, QUERY_DIM, device=device)
        clean[..., COS] = 1.0                                 # a padding slot's yaw 0
        labels = torch.zeros(B, M, dtype=torch.long, device=device)
        valid = torch.zeros(B, M, dtype=torch.bool, device=device)
        for b, (q, gt) in enumerate(zip(q10, batch_gt_instances_3d)):
            clean[b, :len(q)] = q
            labels[b, :len(q)] = gt.labels_3d.to(device).long()
            valid[b, :len(q)] = True
        clean, labels, valid = (t.repeat(1, G, *[1] * (t.dim() - 2))
                                for t in (clean, labels, valid))
        pcr = torch.tensor(self.pc_range, device=device)
        extent = pcr[3:] - pcr[:3]
        noisy = clean.clone()
        centre = clean[..., CENTER]
        noisy[..., CENTER] = (centre + (torch.rand_like(centre) * 2 - 1) * self.centre_noise
                              / extent).clamp(_CENTRE_EPS, 1 - _CENTRE_EPS)
        size = clean[..., LOG_SIZE]
        noisy[..., LOG_SIZE] = size + (torch.rand_like(size) * 2 - 1) * self.size_noise
        return dict(query_bbox=noisy, query_feat=self.embed(labels), target=clean,
                    labels=labels, valid=valid)

    @staticmethod
    def attn_mask(valid: Tensor, num_groups: int, num_queries: int) -> Tensor:
        """``(B, G*M + Q, G*M + Q)`` bool, True = blocked (module docstring)."""
        B, GM = valid.shape
        M = GM // num_groups
        n = GM + num_queries
        group = torch.arange(GM, device=valid.device) // M
        mask = torch.zeros(B, n, n, dtype=torch.bool, device=valid.device)
        mask[:, :GM, :GM] = group[:, None] != group[None]       # other groups
        mask[:, GM:, :GM] = True                                # matching queries: no DN
        mask[:, :, :GM] |= ~valid[:, None, :]                   # padding slots
        eye = torch.eye(n, dtype=torch.bool, device=valid.device)
        return mask & ~eye                                      # a row never all blocked

    def prepend(self, dn: Optional[dict], query_bbox: Tensor, query_feat: Tensor
                ) -> Tuple[Tensor, Tensor, Optional[Tensor], int]:
        """The decoder's input: the DN queries (if any) before ``query_bbox (B, Q, 10)`` /
        ``query_feat (B, Q, C)``; returns ``(query_bbox, query_feat, attn_mask, num_dn)``."""
        if dn is None:
            return query_bbox, query_feat, None, 0
        num_dn = dn['query_bbox'].shape[1]
        mask = self.attn_mask(dn['valid'], self.num_groups, query_bbox.shape[1])
        return (torch.cat([dn['query_bbox'].to(query_bbox.dtype), query_bbox], 1),
                torch.cat([dn['query_feat'].to(query_feat.dtype), query_feat], 1),
                mask, num_dn)
