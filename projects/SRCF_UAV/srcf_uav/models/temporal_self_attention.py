"""BEVFormer's temporal self-attention (TSA): deformable attention of the BEV queries
into the previous BEV and into themselves (``shared/reference/baselines.md`` section 1).

Symbols: ``B`` batch, ``Q = bev_h * bev_w`` BEV queries, ``C`` embed dims, ``T``
``num_bev_queue`` (2: previous BEV, current), ``M`` heads, ``L`` levels (1: the BEV),
``P`` points.

Per query, offsets and weights come from ``concat(prev_bev, query + pos)`` (``T * C``
in); every head samples ``P`` points around the query's own BEV cell in each of the
``T`` value maps ``[prev_bev, current]`` (softmax over ``L * P`` per map), and the ``T``
results are averaged. Without history the value is ``[query, query]``.

Static platform: the previous BEV is not shifted or rotated (BEVFormer aligns it by the
CAN-bus ego motion; our sensor rig does not move), so the reference points of both maps
are the cells' own centres. Batches: the offsets use each sample's own previous BEV (the
reference's ``value[:bs]`` takes the first ``bs`` rows of the ``(bs * T)``-stacked value,
which mixes samples and frames when ``bs > 1``, BEVFormer issue #96).
"""
import math
from typing import Optional

import torch
from mmcv.ops.multi_scale_deform_attn import (MultiScaleDeformableAttnFunction,
                                              multi_scale_deformable_attn_pytorch)
from mmdet3d.registry import MODELS
from mmengine.model import BaseModule, constant_init, xavier_init
from torch import Tensor, nn

__all__ = ['TemporalSelfAttention', 'ms_deform_attn', 'init_deform_offsets']


# the value dtypes mmcv's CUDA deformable-attention kernel dispatches on
MMCV_CUDA_DTYPES = (torch.float32, torch.float64, torch.float16)


def ms_deform_attn(value: Tensor, spatial_shapes: Tensor, level_start_index: Tensor,
                   sampling_locations: Tensor, attention_weights: Tensor,
                   im2col_step: int = 64) -> Tensor:
    """mmcv's multi-scale deformable attention, dispatched as mmcv's
    ``MultiScaleDeformableAttention`` does: the CUDA op for CUDA tensors, else its PyTorch
    (``grid_sample``) version.

    Args:
        value: ``(B', S, M, C / M)``, ``S = sum_l H_l W_l``.
        spatial_shapes: ``(L, 2)`` long ``(H_l, W_l)``; level_start_index ``(L,)``.
        sampling_locations: ``(B', Q, M, L, P, 2)`` normalised ``(x, y)`` in [0, 1].
        attention_weights: ``(B', Q, M, L, P)``.

    Returns:
        ``(B', Q, C)``.
    """
    if value.is_cuda:
        # mmcv 2.1's CUDA kernel has fp32 / fp64 / fp16 paths and none for bf16 (bf16
        # autocast hands it a bf16 value): that case runs in fp32 and casts back
        dtype = value.dtype if value.dtype in MMCV_CUDA_DTYPES else torch.float32
        out = MultiScaleDeformableAttnFunction.apply(
            value.to(dtype), spatial_shapes, level_start_index, sampling_locations.to(dtype),
            attention_weights.to(dtype), im2col_step)
        return out.to(value.dtype)
    return multi_scale_deformable_attn_pytorch(value, spatial_shapes, sampling_locations,
                                               attention_weights)


def init_deform_offsets(linear: nn.Linear, num_heads: int, num_maps: int,
                        num_points: int) -> None:
    """mmcv's / BEVFormer's offset initialisation: zero weights, the bias a ring of
    ``num_heads`` directions, point ``i`` at distance ``i + 1`` (cells), the same for each of
    ``num_maps`` (levels x queue entries). Bias layout ``(M, num_maps, P, 2)``."""
    constant_init(linear, 0.0)
    thetas = torch.arange(num_heads, dtype=torch.float32) * (2.0 * math.pi / num_heads)
    grid = torch.stack([thetas.cos(), thetas.sin()], -1)
    grid = grid / grid.abs().max(-1, keepdim=True)[0]
    grid = grid.view(num_heads, 1, 1, 2).repeat(1, num_maps, num_points, 1)
    grid = grid * torch.arange(1, num_points + 1, dtype=torch.float32).view(1, 1, -1, 1)
    linear.bias.data.copy_(grid.view(-1))


