"""RCM-Fusion's radar-guided BEV attention (``shared/reference/baselines.md`` section 3):
BEVFormer's temporal self-attention machinery with the radar BEV in the history's place.

Symbols: ``B`` batch, ``Q = bev_h * bev_w`` BEV queries, ``C`` embed dims.

The value is ``[radar BEV, BEV query]`` (RCM's ``pts_bev`` stacked with the encoder's
input BEV queries, the same for every layer), so per query the offsets / weights come from
``concat(radar_bev, query + pos)`` and the heads sample both maps around the query's own
cell; the two results are averaged (``TemporalSelfAttention``'s code, which also keeps
every sample's own maps where the reference's ``value[:bs]`` mixes samples for
``bs > 1``). Unlike TSA there is no ``[query, query]`` fallback: the radar BEV is required.
"""
from typing import Optional

import torch
from mmdet3d.registry import MODELS
from torch import Tensor

from .temporal_self_attention import TemporalSelfAttention

__all__ = ['RadarGuidedBEVAttention']


@MODELS.register_module()
class RadarGuidedBEVAttention(TemporalSelfAttention):
    """TSA with value ``[radar BEV, BEV query]`` (module docstring); the arguments are
    ``TemporalSelfAttention``'s with ``num_bev_queue = 2`` (radar, query)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        assert self.num_bev_queue == 2, 'the value is [radar BEV, BEV query]'

    @staticmethod
    def make_value(radar_bev: Tensor, bev_query: Tensor) -> Tensor:
        """``(B, Q, C)`` x 2 -> the value ``(B, 2, Q, C)`` ``[radar BEV, BEV query]``."""
        return torch.stack([radar_bev.to(bev_query.dtype), bev_query], dim=1)

    def forward(self, query: Tensor, reference_points: Tensor, spatial_shapes: Tensor,
                level_start_index: Tensor, value: Optional[Tensor] = None,
                query_pos: Optional[Tensor] = None) -> Tensor:
        """As ``TemporalSelfAttention.forward`` with ``value (B, 2, Q, C)`` =
        ``make_value(radar_bev, bev_query)`` required -> ``(B, Q, C)``."""
        if value is None:
            raise ValueError('RadarGuidedBEVAttention needs the value [radar BEV, BEV query]')
        return super().forward(query, reference_points, spatial_shapes, level_start_index,
                               value, query_pos)
