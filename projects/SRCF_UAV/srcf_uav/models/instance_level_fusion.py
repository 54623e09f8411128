"""RCM-Fusion's instance-level fusion: radar grid-point refinement of the decoder's top-K
boxes (``shared/reference/baselines.md`` section 3; RCM's ``InstanceLevelFusion``).

Symbols: ``B`` batch, ``K`` boxes (the decoder's top-K), ``N`` radar points (padded),
``n`` points kept per box (<= ``num_points``), ``S`` grid copies per point
(``grid_size``), ``G = n * S`` grid points per box, ``k`` neighbours, ``C`` query dims,
``C_i`` image channels, ``P`` point-feature channels, ``F`` fused channels.

Per box (query-space state ``(B, K, 10)`` of ``box_coding``)::

    association  radar points inside the box's polar extent seen from the radar origin:
                 its BEV corners' range [r_min, r_max] and azimuth [a_min, a_max] (about
                 the centre's azimuth), widened by m_r = min(ratio * (r_max - r_min),
                 max_range_margin) and m_a = min(min(ratio * (a_max - a_min) * r_c,
                 max_range_margin) / r_c, max_azimuth_margin)  (RCM's SoftPolarAssociation)
    points       the n <= num_points nearest (BEV) to the box centre (torch topk; RCM: FPS
                 or random)
    grid points  S copies of each point shifted along the azimuth (the tangent at the
                 box centre, (-sin a_c, cos a_c)) by j * clamp(v_scale * |v|, lo, hi) /
                 ((S - 1) / 2) for j = -(S-1)/2 .. (S-1)/2 (RCM: k clamp(|v|/2, 1, 5)/3,
                 k = -3..3); all G kept (RCM FPS-samples 64)
    features     point MLP of (p - centre, rcs, v_r); per grid point and radius, an MLP of
                 (p_j - g, f_j) max-pooled over its k nearest points within the radius
                 (torch cdist / topk instead of ball query); the image feature at the
                 grid point's projection (bilinear on the key view's ``img_level``);
                 Linear -> F, max-pooled over the G grid points
    regression   Linear(concat(query feature, pooled)) -> delta (x, y, w, l, h, vx, vy):
                 x, y in metres (divided by the range extent into the normalised centre),
                 w, l, h onto the log sizes, vx, vy in m/s. Boxes without a point stay
                 as they are.

Norms are LayerNorms (RCM: BatchNorm) since the sets are padded and masked.
"""
import math
from typing import Optional, Sequence, Tuple

import torch
import torch.nn.functional as F
from mmdet3d.registry import MODELS
from mmengine.model import BaseModule
from torch import Tensor, nn

from .box_coding import COS, CX, CY, LOG_H, LOG_L, LOG_W, SIN, VX, VY, query_centers

__all__ = ['InstanceLevelFusion', 'polar_extent_mask', 'azimuth_grid_points']

REFINED = (CX, CY, LOG_W, LOG_L, LOG_H, VX, VY)     # query-space slots of the delta


def _wrap(a: Tensor) -> Tensor:
    """Angles to [-pi, pi)."""
    return torch.remainder(a + math.pi, 2 * math.pi) - math.pi


def _mlp(c_in: int, c_hidden: int, c_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(c_in, c_hidden), nn.LayerNorm(c_hidden),
                         nn.ReLU(inplace=True), nn.Linear(c_hidden, c_out))


