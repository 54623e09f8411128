"""Spatial-temporal sampling (SparseBEV, SRCF-UAV section III-C), pure PyTorch.

Per query: ``G`` groups x ``P`` points ``offset = Linear(C -> G*P*3)(query)``; the 3D points
are ``centre + R(yaw) (size * offset)`` (size = (x_size, y_size, z_size) = (l, w, h)).
For every image ``v`` of the sample (``V = frames x cameras``, key frame first, any V) the
points are moved to that image's time, ``xy -= velocity * (t_key - t_v)``, projected with
the image's ``lidar2img``, normalised by the padded network input size and sampled
bilinearly (``F.grid_sample``, ``align_corners=False``, zero padding) on every FPN level:
one batched call per level over all ``B * V * G`` (image, group) pairs, each group
sampling its own ``C/G`` channel slice. The levels are mixed with softmax weights
``Linear(C -> G*P*L)`` (per group and point, shared over images). Points behind the
camera or outside the image give zero features.

Unlike SparseBEV (which picks one camera per point and assumes 6 cameras) every point is
sampled in every image, so the output has ``V * P`` points per group.
"""
from typing import List, Optional, Sequence

import torch
import torch.nn.functional as F
from mmengine.model import BaseModule
from torch import Tensor, nn

from mmdet3d.registry import MODELS

__all__ = ['SpatialTemporalSampling']


