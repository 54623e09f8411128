"""``RadarObjectness``: a learnt per-point drone score of the radar points (our addition).

Issue #12's lever: the top detection of a trained SRCF-UAV-cpu comes from a radar query,
and in its poor runs the classifier ranks a clutter radar query (a bird, a person, a
sidelobe) above the drone's (``tools/query_sources.py``). The paper selects "high-confidence
radar points"; the radar's own confidence (rcs, or SNR) is an echo strength, which a small
drone loses against strong clutter. This module learns the confidence instead: a small MLP
on each encoded point, ``(B, N, C) -> (B, N)`` logits, trained with a sigmoid focal loss
(mmdet's ``FocalLoss``) on every real point, positive where the point lies within
``pos_radius`` of a GT box centre of its sample. Every real point is a labelled example
in every sample (the decoder's set loss has one positive per drone), so the score learns
in the minutes a CPU run has.

``RadarImageQueryInit(radar_objectness=...)`` ranks the radar queries by it
(``radar_rank='learned'``) and hands the selected points' detached scores to the queries'
features (``objectness_embed``, last layer zero at start).

Symbols: B batch, N radar points (padded), C feature width, G GT boxes of a sample.
"""
from typing import Dict, List, Optional, Sequence

import torch
import torch.nn as nn
from mmdet3d.registry import MODELS
from mmengine.model import BaseModule
from torch import Tensor

__all__ = ['RadarObjectness']


@MODELS.register_module()
class RadarObjectness(BaseModule):
    """Per-point drone logits of the encoded radar points (see the module docstring).

    Args:
        embed_dims (int): C of ``RadarFeatures.feats``.
        hidden_dims (Sequence[int]): widths of the hidden Linear-ReLU layers.
        pos_radius (float): m; a real point within this distance of a GT box's gravity
            centre is a positive.
        loss (dict): sigmoid classification loss config (``mmdet.FocalLoss``), averaged
            over the positives (at least 1).
    """

    def __init__(self,
                 embed_dims: int = 256,
                 hidden_dims: Sequence[int] = (64,),
                 pos_radius: float = 1.0,
                 loss: dict = dict(type='mmdet.FocalLoss', use_sigmoid=True, gamma=2.0,
                                   alpha=0.25, loss_weight=1.0),
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        if pos_radius <= 0:
            raise ValueError(f'RadarObjectness: pos_radius must be > 0, got {pos_radius}')
        self.pos_radius = float(pos_radius)
        layers, dims = [], [embed_dims, *hidden_dims]
        for d_in, d_out in zip(dims[:-1], dims[1:]):
            layers += [nn.Linear(d_in, d_out), nn.ReLU(inplace=True)]
        layers.append(nn.Linear(dims[-1], 1))
        self.mlp = nn.Sequential(*layers)
        self.loss_cls = MODELS.build(loss)
        assert getattr(self.loss_cls, 'use_sigmoid', True), 'sigmoid classification only'

    def forward(self, feats: Tensor) -> Tensor:
        """``feats (B, N, C)`` -> logits ``(B, N)`` (padding rows included; mask them)."""
        return self.mlp(feats).squeeze(-1)

    def targets(self, xyz: Tensor, mask: Tensor, gt_centres: List[Tensor]) -> Tensor:
        """``(B, N)`` float 1 / 0: a real point within ``pos_radius`` of a GT centre.

        Args:
            xyz (Tensor): (B, N, 3) point positions (m).
            mask (Tensor): (B, N) bool, real points.
            gt_centres (list[Tensor]): per sample ``(G, 3)`` box gravity centres (m).
        """
        out = torch.zeros(mask.shape, dtype=torch.float32, device=xyz.device)
        for b, centres in enumerate(gt_centres):
            if centres.numel() == 0:
                continue
            dist = torch.cdist(xyz[b].float(), centres.to(xyz.device).float())  # (N, G)
            out[b] = (dist.min(dim=1).values <= self.pos_radius).float()
        return out * mask.float()

    def loss(self, logits: Tensor, xyz: Tensor, mask: Tensor,
             gt_centres: List[Tensor]) -> Dict[str, Tensor]:
        """Focal loss over the real points (padding has weight 0), fp32.

        Returns:
            dict(loss_radar_obj=Tensor): 0 (with a gradient) when no sample has points.
        """
        target = self.targets(xyz, mask, gt_centres)
        weight = mask.float().reshape(-1)
        num_pos = max(float(target.sum()), 1.0)
        # mmdet's FocalLoss takes class indices: 0 = drone (the one class), 1 = background
        labels = torch.where(target.reshape(-1) > 0, 0, 1).long()
        loss = self.loss_cls(logits.float().reshape(-1, 1), labels, weight,
                             avg_factor=num_pos)
        return dict(loss_radar_obj=loss)