def polar_extent_mask(centre_xy: Tensor, length: Tensor, width: Tensor, yaw: Tensor,
                      points_xy: Tensor, points_mask: Tensor, origin_xy: Tensor,
                      margin_ratio: float, max_range_margin: float,
                      max_azimuth_margin: float) -> Tensor:
    """Radar points inside each box's widened polar extent (module docstring).

    Args:
        centre_xy: ``(B, K, 2)`` metric box centres; ``length`` (along the yaw), ``width``,
            ``yaw``: ``(B, K)``.
        points_xy: ``(B, N, 2)``; points_mask ``(B, N)`` bool; origin_xy ``(B, 2)``.

    Returns:
        ``(B, K, N)`` bool.
    """
    o = origin_xy[:, None]
    sx = centre_xy.new_tensor([0.5, 0.5, -0.5, -0.5])
    sy = centre_xy.new_tensor([0.5, -0.5, -0.5, 0.5])
    dx, dy = length[..., None] * sx, width[..., None] * sy                   # (B, K, 4)
    cos, sin = yaw.cos()[..., None], yaw.sin()[..., None]
    offsets = torch.stack([dx * cos - dy * sin, dx * sin + dy * cos], -1)    # (B, K, 4, 2)
    corners = centre_xy[..., None, :] + offsets
    rel_c = centre_xy - o                                                  # (B, K, 2)
    r_c = rel_c.norm(dim=-1).clamp(min=1e-3)
    a_c = torch.atan2(rel_c[..., 1], rel_c[..., 0])
    rel = corners - o[:, :, None]
    r = rel.norm(dim=-1)
    a = _wrap(torch.atan2(rel[..., 1], rel[..., 0]) - a_c[..., None])        # about a_c
    r_min, r_max = r.min(-1).values, r.max(-1).values
    a_min, a_max = a.min(-1).values, a.max(-1).values
    m_r = (margin_ratio * (r_max - r_min)).clamp(max=max_range_margin)
    width_off = (margin_ratio * (a_max - a_min) * r_c).clamp(max=max_range_margin)
    m_a = (width_off / r_c).clamp(min=0.0, max=max_azimuth_margin)
    rel_p = points_xy - origin_xy[:, None]                                 # (B, N, 2)
    r_p = rel_p.norm(dim=-1)[:, None]                                      # (B, 1, N)
    a_p = _wrap(torch.atan2(rel_p[..., 1], rel_p[..., 0])[:, None] - a_c[..., None])
    inside = ((r_p > (r_min - m_r)[..., None]) & (r_p < (r_max + m_r)[..., None])
              & (a_p > (a_min - m_a)[..., None]) & (a_p < (a_max + m_a)[..., None]))
    return inside & points_mask[:, None]


def azimuth_grid_points(points: Tensor, centre_xy: Tensor, velocity: Tensor,
                        origin_xy: Tensor, grid_size: int, velocity_scale: float,
                        step_range: Sequence[float]) -> Tensor:
    """Grid copies of each box's points along the azimuth (module docstring).

    Args:
        points: ``(B, K, n, 3)``; centre_xy ``(B, K, 2)``; velocity ``(B, K, 2)`` m/s;
            origin_xy ``(B, 2)``.

    Returns:
        ``(B, K, n, S, 3)``: copy ``j`` of a point at ``p + (j - (S - 1) / 2) * step * t``,
        ``t`` the unit tangent at the box centre, ``step = clamp(velocity_scale * |v|,
        *step_range) / ((S - 1) / 2)``; z unchanged.
    """
    half = (grid_size - 1) / 2
    rel = centre_xy - origin_xy[:, None]
    a_c = torch.atan2(rel[..., 1], rel[..., 0])
    tangent = torch.stack([-a_c.sin(), a_c.cos(), torch.zeros_like(a_c)], -1)  # (B, K, 3)
    span = (velocity_scale * velocity.norm(dim=-1)).clamp(step_range[0], step_range[1])
    step = span / max(half, 1.0)
    j = torch.arange(grid_size, device=points.device, dtype=points.dtype) - half
    shift = (j * step[..., None])[..., None] * tangent[:, :, None]         # (B, K, S, 3)
    return points[..., None, :] + shift[:, :, None]


