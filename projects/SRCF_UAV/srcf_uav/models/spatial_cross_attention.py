"""BEVFormer's spatial cross-attention (SCA): each BEV query reads the image features
around the projections of its pillar's z anchors (``shared/reference/baselines.md``
section 1).

Symbols: ``B`` batch, ``N`` cameras of one frame (1 here), ``Q`` BEV queries, ``D`` z
anchors per pillar, ``C`` embed dims, ``M`` heads, ``L`` image levels, ``P`` points per
head and level (``P / D`` per anchor), ``S = sum_l H_l W_l``.

``project_pillars`` projects the anchors with ``lidar2img`` and gives the normalised image
positions and ``bev_mask`` (in front of the camera and inside the image). The attention
(BEVFormer's ``MSDeformableAttention3D`` inside ``SpatialCrossAttention``) offsets ``P``
points per head and level, ``P / D`` around each anchor's projection, weights them
(softmax over ``L * P``) and samples with mmcv's deformable attention. A query's result
for a camera counts only where ``bev_mask`` has a hit among its anchors; the results
are averaged over the cameras hit, and a query that no camera sees gets no image term
(``output_proj(0)`` + residual). BEVFormer gathers the hit queries per camera to save
compute; here every query is computed and the misses are masked (the same result; the
grid is small).
"""
from typing import Optional, Sequence, Tuple

import torch
from mmdet3d.registry import MODELS
from mmengine.model import BaseModule, constant_init, xavier_init
from torch import Tensor, nn

from .temporal_self_attention import init_deform_offsets, ms_deform_attn

__all__ = ['SpatialCrossAttention', 'project_pillars']


def project_pillars(points: Tensor, lidar2img: Tensor, input_hw: Sequence[int],
                    eps: float = 1e-5) -> Tuple[Tensor, Tensor]:
    """Project pillar anchors into the images (BEVFormer's ``point_sampling``), in fp32
    also under autocast.

    Args:
        points: ``(Q, D, 3)`` metric anchors in the platform frame.
        lidar2img: ``(B, N, 4, 4)`` platform -> pixel (after augmentation).
        input_hw: ``(H, W)`` of the (padded) network input the features cover.
        eps: smallest camera depth counted as in front.

    Returns:
        ``uv (B, N, Q, D, 2)`` normalised ``(u / W, v / H)`` (anchors behind the camera
        at -1: outside, sampled as zeros), ``mask (B, N, Q, D)`` bool: in front and
        ``0 < u / W < 1``, ``0 < v / H < 1``.
    """
    with torch.autocast(lidar2img.device.type, enabled=False):
        pts = points.float()
        pts = torch.cat([pts, torch.ones_like(pts[..., :1])], dim=-1)       # (Q, D, 4)
        cam = torch.einsum('bnij,qdj->bnqdi', lidar2img.float(), pts)
        depth = cam[..., 2]
        front = depth > eps
        H, W = input_hw
        uv = cam[..., :2] / depth.clamp(min=eps)[..., None]
        uv = uv / uv.new_tensor([float(W), float(H)])
        inside = (uv > 0).all(-1) & (uv < 1).all(-1)
        # far outside / behind -> a fixed outside position (finite for grid_sample)
        uv = torch.where(front[..., None], uv.clamp(-1.0, 2.0), uv.new_full((), -1.0))
    return uv, front & inside


@MODELS.register_module()
class SpatialCrossAttention(BaseModule):
    """Spatial cross-attention of the BEV queries into the images (module docstring).

    Args:
        embed_dims (int): C.
        num_heads (int): M.
        num_levels (int): L image levels.
        num_points (int): P per head and level, a multiple of ``num_z_anchors``.
        num_z_anchors (int): D.
        dropout (float): on the output before the residual.
        im2col_step (int): the CUDA op's step.
    """

    def __init__(self,
                 embed_dims: int = 256,
                 num_heads: int = 8,
                 num_levels: int = 1,
                 num_points: int = 8,
                 num_z_anchors: int = 4,
                 dropout: float = 0.1,
                 im2col_step: int = 64,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        assert embed_dims % num_heads == 0, 'embed_dims must be divisible by num_heads'
        assert num_points % num_z_anchors == 0, 'num_points must be a multiple of D'
        self.embed_dims = embed_dims
        self.num_heads = num_heads
        self.num_levels = num_levels
        self.num_points = num_points
        self.num_z_anchors = num_z_anchors
        self.im2col_step = im2col_step
        n = num_heads * num_levels * num_points
        self.sampling_offsets = nn.Linear(embed_dims, n * 2)
        self.attention_weights = nn.Linear(embed_dims, n)
        self.value_proj = nn.Linear(embed_dims, embed_dims)
        self.output_proj = nn.Linear(embed_dims, embed_dims)
        self.dropout = nn.Dropout(dropout)

    def init_weights(self) -> None:
        init_deform_offsets(self.sampling_offsets, self.num_heads, self.num_levels,
                            self.num_points)
        constant_init(self.attention_weights, val=0.0, bias=0.0)
        xavier_init(self.value_proj, distribution='uniform', bias=0.0)
        xavier_init(self.output_proj, distribution='uniform', bias=0.0)
        self._is_init = True

    def forward(self, query: Tensor, value: Tensor, reference_points_cam: Tensor,
                bev_mask: Tensor, spatial_shapes: Tensor, level_start_index: Tensor,
                query_pos: Optional[Tensor] = None) -> Tensor:
        """Args:
            query: ``(B, Q, C)`` (also the residual).
            value: ``(B, N, S, C)`` flattened image levels of one frame.
            reference_points_cam: ``(B, N, Q, D, 2)`` from ``project_pillars``.
            bev_mask: ``(B, N, Q, D)`` bool.
            spatial_shapes: ``(L, 2)`` long ``(H_l, W_l)``; level_start_index ``(L,)``.
            query_pos: ``(B, Q, C)``.

        Returns:
            ``(B, Q, C)``.
        """
        B, Q, C = query.shape
        N = value.shape[1]
        M, L, P, D = self.num_heads, self.num_levels, self.num_points, self.num_z_anchors
        identity = query
        if query_pos is not None:
            query = query + query_pos
        q = query[:, None].expand(B, N, Q, C).reshape(B * N, Q, C)
        v = self.value_proj(value.flatten(0, 1)).view(B * N, -1, M, C // M)
        offsets = self.sampling_offsets(q).view(B * N, Q, M, L, P, 2)
        weights = self.attention_weights(q).view(B * N, Q, M, L * P).softmax(-1)
        weights = weights.view(B * N, Q, M, L, P)
        normaliser = torch.stack([spatial_shapes[..., 1], spatial_shapes[..., 0]], -1)
        offsets = offsets / normaliser[None, None, None, :, None, :]
        # point p = k * D + d sits around anchor d (BEVFormer's layout)
        offsets = offsets.view(B * N, Q, M, L, P // D, D, 2)
        ref = reference_points_cam.reshape(B * N, Q, D, 2).to(offsets.dtype)
        loc = (ref[:, :, None, None, None] + offsets).reshape(B * N, Q, M, L, P, 2)
        out = ms_deform_attn(v, spatial_shapes, level_start_index, loc, weights,
                             self.im2col_step).view(B, N, Q, C)
        hit = bev_mask.any(-1)                                         # (B, N, Q)
        out = (out * hit[..., None].to(out.dtype)).sum(1)
        count = hit.sum(1).clamp(min=1).to(out.dtype)                  # cameras hit
        return identity + self.dropout(self.output_proj(out / count[..., None]))
