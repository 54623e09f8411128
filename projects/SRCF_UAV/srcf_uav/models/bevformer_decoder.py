"""BEVFormer's detection decoder: deformable DETR layers reading the BEV
(``shared/reference/baselines.md`` section 1).

Symbols: ``B`` batch, ``Q`` object queries, ``C`` embed dims, ``Q_bev = bev_h * bev_w``.

Queries: a learned ``Embedding(Q, 2C)`` split into the positional and the content part;
reference points ``sigmoid(Linear(C -> 3)(pos))`` (normalised centre over ``pc_range``).
Each of the L layers is mmdet's ``DeformableDetrTransformerDecoderLayer`` (MHSA -> norm ->
mmcv ``MultiScaleDeformableAttention`` on the single-level BEV at the reference's (x, y)
-> norm -> FFN -> norm), followed by its own cls branch ((Linear-LN-ReLU) x 2 + Linear)
and reg branch ((Linear-ReLU) x 2 + Linear(10)). Iterative box refinement, in the query
space of ``box_coding``::

    centre_n = sigmoid(delta[0:3] + logit(reference))    the next layer's reference, detached
    rest     = delta[3:10]                               log w, log l, log h, sin, cos, vx, vy

(BEVFormer refines the centre the same way and predicts sizes, yaw and m/s velocity
directly; its box layout differs, the operations do not.)
"""
import copy
from typing import List, Optional, Sequence, Tuple

import numpy as np
import torch
from mmdet3d.registry import MODELS
from mmdet.models.layers import DeformableDetrTransformerDecoderLayer, inverse_sigmoid
from mmengine.model import BaseModule, ModuleList, xavier_init
from torch import Tensor, nn

from .srcf_uav_decoder import mlp_branch

__all__ = ['BEVFormerDecoder']


@MODELS.register_module()
class BEVFormerDecoder(BaseModule):
    """Object queries, L deformable DETR layers on the BEV, per-layer branches.

    Args:
        num_query (int): Q.
        num_layers (int): L.
        embed_dims (int): C.
        num_classes (int): classification outputs.
        num_heads (int): heads of the self- and the cross-attention.
        num_points (int): cross-attention points per head (one BEV level).
        ffn_hidden (int), dropout (float), ffn_drop (float).
        num_cls_fcs, num_reg_fcs (int): hidden blocks of the branches.
        code_size (int): box outputs (10, the query space).
        cls_prior_prob (float): initial class probability (focal-loss bias init).
    """

    def __init__(self,
                 num_query: int = 900,
                 num_layers: int = 6,
                 embed_dims: int = 256,
                 num_classes: int = 1,
                 num_heads: int = 8,
                 num_points: int = 4,
                 ffn_hidden: int = 512,
                 dropout: float = 0.1,
                 ffn_drop: float = 0.1,
                 num_cls_fcs: int = 2,
                 num_reg_fcs: int = 2,
                 code_size: int = 10,
                 cls_prior_prob: float = 0.01,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        assert code_size == 10, 'the query space is 10-D (docs/model_design.md)'
        self.num_query = num_query
        self.num_layers = num_layers
        self.embed_dims = embed_dims
        self.cls_prior_prob = cls_prior_prob
        self.query_embedding = nn.Embedding(num_query, 2 * embed_dims)
        self.reference_points = nn.Linear(embed_dims, 3)
        layer_cfg = dict(
            self_attn_cfg=dict(embed_dims=embed_dims, num_heads=num_heads, dropout=dropout,
                               batch_first=True),
            cross_attn_cfg=dict(embed_dims=embed_dims, num_heads=num_heads, num_levels=1,
                                num_points=num_points, dropout=dropout, batch_first=True),
            ffn_cfg=dict(embed_dims=embed_dims, feedforward_channels=ffn_hidden, num_fcs=2,
                         ffn_drop=ffn_drop, act_cfg=dict(type='ReLU', inplace=True)))
        self.layers = ModuleList([DeformableDetrTransformerDecoderLayer(
            **copy.deepcopy(layer_cfg)) for _ in range(num_layers)])
        self.cls_branches = ModuleList([mlp_branch(embed_dims, num_classes, num_cls_fcs, True)
                                        for _ in range(num_layers)])
        self.reg_branches = ModuleList([mlp_branch(embed_dims, code_size, num_reg_fcs, False)
                                        for _ in range(num_layers)])

    def init_weights(self) -> None:
        super().init_weights()
        xavier_init(self.reference_points, distribution='uniform', bias=0.0)
        p = self.cls_prior_prob
        for branch in self.cls_branches:
            nn.init.constant_(branch[-1].bias, float(-np.log((1 - p) / p)))

    def forward(self, bev: Tensor, bev_hw: Sequence[int], return_query: bool = False
                ) -> Tuple[List[Tensor], ...]:
        """Args:
            bev: ``(B, Q_bev, C)`` BEV features, row-major ``(bev_h, bev_w)``.
            bev_hw: ``(bev_h, bev_w)``.
            return_query: also return the last layer's query features (RCM-Fusion's
                instance-level refinement reads them).

        Returns:
            per layer ``cls_scores (B, Q, classes)`` and ``bbox_preds (B, Q, 10)``
            (and, with ``return_query``, the last layer's ``query (B, Q, C)``).
        """
        B = bev.shape[0]
        query_pos, query = torch.split(self.query_embedding.weight.to(bev.dtype),
                                       self.embed_dims, dim=1)
        query_pos = query_pos[None].expand(B, -1, -1)
        query = query[None].expand(B, -1, -1)
        reference = self.reference_points(query_pos).sigmoid()          # (B, Q, 3)
        spatial_shapes = torch.as_tensor([list(bev_hw)], dtype=torch.long,
                                         device=bev.device)
        level_start_index = spatial_shapes.new_zeros(1)
        cls_scores, bbox_preds = [], []
        for layer, cls_branch, reg_branch in zip(self.layers, self.cls_branches,
                                                 self.reg_branches):
            query = layer(query, value=bev, query_pos=query_pos,
                          reference_points=reference[..., None, :2],
                          spatial_shapes=spatial_shapes,
                          level_start_index=level_start_index)
            delta = reg_branch(query)
            centre = torch.sigmoid(delta[..., :3] + inverse_sigmoid(reference))
            cls_scores.append(cls_branch(query))
            bbox_preds.append(torch.cat([centre, delta[..., 3:]], dim=-1))
            reference = centre.detach()
        if return_query:
            return cls_scores, bbox_preds, query
        return cls_scores, bbox_preds
