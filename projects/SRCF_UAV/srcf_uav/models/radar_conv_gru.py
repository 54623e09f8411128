"""``RadarConvGRU``: RaCFormer's "implicit dynamic catcher", a ConvGRU over radar BEVs.

A sequence of radar BEV maps ``(B, T, C, Y, X)`` (index 0 the newest, as the sweeps are
stacked) is run from the oldest to the newest through one ConvGRU cell::

    z = sigmoid(Conv_z([h, x]))        r = sigmoid(Conv_r([h, x]))
    h~ = tanh(Conv_h([r * h, x]))      h = (1 - z) * h + z * h~         h_0 = 0

and the last hidden state is the temporal radar BEV ``(B, C, Y, X)``. (torch has no
convolutional GRU; mmcv / mmdet3d neither.)
"""
from typing import Optional

import torch
from mmdet3d.registry import MODELS
from mmengine.model import BaseModule
from torch import Tensor, nn

__all__ = ['RadarConvGRU']


@MODELS.register_module()
class RadarConvGRU(BaseModule):
    """Args:
        channels (int): C of the input maps and of the hidden state.
        kernel_size (int): of the three convs (odd).
    """

    def __init__(self, channels: int = 256, kernel_size: int = 3,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        assert kernel_size % 2 == 1, 'odd kernel_size keeps the map size'
        pad = kernel_size // 2
        self.channels = channels
        self.gates = nn.Conv2d(2 * channels, 2 * channels, kernel_size, padding=pad)
        self.candidate = nn.Conv2d(2 * channels, channels, kernel_size, padding=pad)

    def step(self, h: Tensor, x: Tensor) -> Tensor:
        """One update: ``h, x (B, C, Y, X)`` -> new ``h``."""
        z, r = torch.sigmoid(self.gates(torch.cat([h, x], 1))).chunk(2, 1)
        cand = torch.tanh(self.candidate(torch.cat([r * h, x], 1)))
        return (1 - z) * h + z * cand

    def forward(self, seq: Tensor) -> Tensor:
        """``seq (B, T, C, Y, X)``, index 0 the newest -> ``(B, C, Y, X)``."""
        h = torch.zeros_like(seq[:, 0])
        for t in range(seq.shape[1] - 1, -1, -1):
            h = self.step(h, seq[:, t])
        return h
