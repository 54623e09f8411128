"""BEVFormer's BEV encoder (``shared/reference/baselines.md`` section 1), for one camera on
a static platform.

Symbols: ``B`` batch, ``N`` cameras of a frame, ``Q = bev_h * bev_w`` BEV queries (row
``i`` along y, column ``j`` along x, flattened ``i * bev_w + j``), ``D`` z anchors, ``C``
embed dims, ``L`` image levels.

The BEV queries are a dense grid over ``pc_range`` (x, y): a learned ``Embedding(Q, C)``
plus mmdet's ``LearnedPositionalEncoding`` (row + column embeddings). Each of the
``num_layers`` layers (``BEVFormerEncoderLayer``)::

    x = norm(TemporalSelfAttention(x, value=[prev_bev, bev_queries] or [x, x]))
    x = norm(SpatialCrossAttention(x, image features of this frame, pillar anchors))
    x = norm(FFN(x))

With history, the TSA value is ``[prev_bev, the encoder's input BEV queries]`` for every
layer (as the reference builds it once per frame); without, each layer's ``[x, x]``.
Pillars: each cell's centre at ``D`` heights evenly spread over ``z_range`` less
``z_anchor_margin`` at both ends (BEVFormer: ``linspace(0.5, Z - 0.5, 4)`` m over
z [-5, 3]: -4.5 .. 2.5 m; here a drone's heights with more anchors), projected with the
frame's ``lidar2img``. No CAN bus: the platform is static, so there is no ego-motion MLP
on the queries and no shift or rotation of ``prev_bev``. No camera embedding: with one
camera it would be a constant on the value, which the value projection's bias already is;
the level embeddings stay (the CPU config reads several FPN levels).
"""
import copy
from typing import List, Optional, Sequence

import torch
from mmcv.cnn.bricks.transformer import FFN
from mmdet3d.registry import MODELS
from mmdet.models.layers import LearnedPositionalEncoding
from mmengine.model import BaseModule, ModuleList
from torch import Tensor, nn

from .spatial_cross_attention import SpatialCrossAttention, project_pillars
from .temporal_self_attention import TemporalSelfAttention

__all__ = ['BEVFormerEncoder', 'BEVFormerEncoderLayer']