@MODELS.register_module()
class InstanceLevelFusion(BaseModule):
    """Radar grid-point refinement of K boxes (module docstring).

    Args:
        pc_range (6 floats): the query space's range.
        embed_dims (int): C of the query features.
        img_channels (int): C_i of the image level read.
        num_points (int): points kept per box (RCM: 16).
        grid_size (int): S copies per point, odd (RCM: 7).
        grid_velocity_scale (float), grid_step_range (2 floats): the half-span of the
            grid, ``clamp(scale * |v|, lo, hi)`` m (RCM: |v| / 2 clamped to 1 .. 5 m).
        margin_ratio (float), max_range_margin (float, m), max_azimuth_margin (float, rad):
            the association's widening (RCM: 1.05, 5 m, 0.05 rad).
        point_channels (int): P.
        radii (floats, m), num_neighbours (int), sa_channels (int): the neighbourhood
            pooling per radius (RCM: 1.6 / 3.2 m, 16 samples, 32 channels).
        fuse_channels (int): F (RCM: 256).
        rcs_scale, vr_scale (float): point-feature normalisation of rcs (dBsm) and v_r.
    """

    def __init__(self,
                 pc_range: Sequence[float],
                 embed_dims: int = 256,
                 img_channels: int = 256,
                 num_points: int = 16,
                 grid_size: int = 7,
                 grid_velocity_scale: float = 0.5,
                 grid_step_range: Sequence[float] = (1.0, 5.0),
                 margin_ratio: float = 1.05,
                 max_range_margin: float = 5.0,
                 max_azimuth_margin: float = 0.05,
                 point_channels: int = 32,
                 radii: Sequence[float] = (1.6, 3.2),
                 num_neighbours: int = 16,
                 sa_channels: int = 32,
                 fuse_channels: int = 256,
                 rcs_scale: float = 20.0,
                 vr_scale: float = 5.0,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        assert grid_size % 2 == 1, 'grid_size: odd (copies at -(S-1)/2 .. (S-1)/2)'
        self.pc_range = [float(v) for v in pc_range]
        self.num_points, self.grid_size = num_points, grid_size
        self.grid_velocity_scale = grid_velocity_scale
        self.grid_step_range = tuple(float(v) for v in grid_step_range)
        self.margin_ratio = margin_ratio
        self.max_range_margin, self.max_azimuth_margin = max_range_margin, max_azimuth_margin
        self.radii = [float(r) for r in radii]
        self.num_neighbours = num_neighbours
        self.rcs_scale, self.vr_scale = rcs_scale, vr_scale
        self.point_mlp = _mlp(5, point_channels, point_channels)
        self.sa_mlps = nn.ModuleList([_mlp(3 + point_channels, sa_channels, sa_channels)
                                      for _ in self.radii])
        self.fuse = nn.Sequential(
            nn.Linear(len(self.radii) * sa_channels + img_channels, fuse_channels),
            nn.LayerNorm(fuse_channels), nn.ReLU(inplace=True))
        self.reg = nn.Linear(embed_dims + fuse_channels, len(REFINED))
        pcr = torch.tensor(self.pc_range)
        scale = torch.ones(len(REFINED))
        scale[:2] = 1.0 / (pcr[3:5] - pcr[:2])          # metres -> normalised centre
        self.register_buffer('delta_scale', scale, persistent=False)

    # ---------------------------------------------------------------- geometry (fp32)
    def associate(self, boxes: Tensor, radar, origin: Tensor) -> Tuple[Tensor, Tensor]:
        """``boxes (B, K, 10)`` -> indices ``(B, K, n)`` of the kept points (nearest to the
        centre in BEV) and their validity ``(B, K, n)``."""
        centre = query_centers(boxes, self.pc_range)
        yaw = torch.atan2(boxes[..., SIN], boxes[..., COS])
        inside = polar_extent_mask(centre[..., :2], boxes[..., LOG_L].exp(),
                                   boxes[..., LOG_W].exp(), yaw, radar.xyz[..., :2].float(),
                                   radar.mask, origin[:, :2], self.margin_ratio,
                                   self.max_range_margin, self.max_azimuth_margin)
        dist = torch.cdist(centre[..., :2], radar.xyz[..., :2].float())     # (B, K, N)
        dist = dist.masked_fill(~inside, float('inf'))
        n = min(self.num_points, dist.shape[-1])
        d, idx = dist.topk(n, dim=-1, largest=False)
        return idx, torch.isfinite(d)

    def _project(self, xyz: Tensor, lidar2img: Tensor, input_hw: Sequence[int]
                 ) -> Tuple[Tensor, Tensor]:
        """``xyz (B, K, G, 3)``, ``lidar2img (B, 4, 4)`` -> grid ``(B, K, G, 2)`` in [-1, 1]
        (align_corners=False) and the in-front mask ``(B, K, G)``."""
        pts = torch.cat([xyz, torch.ones_like(xyz[..., :1])], -1)
        cam = torch.einsum('bij,bkgj->bkgi', lidar2img.float(), pts)
        front = cam[..., 2] > 1e-5
        uv = cam[..., :2] / cam[..., 2:3].clamp(min=1e-5)
        H, W = input_hw
        uv = uv / uv.new_tensor([float(W), float(H)]) * 2 - 1
        return torch.where(front[..., None], uv.clamp(-2.0, 2.0), uv.new_full((), -2.0)), \
            front

    # ---------------------------------------------------------------- forward
    def forward(self, boxes: Tensor, query_feat: Tensor, radar, img_feat: Tensor,
                lidar2img: Tensor, input_hw: Sequence[int], radar_origin: Tensor) -> dict:
        """Args:
            boxes: ``(B, K, 10)`` query-space boxes (detached by the caller, as RCM).
            query_feat: ``(B, K, C)`` their decoder query features.
            radar: ``RadarFeatures`` (``xyz (B, N, 3)``, ``conf`` rcs, ``vr``, ``mask``).
            img_feat: ``(B, C_i, H_l, W_l)`` the key view's image level.
            lidar2img: ``(B, 4, 4)`` the key view's; input_hw ``(H, W)`` padded input.
            radar_origin: ``(B, 3)``.

        Returns:
            dict: ``bbox (B, K, 10)`` refined boxes, ``has_points (B, K)`` bool,
            ``delta (B, K, 7)`` (x, y, w, l, h, vx, vy) as regressed.
        """
        B, K = boxes.shape[:2]
        with torch.autocast(boxes.device.type, enabled=False):
            boxes32 = boxes.float()
            idx, valid = self.associate(boxes32, radar, radar_origin.float())  # (B, K, n)
            n = idx.shape[-1]
            flat = idx.reshape(B, K * n)

            def gather(x):                       # (B, N, D) -> (B, K, n, D)
                x = x.float()
                return torch.gather(x, 1, flat[..., None].expand(-1, -1, x.shape[-1])
                                    ).view(B, K, n, -1)
            xyz = gather(radar.xyz)
            extra = gather(torch.stack([radar.conf / self.rcs_scale,
                                        radar.vr / self.vr_scale], -1))
            centre = query_centers(boxes32, self.pc_range)
            grid = azimuth_grid_points(xyz, centre[..., :2], boxes32[..., VX:VY + 1],
                                       radar_origin[:, :2].float(), self.grid_size,
                                       self.grid_velocity_scale, self.grid_step_range)
            G = n * self.grid_size
            grid = grid.reshape(B, K, G, 3)
            grid_valid = valid[..., None].expand(-1, -1, -1, self.grid_size).reshape(B, K, G)
            pts = xyz.view(B * K, n, 3)
            dist = torch.cdist(grid.view(B * K, G, 3), pts)                 # (BK, G, n)
            dist = dist.masked_fill(~valid.view(B * K, 1, n), float('inf'))
            k = min(self.num_neighbours, n)
            nd, nidx = dist.topk(k, dim=-1, largest=False)                 # (BK, G, k)
            uv, front = self._project(grid, lidar2img, input_hw)
        has_points = valid.any(-1)                                         # (B, K)

        feat = self.point_mlp(torch.cat([xyz - centre[:, :, None], extra], -1))  # (B,K,n,P)
        feat = feat.view(B * K, n, -1)
        bk = torch.arange(B * K, device=feat.device)[:, None, None]
        nb_feat = feat[bk, nidx]                                           # (BK, G, k, P)
        nb_rel = (pts[bk, nidx] - grid.view(B * K, G, 1, 3)).to(nb_feat.dtype)
        sa_in = torch.cat([nb_rel, nb_feat], -1)
        pooled = []
        for radius, mlp in zip(self.radii, self.sa_mlps):
            h = mlp(sa_in)
            ok = (nd < radius)[..., None]
            h = h.masked_fill(~ok, float('-inf')).max(dim=2).values
            pooled.append(torch.where(ok.any(2), h, torch.zeros_like(h)))
        sa = torch.cat(pooled, -1).view(B, K, G, -1)
        img = F.grid_sample(img_feat, uv.to(img_feat.dtype), align_corners=False)  # (B,C,K,G)
        img = img.permute(0, 2, 3, 1) * front[..., None].to(img.dtype)
        fused = self.fuse(torch.cat([sa, img.to(sa.dtype)], -1))          # (B, K, G, F)
        fused = fused.masked_fill(~grid_valid[..., None], float('-inf')).max(dim=2).values
        fused = torch.where(has_points[..., None], fused, torch.zeros_like(fused))
        delta = self.reg(torch.cat([query_feat.to(fused.dtype), fused], -1))   # (B, K, 7)
        delta10 = boxes.new_zeros(B, K, boxes.shape[-1])
        delta10[..., list(REFINED)] = delta.to(boxes.dtype) * self.delta_scale.to(boxes.dtype)
        refined = boxes + delta10 * has_points[..., None].to(boxes.dtype)
        return dict(bbox=refined, has_points=has_points, delta=delta)