@MODELS.register_module()
class TemporalSelfAttention(BaseModule):
    """Temporal self-attention of the BEV queries (module docstring).

    Args:
        embed_dims (int): C.
        num_heads (int): M.
        num_levels (int): L (BEV levels; BEVFormer uses 1).
        num_points (int): P per head, level and queue entry.
        num_bev_queue (int): T, value maps (history entries + the current queries).
        dropout (float): on the output before the residual.
        im2col_step (int): the CUDA op's step.
    """

    def __init__(self,
                 embed_dims: int = 256,
                 num_heads: int = 8,
                 num_levels: int = 1,
                 num_points: int = 4,
                 num_bev_queue: int = 2,
                 dropout: float = 0.1,
                 im2col_step: int = 64,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        assert embed_dims % num_heads == 0, 'embed_dims must be divisible by num_heads'
        assert num_bev_queue >= 2, 'the value is [history..., current]: T >= 2'
        self.embed_dims = embed_dims
        self.num_heads = num_heads
        self.num_levels = num_levels
        self.num_points = num_points
        self.num_bev_queue = num_bev_queue
        self.im2col_step = im2col_step
        n = num_bev_queue * num_heads * num_levels * num_points
        self.sampling_offsets = nn.Linear(embed_dims * num_bev_queue, n * 2)
        self.attention_weights = nn.Linear(embed_dims * num_bev_queue, n)
        self.value_proj = nn.Linear(embed_dims, embed_dims)
        self.output_proj = nn.Linear(embed_dims, embed_dims)
        self.dropout = nn.Dropout(dropout)

    def init_weights(self) -> None:
        init_deform_offsets(self.sampling_offsets, self.num_heads,
                            self.num_bev_queue * self.num_levels, self.num_points)
        constant_init(self.attention_weights, val=0.0, bias=0.0)
        xavier_init(self.value_proj, distribution='uniform', bias=0.0)
        xavier_init(self.output_proj, distribution='uniform', bias=0.0)
        self._is_init = True

    def forward(self, query: Tensor, reference_points: Tensor, spatial_shapes: Tensor,
                level_start_index: Tensor, value: Optional[Tensor] = None,
                query_pos: Optional[Tensor] = None) -> Tensor:
        """Args:
            query: ``(B, Q, C)`` BEV queries (also the residual).
            reference_points: ``(B, Q, L, 2)`` normalised ``(x, y)`` cell centres (the same
                for every queue entry: no ego motion).
            spatial_shapes: ``(L, 2)`` long ``(bev_h, bev_w)``; level_start_index ``(L,)``.
            value: ``(B, T, Q, C)`` ``[prev_bev, current]``; None = ``[query] * T``.
            query_pos: ``(B, Q, C)`` BEV positional embedding.

        Returns:
            ``(B, Q, C)``: ``query + dropout(output_proj(mean_T(sampled)))``.
        """
        B, Q, C = query.shape
        T, M, L, P = self.num_bev_queue, self.num_heads, self.num_levels, self.num_points
        identity = query
        if value is None:
            value = query[:, None].expand(B, T, Q, C)
        assert value.shape[1] == T, f'value needs {T} maps, got {value.shape[1]}'
        if query_pos is not None:
            query = query + query_pos
        # offsets / weights from [history entries..., query + pos] per sample
        q_cat = torch.cat([value[:, t] for t in range(T - 1)] + [query], dim=-1)
        v = self.value_proj(value.reshape(B * T, Q, C)).view(B * T, Q, M, C // M)
        offsets = self.sampling_offsets(q_cat).view(B, Q, M, T, L, P, 2)
        offsets = offsets.permute(0, 3, 1, 2, 4, 5, 6).reshape(B * T, Q, M, L, P, 2)
        weights = self.attention_weights(q_cat).view(B, Q, M, T, L * P).softmax(-1)
        weights = weights.view(B, Q, M, T, L, P).permute(0, 3, 1, 2, 4, 5)
        weights = weights.reshape(B * T, Q, M, L, P)
        normaliser = torch.stack([spatial_shapes[..., 1], spatial_shapes[..., 0]], -1)
        ref = reference_points[:, None].expand(B, T, *reference_points.shape[1:])
        ref = ref.reshape(B * T, Q, L, 2)
        loc = ref[:, :, None, :, None, :] + offsets / normaliser[None, None, None, :, None, :]
        out = ms_deform_attn(v, spatial_shapes, level_start_index, loc, weights,
                             self.im2col_step)                        # (B*T, Q, C)
        out = out.view(B, T, Q, C).mean(1)
        return identity + self.dropout(self.output_proj(out))
