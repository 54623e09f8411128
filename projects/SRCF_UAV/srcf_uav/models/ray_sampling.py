"""RaCFormer's ray-distributed sampling, in the image and in a BEV.

A query's sampling points are spread along its *ray*: the horizontal line from the
camera centre ``C`` through the query centre ``c`` (the polar ray of RaCFormer, here from
the camera instead of the ego centre), ``u = (c - C)_xy / ||(c - C)_xy||``. Ray point ``k``
of ``R`` is shifted radially by ``s_k * r`` with ``s_k`` uniform over ``[-1, 1]`` (both
ends; ``s = 0`` for one point) and the radius ``r`` (m) given per decoder layer (RaCFormer:
shrinking from layer to layer), so a query sees evidence at the depths around its own.

* ``RaySpatialTemporalSampling``: the project's ``SpatialTemporalSampling`` (G groups x P
  box-relative offsets, warped to every frame, projected, sampled on every level) with
  each offset point copied to the R ray points: ``P x R`` points per group (the level
  weights are per point, ``G * P * R * L``). Only ``sampling_points`` differs; the radius
  and the ray come with the call (``forward(..., ray_dir=, ray_radius=)``).
* ``RayBEVSampling``: RaCFormer's ``BEVSampling`` on one BEV map ``(B, C, Y, X)`` over
  ``pc_range``'s (x, y): per head ``P`` learnt BEV offsets (m, ``offset_range`` x tanh)
  each at the R ray points, softmax weights over the ``P * R`` points, bilinear sampling by
  mmcv's ``multi_scale_deformable_attn_pytorch`` (one level), output projection.

Symbols: ``B`` batch, ``Q`` queries, ``C`` channels, ``G`` groups, ``H`` heads, ``P``
offsets, ``R`` ray points, ``L`` FPN levels, ``V`` images, ``Y x X`` BEV cells.
"""
from typing import Optional, Sequence

import torch
from mmcv.ops.multi_scale_deform_attn import multi_scale_deformable_attn_pytorch
from mmdet3d.registry import MODELS
from mmengine.model import BaseModule
from torch import Tensor, nn

from .spatial_temporal_sampling import SpatialTemporalSampling

__all__ = ['RaySpatialTemporalSampling', 'RayBEVSampling', 'ray_directions', 'ray_shifts']


def ray_directions(centers: Tensor, cam_centre: Tensor, eps: float = 1e-6) -> Tensor:
    """Horizontal unit rays ``(B, Q, 3)`` (z = 0) from ``cam_centre (B, 3)`` through the
    metric ``centers (B, Q, 3)``."""
    d = centers[..., :2] - cam_centre[:, None, :2].to(centers.dtype)
    d = d / d.norm(dim=-1, keepdim=True).clamp(min=eps)
    return torch.cat([d, torch.zeros_like(d[..., :1])], -1)


def ray_shifts(num_ray_points: int, device=None, dtype=torch.float32) -> Tensor:
    """``s_k (R,)``: uniform over [-1, 1] (both ends), ``[0]`` for one point."""
    if num_ray_points == 1:
        return torch.zeros(1, device=device, dtype=dtype)
    return torch.linspace(-1.0, 1.0, num_ray_points, device=device, dtype=dtype)


