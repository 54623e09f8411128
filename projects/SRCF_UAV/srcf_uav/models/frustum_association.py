"""Frustum association of radar points to detected objects (CenterFusion, Nabati & Qi,
WACV 2021; ``shared/reference/baselines.md`` section 2), written from its description.

1. Pillars: each radar point becomes an axis-aligned 3D box of ``pillar_size``, here
   CENTRED on the point (the drone flies: CenterFusion stands the pillar on the ground,
   its bottom at the point, which would put a drone's pillar above the drone); its 8
   corners are projected with the key view's ``lidar2img`` to a 2D extent.
2. Matching: a point belongs to an object when its pillar's 2D extent overlaps the
   object's 2D box and its camera depth ``d`` is within ``dist_thresh`` of the object's
   depth ``d_hat``, ``0 < d``, ``|d - d_hat| < dist_thresh``; the nearest such point (in
   depth) is the match. ``dist_thresh`` is half the camera-depth extent of the object's
   3D box corners, ``(max - min) / 2`` (x (1 + ``frustum_expansion_ratio``)).
3. Painting: the matched point's 3 values fill the central ``box_ratio`` x box region of a
   feature-resolution map (B, 3, H, W), nearer objects over farther ones.

Channels (our TI radar measures the radial velocity v_r only): ``depth / depth_norm``,
``v_r * u_x``, ``v_r * u_y`` with ``u`` the unit line of sight from the radar origin to the
point: the radial velocity *vector* in the platform's x / y axes. That is what
CenterFusion's vx / vz are (nuScenes radar velocities are the radial velocity vector, which
it rotates to the camera's x / z), and the x / y axes are those of the velocity head.
The matching is done per point rather than on CenterFusion's rasterised pillar-depth image
(the same test without the raster's occlusion of farther pillars by nearer ones).

Symbols: B batch, N radar points (padded), M objects per sample (padded), H x W feature
map, s_x / s_y its stride in input pixels.
"""
from typing import Dict, Sequence

import torch
from mmdet3d.registry import MODELS
from mmengine.model import BaseModule
from torch import Tensor

from .ray_utils import project_points

_INF = float('inf')


def half_depth_extent(corner_depths: Tensor) -> Tensor:
    """``(..., 8)`` camera depths of a box's corners -> ``(...)`` ``(max - min) / 2``.

    The reference (``utils/pointcloud.py``) writes ``max - min / 2.0``, which by operator
    precedence is ``max - (min / 2)``; the half extent it means is ``(max - min) / 2``.
    """
    return (corner_depths.amax(dim=-1) - corner_depths.amin(dim=-1)) / 2.0


