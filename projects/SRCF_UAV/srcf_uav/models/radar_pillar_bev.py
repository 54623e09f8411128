"""``RadarPillarBEVEncoder``: RaCFormer's radar BEV branch as the detector's radar encoder.

Raw radar points ``(x, y, z, rcs, v_r[, dt])`` per sample -> pillars of ``pillar_size``
over ``pc_range`` (one pillar spans the whole z range) by mmcv's hard ``Voxelization``
(CPU) -> mmdet3d's ``PillarFeatureNet`` on ``(x, y, z, rcs, v_r, t)`` (the radar z kept:
RaCFormer zeroes it; t = dt, or 0 when the points have no 6th channel), with the
cluster-centre and pillar-centre decorations (``legacy=False``: the legacy path writes the
pillar-centre offsets into the raw xyz in place) -> mmdet3d's ``PointPillarsScatter``
(an index assignment: the pillars are unique) -> ``3 x (Conv3x3-Norm-ReLU)``.

With ``num_sweeps = T > 1`` and a ``temporal`` module (``RadarConvGRU``, RaCFormer's
ConvGRU over its per-frame radar BEVs) the points are split by their sweep time ``dt``
(channel ``dt_channel``, <= 0): sweep ``k = clamp(round(-dt / sweep_period), 0, T - 1)``;
each sweep gets its own BEV (same weights) and the ConvGRU runs them from the oldest to the
newest. Here the sweeps are those stacked in the key sample (the radar's period, 0.05 s at
20 Hz), not one BEV per image frame as in RaCFormer (whose radar has sweeps per frame).

It plugs into ``SRCFUAV`` as ``radar_encoder`` and returns ``RadarBEVFeatures``: the
``RadarFeatures`` of ``docs/model_design.md`` (padded ``xyz``, ``vr``, ``conf`` = rcs,
``mask``; ``feats`` = the BEV feature bilinearly read at each point) plus ``bev (B, C, Y,
X)``, cell ``[iy, ix]`` centred at ``(x_min + (ix + 0.5) dx, y_min + (iy + 0.5) dy)``.

Symbols: ``B`` batch, ``N`` points (padded), ``M`` pillars, ``C`` channels.
"""
from dataclasses import dataclass
from typing import List, Optional, Sequence

import torch
import torch.nn.functional as F
from mmcv.cnn import ConvModule
from mmcv.ops import Voxelization
from mmdet3d.models.middle_encoders import PointPillarsScatter
from mmdet3d.models.voxel_encoders import PillarFeatureNet
from mmdet3d.registry import MODELS
from mmengine.model import BaseModule
from torch import Tensor

from .radar_encoder import RadarFeatures

__all__ = ['RadarBEVFeatures', 'RadarPillarBEVEncoder']


@dataclass
class RadarBEVFeatures(RadarFeatures):
    """``RadarFeatures`` plus the radar BEV map ``bev (B, C, Y, X)``."""
    bev: Optional[Tensor] = None


def _as_tensor(points) -> Tensor:
    return points.tensor if hasattr(points, 'tensor') else torch.as_tensor(points)