@MODELS.register_module()
class SpatialTemporalSampling(BaseModule):
    """Args:
        embed_dims (int): C (divisible by ``num_groups``).
        num_groups (int): G.
        num_points (int): P per group (and per image).
        num_levels (int): FPN levels L.
        offset_init_range (float): offsets start as a query-independent uniform
            ``[-r, r]`` box (in box sizes; SparseBEV 0.5), weight zero.
        eps (float): minimal depth in front of the camera.
    """

    def __init__(self,
                 embed_dims: int = 256,
                 num_groups: int = 4,
                 num_points: int = 8,
                 num_levels: int = 4,
                 offset_init_range: float = 0.5,
                 eps: float = 1e-5,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        assert embed_dims % num_groups == 0, 'embed_dims must be divisible by num_groups'
        self.embed_dims = embed_dims
        self.num_groups = num_groups
        self.num_points = num_points
        self.num_levels = num_levels
        self.offset_init_range = offset_init_range
        self.eps = eps
        self.sampling_offset = nn.Linear(embed_dims, num_groups * num_points * 3)
        self.level_weight = nn.Linear(embed_dims, num_groups * num_points * num_levels)

    def init_weights(self) -> None:
        nn.init.zeros_(self.sampling_offset.weight)
        nn.init.uniform_(self.sampling_offset.bias, -self.offset_init_range,
                         self.offset_init_range)
        self._is_init = True

    # ------------------------------------------------------------------ parts
    def sampling_points(self, query_feat: Tensor, centers: Tensor, sizes: Tensor,
                        yaw: Tensor) -> Tensor:
        """3D points ``(B, Q, G, P, 3)`` at the key time.

        ``centers (B, Q, 3)`` metric, ``sizes (B, Q, 3)`` = (x_size, y_size, z_size) in the
        box frame, ``yaw (B, Q)`` counter-clockwise from +x.
        """
        B, Q = centers.shape[:2]
        G, P = self.num_groups, self.num_points
        off = self.sampling_offset(query_feat).view(B, Q, G, P, 3)
        off = off * sizes[:, :, None, None, :]
        cos, sin = yaw.cos()[:, :, None, None], yaw.sin()[:, :, None, None]
        x = off[..., 0] * cos - off[..., 1] * sin
        y = off[..., 0] * sin + off[..., 1] * cos
        off = torch.stack([x, y, off[..., 2]], dim=-1)
        return centers[:, :, None, None, :] + off

    def level_weights(self, query_feat: Tensor) -> Tensor:
        """Softmax level weights ``(B, Q, G, P, L)`` (sum to 1 over L)."""
        B, Q = query_feat.shape[:2]
        w = self.level_weight(query_feat).view(B, Q, self.num_groups, self.num_points,
                                               self.num_levels)
        return w.softmax(dim=-1)

    def project(self, points: Tensor, velocity: Tensor, lidar2img: Tensor,
                time_diff: Tensor, pad_shape: Sequence[int]):
        """Warp and project the points into every image.

        Args:
            points (Tensor): (B, Q, G, P, 3) at the key time.
            velocity (Tensor): (B, Q, 2) m/s (vx, vy).
            lidar2img (Tensor): (B, V, 4, 4).
            time_diff (Tensor): (B, V) ``t_key - t_v`` seconds (>= 0 for history).
            pad_shape: (H, W) of the padded network input.

        Returns:
            grid (Tensor): (B, V, G, Q, P, 2) in [-1, 1] (``grid_sample`` convention;
            invalid points moved to -2), valid (Tensor): (B, V, G, Q, P) bool.
        """
        H, W = float(pad_shape[0]), float(pad_shape[1])
        pts = points.permute(0, 2, 1, 3, 4)                          # (B, G, Q, P, 3)
        dxy = velocity[:, None, None, :, None, :] * \
            time_diff[:, :, None, None, None, None].to(points.dtype)  # (B, V, 1, Q, 1, 2)
        xy = pts[:, None, ..., :2] - dxy                             # (B, V, G, Q, P, 2)
        z = pts[:, None, ..., 2:].expand(xy.shape[:-1] + (1,))
        pts = torch.cat([xy, z], dim=-1)                              # (B, V, G, Q, P, 3)
        # in fp32 also under bf16 autocast: bf16's 8-bit mantissa on fx ~ 500 px moves the
        # projected points by pixels (a bf16-trained detector then learnt no boxes)
        dtype = torch.promote_types(points.dtype, torch.float32)    # fp32, or fp64 (tests)
        with torch.autocast(points.device.type, enabled=False):
            pts = pts.to(dtype)
            l2i = lidar2img.to(dtype)
            cam = torch.einsum('bvij,bvgqpj->bvgqpi', l2i[..., :3, :3], pts) + \
                l2i[:, :, None, None, None, :3, 3]
        depth = cam[..., 2]
        uv = cam[..., :2] / depth.clamp(min=self.eps).unsqueeze(-1)
        u, v = uv[..., 0] / W, uv[..., 1] / H
        valid = (depth > self.eps) & (u > 0) & (u < 1) & (v > 0) & (v < 1)
        grid = torch.stack([u, v], dim=-1) * 2 - 1
        grid = torch.where(valid.unsqueeze(-1), grid, grid.new_full((), -2.0))
        return grid, valid

    # ------------------------------------------------------------------ forward
    def forward(self, query_feat: Tensor, centers: Tensor, sizes: Tensor, yaw: Tensor,
                velocity: Tensor, mlvl_feats: List[Tensor], lidar2img: Tensor,
                time_diff: Tensor, pad_shape: Sequence[int], return_aux: bool = False):
        """Args:
            query_feat (Tensor): (B, Q, C).
            centers, sizes, yaw, velocity: see ``sampling_points`` / ``project``.
            mlvl_feats (list[Tensor]): L levels ``(B, V, C, H_l, W_l)`` covering the padded
                input (``H_l = H / stride_l``).
            lidar2img (Tensor): (B, V, 4, 4); time_diff (Tensor): (B, V); pad_shape (H, W).
            return_aux (bool): also return a dict ``points``, ``grid``, ``valid``,
                ``level_weights`` (for tests / visualisation).

        Returns:
            Tensor: (B, Q, G, V*P, C/G), image-major along the point axis (v * P + p).
        """
        assert len(mlvl_feats) == self.num_levels, \
            f'expected {self.num_levels} feature levels, got {len(mlvl_feats)}'
        B, Q = query_feat.shape[:2]
        G, P = self.num_groups, self.num_points
        V = lidar2img.shape[1]
        Cg = self.embed_dims // G

        points = self.sampling_points(query_feat, centers, sizes, yaw)
        grid, valid = self.project(points, velocity, lidar2img, time_diff, pad_shape)
        grid = grid.reshape(B * V * G, Q, P, 2)
        lw = self.level_weights(query_feat).permute(0, 2, 4, 1, 3)   # (B, G, L, Q, P)
        # level weight x validity per (image, group, level, query, point): masking here
        # costs a pass over the small weights instead of over the sampled features
        wv = lw[:, None] * valid[:, :, :, None].to(lw.dtype)         # (B, V, G, L, Q, P)

        out = None
        for lvl, feat in enumerate(mlvl_feats):
            assert feat.shape[:3] == (B, V, self.embed_dims), \
                f'level {lvl}: expected (B={B}, V={V}, C={self.embed_dims}, H, W), ' \
                f'got {tuple(feat.shape)}'
            Hl, Wl = feat.shape[-2:]
            value = feat.reshape(B * V * G, Cg, Hl, Wl)
            s = F.grid_sample(value, grid, mode='bilinear', padding_mode='zeros',
                              align_corners=False)                    # (BVG, Cg, Q, P)
            s = s.view(B, V, G, Cg, Q, P)
            w = wv[:, :, :, lvl, None]                                # (B, V, G, 1, Q, P)
            out = s.mul_(w) if out is None else out.addcmul_(s, w)    # (B, V, G, Cg, Q, P)
        out = out.permute(0, 4, 2, 1, 5, 3).reshape(B, Q, G, V * P, Cg)
        if return_aux:
            return out, dict(points=points, grid=grid.view(B, V, G, Q, P, 2), valid=valid,
                             level_weights=lw.permute(0, 3, 1, 4, 2))
        return out
