"""``RadarPointsEncoder``: the radar points as they are, padded into ``RadarFeatures``.

For baselines that use the raw points (CenterFusion's frustum association paints each
matched point's depth and velocity) and no learnt point features: no parameters (a
``RadarMLPEncoder`` would add weights that never get a gradient) and no cost.
``feats`` are the raw channels ``(x, y, z, rcs, v_r[, dt])``.
"""
from typing import List, Sequence, Union

import torch
from mmdet3d.registry import MODELS
from mmengine.model import BaseModule
from torch import Tensor

from .radar_encoder import RadarFeatures, _as_tensor


@MODELS.register_module()
class RadarPointsEncoder(BaseModule):
    """Pad a batch of radar point clouds (no learnt encoding).

    Args:
        in_channels (int): D, 5 for (x, y, z, rcs, v_r) or 6 with dt.
        xyz_channels (Sequence[int]): input channels holding x, y, z.
        rcs_channel (int): channel copied to ``RadarFeatures.conf``.
        vr_channel (int): channel copied to ``RadarFeatures.vr``.
    """

    def __init__(self,
                 in_channels: int = 5,
                 xyz_channels: Sequence[int] = (0, 1, 2),
                 rcs_channel: int = 3,
                 vr_channel: int = 4,
                 init_cfg=None) -> None:
        super().__init__(init_cfg=init_cfg)
        if len(xyz_channels) != 3:
            raise ValueError(f'xyz_channels needs 3 entries, got {xyz_channels}')
        for ch in (*xyz_channels, rcs_channel, vr_channel):
            if not 0 <= ch < in_channels:
                raise ValueError(f'channel {ch} outside [0, {in_channels})')
        self.in_channels = in_channels
        self.xyz_channels = list(xyz_channels)
        self.rcs_channel = rcs_channel
        self.vr_channel = vr_channel
        # a buffer only to know the device / dtype the model was moved to
        self.register_buffer('_ref', torch.zeros(()), persistent=False)

    def forward(self, points: List[Union[Tensor, object]]) -> RadarFeatures:
        """B tensors ``(N_b, D)`` (N_b may be 0) -> ``RadarFeatures`` with
        ``feats (B, N, D)`` the raw channels, N = max(1, max_b N_b)."""
        if len(points) == 0:
            raise ValueError('points must hold one (N_b, D) tensor per sample')
        ref = self._ref
        pts = [_as_tensor(p).to(device=ref.device, dtype=torch.float32) for p in points]
        for b, p in enumerate(pts):
            if p.dim() != 2 or p.shape[1] != self.in_channels:
                raise ValueError(f'sample {b}: points must be (N, {self.in_channels}), '
                                 f'got {tuple(p.shape)}')
        counts = torch.tensor([p.shape[0] for p in pts], device=ref.device)
        N = max(1, int(counts.max()))
        mask = torch.arange(N, device=ref.device)[None] < counts[:, None]   # (B, N)
        raw = pts[0].new_zeros(len(pts), N, self.in_channels)
        raw[mask] = torch.cat(pts, dim=0)
        return RadarFeatures(feats=raw, xyz=raw[..., self.xyz_channels],
                             vr=raw[..., self.vr_channel], conf=raw[..., self.rcs_channel],
                             mask=mask)
