"""RCM-Fusion's radar-camera gating (``shared/reference/baselines.md`` section 3), before
the encoder layer's FFN::

    F = F_c * sigmoid(Conv1d_k(F_c + F_r)) + F_r * sigmoid(Conv1d'_k(F_c + F_r))

Symbols: ``B`` batch, ``Q`` tokens (the flattened BEV, row-major), ``C`` channels.
The two ``Conv1d(C, C, k, padding=k // 2)`` run along the flattened token sequence (as the
reference: neighbours in the row-major order, not a 2D neighbourhood).
"""
from typing import Optional

from mmdet3d.registry import MODELS
from mmengine.model import BaseModule
from torch import Tensor, nn

__all__ = ['RadarCameraGating']


@MODELS.register_module()
class RadarCameraGating(BaseModule):
    """Args:
        embed_dims (int): C.
        kernel_size (int): k, odd (RCM-Fusion: 7).
    """

    def __init__(self, embed_dims: int = 256, kernel_size: int = 7,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        assert kernel_size % 2 == 1, 'an odd kernel keeps the token count'
        self.cam_gate = nn.Conv1d(embed_dims, embed_dims, kernel_size,
                                  padding=kernel_size // 2)
        self.radar_gate = nn.Conv1d(embed_dims, embed_dims, kernel_size,
                                    padding=kernel_size // 2)

    def forward(self, feat_cam: Tensor, feat_radar: Tensor) -> Tensor:
        """``feat_cam`` F_c, ``feat_radar`` F_r: ``(B, Q, C)`` -> ``(B, Q, C)``."""
        both = (feat_cam + feat_radar).transpose(1, 2)                   # (B, C, Q)
        w_cam = self.cam_gate(both).sigmoid().transpose(1, 2)
        w_radar = self.radar_gate(both).sigmoid().transpose(1, 2)
        return feat_cam * w_cam + feat_radar * w_radar