@MODELS.register_module()
class RadarPillarBEVEncoder(BaseModule):
    """Args:
        in_channels (int): D of the raw points (5: x, y, z, rcs, v_r; 6: + dt).
        pc_range (6 floats): the grid's range (points outside are dropped).
        pillar_size (2 floats): (dx, dy) m.
        max_points_per_pillar (int), max_pillars (int): ``Voxelization`` limits.
        pfn_channels (sequence of int): ``PillarFeatureNet`` feat_channels.
        bev_channels (sequence of 3 int): the 3 convs' widths (the last is C).
        input_offsets, input_scales (2 floats): normalisation of (rcs, v_r) before the PFN.
        pfn_norm_cfg / norm_cfg (dict): norms of the PFN and of the convs.
        xyz_channels, rcs_channel, vr_channel, dt_channel (int): raw channel indices
            (``dt_channel`` None or >= D: t = 0).
        num_sweeps (int): T sweeps of the temporal BEV (1 = one BEV of all points).
        sweep_period (float): s between sweeps.
        temporal (dict or None): the module over the T BEVs (``RadarConvGRU``).
    """

    def __init__(self,
                 in_channels: int = 5,
                 pc_range: Sequence[float] = (-36.0, 0.0, -2.0, 36.0, 36.0, 16.0),
                 pillar_size: Sequence[float] = (0.8, 0.8),
                 max_points_per_pillar: int = 10,
                 max_pillars: int = 4000,
                 pfn_channels: Sequence[int] = (64,),
                 bev_channels: Sequence[int] = (64, 64, 256),
                 input_offsets: Sequence[float] = (0.0, 0.0),
                 input_scales: Sequence[float] = (20.0, 5.0),
                 pfn_norm_cfg: dict = dict(type='GN', num_groups=8),
                 norm_cfg: dict = dict(type='GN', num_groups=8),
                 xyz_channels: Sequence[int] = (0, 1, 2),
                 rcs_channel: int = 3,
                 vr_channel: int = 4,
                 dt_channel: Optional[int] = 5,
                 num_sweeps: int = 1,
                 sweep_period: float = 0.05,
                 temporal: Optional[dict] = None,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        assert len(bev_channels) == 3, 'RaCFormer: 3 convs'
        self.in_channels = in_channels
        self.pc_range = [float(v) for v in pc_range]
        pr = self.pc_range
        voxel = [float(pillar_size[0]), float(pillar_size[1]), pr[5] - pr[2]]
        self.bev_size = (int(round((pr[4] - pr[1]) / voxel[1])),
                         int(round((pr[3] - pr[0]) / voxel[0])))
        self.xyz_channels = list(xyz_channels)
        self.rcs_channel, self.vr_channel, self.dt_channel = rcs_channel, vr_channel, \
            dt_channel
        self.register_buffer('input_offsets', torch.tensor(input_offsets, dtype=torch.float32),
                             persistent=False)
        self.register_buffer('input_scales', torch.tensor(input_scales, dtype=torch.float32),
                             persistent=False)
        self.voxelize = Voxelization(voxel, pr, max_points_per_pillar, max_pillars)
        self.pfn = PillarFeatureNet(in_channels=6, feat_channels=tuple(pfn_channels),
                                    with_distance=False, with_cluster_center=True,
                                    with_voxel_center=True, voxel_size=voxel,
                                    point_cloud_range=pr, norm_cfg=pfn_norm_cfg,
                                    legacy=False)
        self.pfn_channels = int(pfn_channels[-1])
        self.scatter = PointPillarsScatter(self.pfn_channels, list(self.bev_size))
        convs, c_in = [], self.pfn_channels
        for c in bev_channels:
            convs.append(ConvModule(c_in, c, 3, padding=1, norm_cfg=norm_cfg))
            c_in = c
        self.convs = torch.nn.Sequential(*convs)
        self.out_channels = int(bev_channels[-1])
        self.num_sweeps, self.sweep_period = int(num_sweeps), float(sweep_period)
        self.temporal = MODELS.build(temporal) if temporal is not None else None
        if self.temporal is not None:
            assert self.num_sweeps > 1, 'a temporal module needs num_sweeps > 1'
            assert dt_channel is not None and dt_channel < in_channels, \
                'the sweep split needs the dt channel (radar_use_dim=6)'

    def point_features(self, pts: Tensor) -> Tensor:
        """``(N, D)`` raw -> ``(N, 6)`` (x, y, z, rcs_n, v_r_n, t)."""
        t = pts[:, self.dt_channel:self.dt_channel + 1] \
            if self.dt_channel is not None and self.dt_channel < pts.shape[1] \
            else pts.new_zeros(pts.shape[0], 1)
        rv = pts[:, [self.rcs_channel, self.vr_channel]]
        rv = (rv - self.input_offsets.to(pts.dtype)) / self.input_scales.to(pts.dtype)
        return torch.cat([pts[:, self.xyz_channels], rv, t], 1)

    def sweep_index(self, pts: Tensor) -> Tensor:
        """``(N,)`` sweep of each raw point (0 = newest), from its ``dt``."""
        dt = pts[:, self.dt_channel]
        k = torch.round(-dt / self.sweep_period).long()
        return k.clamp(0, self.num_sweeps - 1)

    def pillar_bev(self, points: List[Tensor]) -> Tensor:
        """Scattered PFN features ``(B, C_pfn, Y, X)``."""
        feats, coors, counts = [], [], []
        for b, p in enumerate(points):
            f = self.point_features(p.float())
            v, c, n = self.voxelize(f.contiguous())
            feats.append(v)
            coors.append(torch.cat([c.new_full((c.shape[0], 1), b), c], 1))
            counts.append(n)
        feats, coors, counts = torch.cat(feats), torch.cat(coors), torch.cat(counts)
        ref = self.input_offsets
        Y, X = self.bev_size
        if feats.shape[0] == 0:         # no pillar in the batch (the norms need rows)
            return ref.new_zeros(len(points), self.pfn_channels, Y, X)
        pillar = self.pfn(feats, counts, coors)                        # (M, C_pfn)
        return self.scatter(pillar, coors.long(), len(points))

    def forward(self, points: List[Tensor]) -> RadarBEVFeatures:
        """Args:
            points (list[Tensor]): B tensors (or mmdet3d points) ``(N_b, D)``.

        Returns:
            RadarBEVFeatures: see the module docstring.
        """
        ref = self.input_offsets
        pts = [_as_tensor(p).to(device=ref.device, dtype=torch.float32) for p in points]
        for b, p in enumerate(pts):
            if p.dim() != 2 or p.shape[1] != self.in_channels:
                raise ValueError(f'sample {b}: points must be (N, {self.in_channels}), '
                                 f'got {tuple(p.shape)}')
        B = len(pts)
        if self.temporal is not None:
            T = self.num_sweeps
            sweeps = [self.sweep_index(p) for p in pts]
            split = [p[k == t] for p, k in zip(pts, sweeps) for t in range(T)]  # b * T + t
            seq = self.convs(self.pillar_bev(split))                  # (B * T, C, Y, X)
            bev = self.temporal(seq.unflatten(0, (B, T)))
        else:
            bev = self.convs(self.pillar_bev(pts))                    # (B, C, Y, X)
        counts = torch.tensor([p.shape[0] for p in pts], device=ref.device)
        N = max(1, int(counts.max()))
        mask = torch.arange(N, device=ref.device)[None] < counts[:, None]
        raw = ref.new_zeros(B, N, self.in_channels)
        raw[mask] = torch.cat(pts)
        xyz = raw[..., self.xyz_channels]
        pr = self.pc_range
        grid = torch.stack([(xyz[..., 0] - pr[0]) / (pr[3] - pr[0]),
                            (xyz[..., 1] - pr[1]) / (pr[4] - pr[1])], -1) * 2 - 1
        feats = F.grid_sample(bev, grid[:, None].to(bev.dtype), align_corners=False)
        feats = feats[:, :, 0].transpose(1, 2) * mask[..., None].to(bev.dtype)  # (B, N, C)
        return RadarBEVFeatures(feats=feats, xyz=xyz, vr=raw[..., self.vr_channel],
                                conf=raw[..., self.rcs_channel], mask=mask, bev=bev)
