"""RCM-Fusion's radar-guided BEV encoder (``shared/reference/baselines.md`` section 3):
``BEVFormerEncoder`` with the radar BEV in the TSA's value and a gate before the FFN.

Symbols: ``B`` batch, ``Q = bev_h * bev_w`` BEV queries, ``C`` embed dims.

Each layer (``RCMFusionEncoderLayer``, RCM's ``RadarGuidedBEVEncoderLayer``)::

    x   = norm(RadarGuidedBEVAttention(x, value=[radar_bev, bev_queries]))
    x   = norm(SpatialCrossAttention(x, image features, pillar anchors))    # BEVFormer's
    F_r = ReLU(Norm(Conv1d_1x1(radar_bev)))           # RCM's pts_adaptive_layer, per layer
    x   = RadarCameraGating(x, F_r)
    x   = norm(x + FFN(norm'(x)))

The encoder (``RCMFusionEncoder``) is ``BEVFormerEncoder`` over one frame whose TSA
history slot holds the radar BEV: ``BEVFormerEncoder`` builds the value ``[prev_bev,
the input BEV queries]`` once for all layers, which with ``prev_bev = radar_bev`` is
RCM's ``[pts_bev, bev_query]``. RCM shares one LayerNorm between the pre-FFN norm and the
layer's last norm (its operation order ends ``'ffn', 'norm', 'norm'`` with ``norms[-1]``
inside the FFN step); here ``norm'`` is its own LayerNorm.
"""
from typing import List, Optional, Sequence

from mmcv.cnn import ConvModule
from mmdet3d.registry import MODELS
from torch import Tensor, nn

from .bevformer_encoder import BEVFormerEncoder, BEVFormerEncoderLayer
from .radar_camera_gating import RadarCameraGating
from .radar_guided_bev_attention import RadarGuidedBEVAttention

__all__ = ['RCMFusionEncoder', 'RCMFusionEncoderLayer']


@MODELS.register_module()
class RCMFusionEncoderLayer(BEVFormerEncoderLayer):
    """Radar-guided attention -> norm -> SCA -> norm -> gating -> FFN -> norm.

    Args:
        gating_kernel (int): the gating convolutions' kernel (RCM: 7).
        radar_norm_cfg (dict): norm of the radar adaptation ``Conv1d 1x1`` (RCM: BN1d).
        **kwargs: ``BEVFormerEncoderLayer`` arguments (``num_bev_queue`` must be 2).
    """

    self_attn_type = RadarGuidedBEVAttention

    def __init__(self, gating_kernel: int = 7,
                 radar_norm_cfg: dict = dict(type='BN1d'), **kwargs) -> None:
        super().__init__(**kwargs)
        embed_dims = self.norms[0].normalized_shape[0]
        self.radar_adapt = ConvModule(embed_dims, embed_dims, 1, conv_cfg=dict(type='Conv1d'),
                                      norm_cfg=radar_norm_cfg, act_cfg=dict(type='ReLU'))
        self.gating = RadarCameraGating(embed_dims, gating_kernel)
        self.pre_ffn_norm = nn.LayerNorm(embed_dims)

    def ffn_block(self, query: Tensor, radar_bev: Tensor) -> Tensor:
        """``query`` (F_c, after the SCA) and ``radar_bev`` ``(B, Q, C)`` -> ``(B, Q, C)``."""
        feat_radar = self.radar_adapt(radar_bev.to(query.dtype).transpose(1, 2))
        gated = self.gating(query, feat_radar.transpose(1, 2))
        return self.norms[2](self.ffn(self.pre_ffn_norm(gated), identity=gated))


@MODELS.register_module()
class RCMFusionEncoder(BEVFormerEncoder):
    """``BEVFormerEncoder`` (same arguments) with ``RCMFusionEncoderLayer`` layers, over one
    frame with the radar BEV (module docstring)."""

    layer_type = RCMFusionEncoderLayer

    def forward(self, mlvl_feats: List[Tensor], lidar2img: Tensor, input_hw: Sequence[int],
                radar_bev: Optional[Tensor] = None) -> Tensor:
        """Args:
            mlvl_feats: per level ``(B, N, C, H_l, W_l)`` of the key frame.
            lidar2img: ``(B, N, 4, 4)``.
            input_hw: ``(H, W)`` of the padded network input.
            radar_bev: ``(B, Q, C)`` the radar BEV on this encoder's grid (row-major).

        Returns:
            ``(B, Q, C)`` BEV features.
        """
        if radar_bev is None:
            raise ValueError('RCMFusionEncoder needs the radar BEV')
        assert radar_bev.shape[1] == self.num_queries, \
            f'radar BEV has {radar_bev.shape[1]} cells, the grid {self.num_queries}'
        # BEVFormer's value [prev_bev, input BEV queries] = RCM's [radar BEV, BEV query]
        return super().forward(mlvl_feats, lidar2img, input_hw, prev_bev=radar_bev,
                               radar_bev=radar_bev)