@MODELS.register_module()
class RaySpatialTemporalSampling(SpatialTemporalSampling):
    """Args:
        embed_dims (int): C.
        num_groups (int): G.
        num_points (int): P box-relative offsets per group.
        num_ray_points (int): R copies of each along the ray.
        num_levels (int): L.
        offset_init_range (float), eps (float): as ``SpatialTemporalSampling``.

    The sampled output has ``V * P * R`` points per group (``AdaptiveMixing``'s
    ``in_points``); ``num_points`` of the parent is ``P * R``.
    """

    def __init__(self,
                 embed_dims: int = 256,
                 num_groups: int = 4,
                 num_points: int = 4,
                 num_ray_points: int = 3,
                 num_levels: int = 4,
                 offset_init_range: float = 0.5,
                 eps: float = 1e-5,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(embed_dims, num_groups, num_points * num_ray_points, num_levels,
                         offset_init_range, eps, init_cfg)
        self.num_offsets = num_points
        self.num_ray_points = num_ray_points
        # one learnt offset per (group, point); the ray copies share it
        self.sampling_offset = nn.Linear(embed_dims, num_groups * num_points * 3)
        self._ray = None

    def sampling_points(self, query_feat: Tensor, centers: Tensor, sizes: Tensor,
                        yaw: Tensor) -> Tensor:
        """``(B, Q, G, P * R, 3)``: the parent's box-relative points, each shifted to the R
        ray points (point-major: ``p * R + k``)."""
        assert self._ray is not None, 'call forward with ray_dir and ray_radius'
        ray_dir, radius = self._ray
        P, R = self.num_offsets, self.num_ray_points
        self.num_points = P                      # the parent's view uses num_points
        try:
            pts = super().sampling_points(query_feat, centers, sizes, yaw)  # (B,Q,G,P,3)
        finally:
            self.num_points = P * R
        s = ray_shifts(R, pts.device, pts.dtype) * float(radius)             # (R,)
        shift = s[:, None] * ray_dir[:, :, None, None, None, :].to(pts.dtype)  # B,Q,1,1,R,3
        pts = pts[:, :, :, :, None, :] + shift
        return pts.flatten(3, 4)

    def forward(self, query_feat: Tensor, centers: Tensor, sizes: Tensor, yaw: Tensor,
                velocity: Tensor, mlvl_feats, lidar2img: Tensor, time_diff: Tensor,
                pad_shape: Sequence[int], ray_dir: Tensor = None, ray_radius: float = 0.0,
                return_aux: bool = False):
        """As ``SpatialTemporalSampling.forward`` plus ``ray_dir (B, Q, 3)`` (unit) and
        ``ray_radius`` (m). Returns ``(B, Q, G, V * P * R, C / G)``."""
        assert ray_dir is not None, 'ray_dir (B, Q, 3) is required'
        self._ray = (ray_dir, ray_radius)
        try:
            return super().forward(query_feat, centers, sizes, yaw, velocity, mlvl_feats,
                                   lidar2img, time_diff, pad_shape, return_aux)
        finally:
            self._ray = None


@MODELS.register_module()
class RayBEVSampling(BaseModule):
    """Args:
        embed_dims (int): C of the queries and of the output.
        bev_channels (int): channels of the BEV map (divisible by ``num_heads``).
        num_heads (int): H.
        num_points (int): P learnt offsets per head.
        num_ray_points (int): R ray points per offset.
        pc_range (6 floats): the BEV map covers its (x, y).
        offset_range (float): max |offset| (m) per axis (``offset_range * tanh``).
    """

    def __init__(self,
                 embed_dims: int = 256,
                 bev_channels: int = 256,
                 num_heads: int = 4,
                 num_points: int = 4,
                 num_ray_points: int = 5,
                 pc_range: Sequence[float] = (-36.0, 0.0, -2.0, 36.0, 36.0, 16.0),
                 offset_range: float = 2.0,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        assert bev_channels % num_heads == 0, 'bev_channels must be divisible by num_heads'
        self.embed_dims, self.bev_channels = embed_dims, bev_channels
        self.num_heads, self.num_points, self.num_ray_points = num_heads, num_points, \
            num_ray_points
        self.pc_range = [float(v) for v in pc_range]
        self.offset_range = float(offset_range)
        self.sampling_offset = nn.Linear(embed_dims, num_heads * num_points * 2)
        self.attn_weight = nn.Linear(embed_dims, num_heads * num_points * num_ray_points)
        self.out_proj = nn.Linear(bev_channels, embed_dims)

    def init_weights(self) -> None:
        nn.init.zeros_(self.sampling_offset.weight)
        nn.init.uniform_(self.sampling_offset.bias, -1.0, 1.0)
        nn.init.zeros_(self.attn_weight.weight)
        nn.init.zeros_(self.attn_weight.bias)
        self._is_init = True

    def sampling_locations(self, query_feat: Tensor, centers: Tensor, ray_dir: Tensor,
                           ray_radius: float) -> Tensor:
        """Metric BEV points ``(B, Q, H, P * R, 2)`` (point-major ``p * R + k``)."""
        B, Q = centers.shape[:2]
        H, P, R = self.num_heads, self.num_points, self.num_ray_points
        off = self.sampling_offset(query_feat).view(B, Q, H, P, 1, 2).tanh() * \
            self.offset_range
        s = ray_shifts(R, centers.device, centers.dtype) * float(ray_radius)
        shift = s[:, None] * ray_dir[:, :, None, None, None, :2].to(centers.dtype)
        pts = centers[:, :, None, None, None, :2] + off + shift            # (B,Q,H,P,R,2)
        return pts.flatten(3, 4)

    def forward(self, query_feat: Tensor, centers: Tensor, ray_dir: Tensor,
                ray_radius: float, bev: Tensor) -> Tensor:
        """Args:
            query_feat (Tensor): (B, Q, C).
            centers (Tensor): (B, Q, 3) metric.
            ray_dir (Tensor): (B, Q, 3) unit horizontal rays.
            ray_radius (float): m.
            bev (Tensor): (B, C_bev, Y, X), cell ``[iy, ix]`` centred at
                ``(x_min + (ix + 0.5) * dx, y_min + (iy + 0.5) * dy)``.

        Returns:
            Tensor: (B, Q, C); points outside the map read zeros.
        """
        B, Q = centers.shape[:2]
        Hh, P, R = self.num_heads, self.num_points, self.num_ray_points
        Cb, Y, X = bev.shape[1:]
        pts = self.sampling_locations(query_feat, centers, ray_dir, ray_radius)
        x0, y0, x1, y1 = self.pc_range[0], self.pc_range[1], self.pc_range[3], \
            self.pc_range[4]
        loc = torch.stack([(pts[..., 0] - x0) / (x1 - x0), (pts[..., 1] - y0) / (y1 - y0)],
                          -1)                                          # (B,Q,H,PR,2) [0,1]
        w = self.attn_weight(query_feat).view(B, Q, Hh, 1, P * R).softmax(-1)
        value = bev.flatten(2).transpose(1, 2).reshape(B, Y * X, Hh, Cb // Hh)
        shapes = torch.tensor([[Y, X]], device=bev.device, dtype=torch.long)
        out = multi_scale_deformable_attn_pytorch(
            value, shapes, loc[:, :, :, None].to(value.dtype), w.to(value.dtype))
        return self.out_proj(out)                                      # (B, Q, C)