@MODELS.register_module()
class BEVFormerEncoderLayer(BaseModule):
    """TSA -> norm -> SCA -> norm -> FFN -> norm (post-norm, as BEVFormerLayer).

    Args:
        embed_dims (int): C.
        num_heads (int): heads of both attentions.
        num_levels (int): image levels of the SCA.
        num_z_anchors (int): D.
        tsa_points (int): TSA points per head and queue entry.
        sca_points (int): SCA points per head and level (a multiple of D).
        num_bev_queue (int): TSA value maps (2: previous BEV, current).
        ffn_hidden (int), dropout (float), ffn_drop (float).

    Hooks for subclasses (``RCMFusionEncoderLayer``): ``self_attn_type`` (the class of
    ``self.tsa``, built with the same arguments) and ``ffn_block`` (the part after the
    SCA; ``forward``'s extra keyword arguments go to it).
    """

    self_attn_type = TemporalSelfAttention

    def __init__(self,
                 embed_dims: int = 256,
                 num_heads: int = 8,
                 num_levels: int = 1,
                 num_z_anchors: int = 4,
                 tsa_points: int = 4,
                 sca_points: int = 8,
                 num_bev_queue: int = 2,
                 ffn_hidden: int = 512,
                 dropout: float = 0.1,
                 ffn_drop: float = 0.1,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        self.tsa = self.self_attn_type(embed_dims, num_heads, 1, tsa_points,
                                       num_bev_queue, dropout)
        self.sca = SpatialCrossAttention(embed_dims, num_heads, num_levels, sca_points,
                                         num_z_anchors, dropout)
        self.ffn = FFN(embed_dims=embed_dims, feedforward_channels=ffn_hidden, num_fcs=2,
                       ffn_drop=ffn_drop, act_cfg=dict(type='ReLU', inplace=True))
        self.norms = ModuleList([nn.LayerNorm(embed_dims) for _ in range(3)])

    def forward(self, query: Tensor, bev_pos: Tensor, ref_2d: Tensor, bev_shape: Tensor,
                tsa_value: Optional[Tensor], img_value: Tensor, img_shapes: Tensor,
                img_start: Tensor, ref_cam: Tensor, bev_mask: Tensor,
                **ffn_inputs) -> Tensor:
        """``query``/``bev_pos`` ``(B, Q, C)``, ``ref_2d (B, Q, 1, 2)``, ``bev_shape (1, 2)``,
        ``tsa_value (B, 2, Q, C)`` or None, ``img_value (B, N, S, C)``, ``img_shapes
        (L, 2)``, ``img_start (L,)``, ``ref_cam (B, N, Q, D, 2)``, ``bev_mask (B, N, Q, D)``
        -> ``(B, Q, C)``; ``ffn_inputs`` go to ``ffn_block`` (none here)."""
        query = self.norms[0](self.tsa(query, ref_2d, bev_shape, bev_shape.new_zeros(1),
                                       tsa_value, bev_pos))
        query = self.norms[1](self.sca(query, img_value, ref_cam, bev_mask, img_shapes,
                                       img_start, bev_pos))
        return self.ffn_block(query, **ffn_inputs)

    def ffn_block(self, query: Tensor) -> Tensor:
        """FFN (with its residual) -> norm: ``(B, Q, C) -> (B, Q, C)``."""
        return self.norms[2](self.ffn(query))


@MODELS.register_module()
class BEVFormerEncoder(BaseModule):
    """BEV queries + ``num_layers`` encoder layers over one frame (module docstring).

    Args:
        pc_range (6 floats): the BEV grid covers ``pc_range`` x and y.
        bev_h, bev_w (int): grid rows (along y) and columns (along x).
        embed_dims (int): C.
        num_layers (int): encoder layers.
        num_levels (int): image levels read by the SCA.
        num_z_anchors (int): D.
        z_range (2 floats, optional): heights the anchors span (default ``pc_range`` z).
        z_anchor_margin (float): anchors start / end this far inside ``z_range`` (m).
        layer_cfg (dict): ``BEVFormerEncoderLayer`` kwargs (``embed_dims``,
            ``num_levels``, ``num_z_anchors`` are filled in).

    ``layer_type`` (class attribute) is the layer class a subclass may swap
    (``RCMFusionEncoder``); ``forward``'s extra keyword arguments go to every layer.
    """

    layer_type = BEVFormerEncoderLayer

    def __init__(self,
                 pc_range: Sequence[float],
                 bev_h: int,
                 bev_w: int,
                 embed_dims: int = 256,
                 num_layers: int = 3,
                 num_levels: int = 1,
                 num_z_anchors: int = 4,
                 z_range: Optional[Sequence[float]] = None,
                 z_anchor_margin: float = 0.5,
                 layer_cfg: Optional[dict] = None,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        self.pc_range = [float(v) for v in pc_range]
        assert len(self.pc_range) == 6, 'pc_range needs 6 values'
        assert embed_dims % 2 == 0, 'the positional encoding splits C into rows / columns'
        self.bev_h, self.bev_w = bev_h, bev_w
        self.embed_dims = embed_dims
        self.num_levels = num_levels
        self.bev_embedding = nn.Embedding(bev_h * bev_w, embed_dims)
        self.positional_encoding = LearnedPositionalEncoding(embed_dims // 2, bev_h, bev_w)
        self.level_embeds = nn.Parameter(torch.zeros(num_levels, embed_dims))
        cfg = dict(layer_cfg or {})
        cfg.pop('type', None)
        cfg.update(embed_dims=embed_dims, num_levels=num_levels, num_z_anchors=num_z_anchors)
        self.layers = ModuleList([self.layer_type(**copy.deepcopy(cfg))
                                  for _ in range(num_layers)])

        x0, y0, z0, x1, y1, z1 = self.pc_range
        za, zb = (z0, z1) if z_range is None else (float(z_range[0]), float(z_range[1]))
        assert zb - za > 2 * z_anchor_margin, 'z_range shorter than its margins'
        xs = x0 + (torch.arange(bev_w, dtype=torch.float32) + 0.5) * (x1 - x0) / bev_w
        ys = y0 + (torch.arange(bev_h, dtype=torch.float32) + 0.5) * (y1 - y0) / bev_h
        zs = torch.linspace(za + z_anchor_margin, zb - z_anchor_margin, num_z_anchors)
        yy, xx = torch.meshgrid(ys, xs, indexing='ij')                 # (bev_h, bev_w)
        xy = torch.stack([xx, yy], -1).reshape(-1, 2)                  # (Q, 2)
        pillars = torch.cat([xy[:, None].expand(-1, num_z_anchors, 2),
                             zs[None, :, None].expand(xy.shape[0], -1, 1)], -1)
        self.register_buffer('pillars', pillars, persistent=False)    # (Q, D, 3) metric
        ref_2d = (xy - xy.new_tensor([x0, y0])) / xy.new_tensor([x1 - x0, y1 - y0])
        self.register_buffer('ref_2d', ref_2d, persistent=False)      # (Q, 2) in [0, 1]

    def init_weights(self) -> None:
        super().init_weights()
        nn.init.normal_(self.level_embeds)

    @property
    def num_queries(self) -> int:
        return self.bev_h * self.bev_w

    def forward(self, mlvl_feats: List[Tensor], lidar2img: Tensor, input_hw: Sequence[int],
                prev_bev: Optional[Tensor] = None, **layer_inputs) -> Tensor:
        """BEV features of one frame.

        Args:
            mlvl_feats: per level ``(B, N, C, H_l, W_l)`` (the first ``num_levels`` used).
            lidar2img: ``(B, N, 4, 4)`` of this frame's images.
            input_hw: ``(H, W)`` of the padded network input.
            prev_bev: ``(B, Q, C)`` the previous frame's BEV, or None.
            **layer_inputs: handed to every layer (a subclass's layer inputs).

        Returns:
            ``(B, Q, C)`` BEV features.
        """
        feats = mlvl_feats[:self.num_levels]
        B = feats[0].shape[0]
        dtype, device = feats[0].dtype, feats[0].device
        bev_query = self.bev_embedding.weight.to(dtype)[None].expand(B, -1, -1)
        mask = torch.zeros(B, self.bev_h, self.bev_w, device=device)
        bev_pos = self.positional_encoding(mask).to(dtype).flatten(2).transpose(1, 2)

        img_value = torch.cat([f.flatten(3).transpose(2, 3) + self.level_embeds[lvl].to(dtype)
                               for lvl, f in enumerate(feats)], dim=2)   # (B, N, S, C)
        img_shapes = torch.as_tensor([f.shape[-2:] for f in feats], dtype=torch.long,
                                     device=device)
        img_start = torch.cat([img_shapes.new_zeros(1),
                               (img_shapes[:, 0] * img_shapes[:, 1]).cumsum(0)[:-1]])
        ref_cam, bev_mask = project_pillars(self.pillars, lidar2img, input_hw)
        ref_2d = self.ref_2d.to(dtype)[None, :, None].expand(B, -1, 1, -1)
        bev_shape = torch.as_tensor([[self.bev_h, self.bev_w]], dtype=torch.long,
                                    device=device)
        # the reference's value with history: [prev_bev, the input BEV queries]
        tsa_value = None if prev_bev is None else torch.stack(
            [prev_bev.to(dtype), bev_query], dim=1)
        x = bev_query
        for layer in self.layers:
            x = layer(x, bev_pos, ref_2d, bev_shape, tsa_value, img_value, img_shapes,
                      img_start, ref_cam, bev_mask, **layer_inputs)
        return x