@MODELS.register_module()
class FrustumRadarAssociation(BaseModule):
    """Radar pillars -> frustum matching to objects -> painted feature-resolution map.

    Args:
        pillar_size (sequence of 3 float): pillar extent (x, y, z) in metres in the
            platform frame, centred on the point.
        box_ratio (float): side fraction of the painted central region of a box (0.3).
        depth_norm (float): metres dividing the painted depth (CenterFusion: 60 m, its
            radar cut-off).
        frustum_expansion_ratio (float): ``dist_thresh`` is multiplied by ``1 + ratio``
            (CenterFusion's ``frustumExpansionRatio``).
        min_depth (float): pillars whose point is nearer to the camera than this (m) are
            ignored (behind the camera / degenerate projection).
    """

    num_channels = 3

    def __init__(self,
                 pillar_size: Sequence[float] = (0.2, 0.2, 1.5),
                 box_ratio: float = 0.3,
                 depth_norm: float = 60.0,
                 frustum_expansion_ratio: float = 0.0,
                 min_depth: float = 0.1,
                 init_cfg=None) -> None:
        super().__init__(init_cfg=init_cfg)
        assert len(pillar_size) == 3 and 0 < box_ratio <= 1 and depth_norm > 0
        self.pillar_size = [float(v) for v in pillar_size]
        self.box_ratio = float(box_ratio)
        self.depth_norm = float(depth_norm)
        self.frustum_expansion_ratio = float(frustum_expansion_ratio)
        self.min_depth = float(min_depth)
        signs = torch.tensor([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1)
                              for sz in (-1, 1)], dtype=torch.float32)
        self.register_buffer('corner_offsets', signs * 0.5 * torch.tensor(self.pillar_size),
                             persistent=False)   # (8, 3)

    # ------------------------------------------------------------------ geometry
    def dist_thresh(self, corners: Tensor, lidar2img: Tensor) -> Tensor:
        """Object corners ``(B, M, 8, 3)`` (platform frame) -> depth gate ``(B, M)``."""
        B, M = corners.shape[:2]
        _, depth = project_points(corners.reshape(B, M * 8, 3), lidar2img)
        thr = half_depth_extent(depth.reshape(B, M, 8))
        return thr * (1.0 + self.frustum_expansion_ratio)

    def pillars(self, xyz: Tensor, mask: Tensor, lidar2img: Tensor):
        """Radar points ``(B, N, 3)`` -> pillar 2D extents ``(B, N, 4)`` (x1, y1, x2, y2
        input pixels), point camera depths ``(B, N)``, valid ``(B, N)``."""
        B, N = xyz.shape[:2]
        corners = xyz[:, :, None] + self.corner_offsets.to(xyz.dtype)     # (B, N, 8, 3)
        uv, cdep = project_points(corners.reshape(B, N * 8, 3), lidar2img)
        uv = uv.reshape(B, N, 8, 2)
        cdep = cdep.reshape(B, N, 8)
        _, depth = project_points(xyz, lidar2img)
        valid = mask & (depth > self.min_depth) & (cdep > self.min_depth).all(-1)
        boxes = torch.cat([uv.amin(dim=2), uv.amax(dim=2)], dim=-1)
        return boxes, depth, valid

    def point_values(self, xyz: Tensor, vr: Tensor, depth: Tensor,
                     radar_origin: Tensor) -> Tensor:
        """``(B, N, 3)`` painted values: depth / depth_norm, v_r u_x, v_r u_y."""
        los = xyz - radar_origin[:, None]
        u = los / los.norm(dim=-1, keepdim=True).clamp(min=1e-6)
        return torch.stack([depth / self.depth_norm, vr * u[..., 0], vr * u[..., 1]], -1)

    # ------------------------------------------------------------------ association
    @staticmethod
    def match(pillar_boxes: Tensor, pillar_depth: Tensor, pillar_valid: Tensor,
              obj_boxes: Tensor, obj_depth: Tensor, obj_thresh: Tensor,
              obj_valid: Tensor):
        """Nearest gated point per object.

        Args:
            pillar_boxes (B, N, 4), pillar_depth (B, N), pillar_valid (B, N).
            obj_boxes (B, M, 4) input pixels, obj_depth (B, M), obj_thresh (B, M),
            obj_valid (B, M).

        Returns:
            index ``(B, M)`` long (0 where unmatched), matched ``(B, M)`` bool.
        """
        pb = pillar_boxes[:, None]                   # (B, 1, N, 4)
        ob = obj_boxes[:, :, None]                   # (B, M, 1, 4)
        overlap = ((pb[..., 0] <= ob[..., 2]) & (pb[..., 2] >= ob[..., 0])
                   & (pb[..., 1] <= ob[..., 3]) & (pb[..., 3] >= ob[..., 1]))
        d = pillar_depth[:, None]                    # (B, 1, N)
        gate = ((d - obj_depth[..., None]).abs() < obj_thresh[..., None]) & (d > 0)
        ok = overlap & gate & pillar_valid[:, None] & obj_valid[..., None]   # (B, M, N)
        masked = torch.where(ok, d.expand_as(ok), torch.full_like(ok, _INF, dtype=d.dtype))
        best, index = masked.min(dim=-1)
        return index, torch.isfinite(best)

    def paint(self, obj_boxes: Tensor, obj_depth: Tensor, matched: Tensor, values: Tensor,
              feat_hw: Sequence[int], stride: Sequence[float]) -> Tensor:
        """Fill each matched object's central region with its values.

        Args:
            obj_boxes (B, M, 4) input pixels; obj_depth (B, M) (nearer objects win where
            regions overlap); matched (B, M); values (B, M, 3).
            feat_hw: (H, W); stride: (s_x, s_y) input pixels per feature cell (a cell i
            covers input pixels [i s, (i + 1) s), CenterNet's convention).

        Returns:
            ``(B, 3, H, W)``; zero outside the painted regions.
        """
        H, W = int(feat_hw[0]), int(feat_hw[1])
        sx, sy = float(stride[0]), float(stride[1])
        B, M = obj_depth.shape
        out = values.new_zeros(B, self.num_channels, H, W)
        if M == 0:
            return out
        x1, y1, x2, y2 = (obj_boxes / obj_boxes.new_tensor([sx, sy, sx, sy])).unbind(-1)
        cx, cy = (x1 + x2) / 2, (y1 + y2) / 2
        hw_x = self.box_ratio * (x2 - x1) / 2
        hw_y = self.box_ratio * (y2 - y1) / 2
        # cells lo..hi inclusive (CenterFusion: int(ct -+ interval / 2))
        x_lo, x_hi = torch.floor(cx - hw_x), torch.floor(cx + hw_x)
        y_lo, y_hi = torch.floor(cy - hw_y), torch.floor(cy + hw_y)
        xs = torch.arange(W, device=values.device, dtype=values.dtype)
        ys = torch.arange(H, device=values.device, dtype=values.dtype)
        in_x = (xs >= x_lo[..., None]) & (xs <= x_hi[..., None])          # (B, M, W)
        in_y = (ys >= y_lo[..., None]) & (ys <= y_hi[..., None])          # (B, M, H)
        region = in_y[..., :, None] & in_x[..., None, :] & matched[..., None, None]
        dep = torch.where(region, obj_depth[..., None, None].expand_as(region),
                          torch.full_like(region, _INF, dtype=obj_depth.dtype))
        near, who = dep.min(dim=1)                                         # (B, H, W)
        painted = torch.gather(values.permute(0, 2, 1), 2,
                               who.flatten(1)[:, None].expand(-1, self.num_channels, -1))
        painted = painted.reshape(B, self.num_channels, H, W)
        return torch.where(torch.isfinite(near)[:, None], painted, out)

    @torch.no_grad()
    def forward(self, radar, lidar2img: Tensor, radar_origin: Tensor, obj_boxes: Tensor,
                obj_depth: Tensor, obj_corners: Tensor, obj_valid: Tensor,
                feat_hw: Sequence[int], stride: Sequence[float]) -> Dict[str, Tensor]:
        """Associate and paint (no gradient: the map is an input of the secondary heads).

        Args:
            radar (RadarFeatures or None): ``xyz (B, N, 3)``, ``vr (B, N)``, ``mask``.
            lidar2img (B, 4, 4): key view; radar_origin (B, 3).
            obj_boxes (B, M, 4) 2D boxes (input pixels), obj_depth (B, M) camera depth of
            the 3D centre, obj_corners (B, M, 8, 3) 3D box corners, obj_valid (B, M).
            feat_hw, stride: see :meth:`paint`.

        Returns:
            dict(pc_map (B, 3, H, W), index (B, M), matched (B, M), dist_thresh (B, M)).
        """
        B, M = obj_depth.shape
        dtype = torch.float32
        obj_boxes, obj_depth = obj_boxes.to(dtype), obj_depth.to(dtype)
        thresh = self.dist_thresh(obj_corners.to(dtype), lidar2img.to(dtype)) if M else \
            obj_depth.new_zeros(B, 0)
        if radar is None or M == 0:
            zeros = obj_depth.new_zeros(B, M, dtype=torch.bool)
            H, W = int(feat_hw[0]), int(feat_hw[1])
            return dict(pc_map=obj_depth.new_zeros(B, self.num_channels, H, W),
                        index=zeros.long(), matched=zeros, dist_thresh=thresh)
        xyz = radar.xyz.to(dtype)
        boxes, depth, valid = self.pillars(xyz, radar.mask, lidar2img.to(dtype))
        index, matched = self.match(boxes, depth, valid, obj_boxes, obj_depth, thresh,
                                    obj_valid)
        vals = self.point_values(xyz, radar.vr.to(dtype), depth, radar_origin.to(dtype))
        picked = torch.gather(vals, 1, index[..., None].expand(-1, -1, self.num_channels))
        pc_map = self.paint(obj_boxes, obj_depth, matched, picked, feat_hw, stride)
        return dict(pc_map=pc_map, index=index, matched=matched, dist_thresh=thresh)
