"""Adaptive mixing (AdaMixer / SparseBEV, SRCF-UAV section III-C).

Per query and group ``g`` the sampled features ``x_g (Pin, Cg)`` are mixed with
parameters generated from the query feature ``q``::

    M_g = channel_generator(q)[g]   (Cg, Cg)        S_g = point_generator(q)[g] (Pout, Pin)
    h = ReLU(LN_{Pin,Cg}(x_g @ M_g))                 channel mixing
    h = ReLU(LN_{Pout,Cg}(S_g @ h))                  point mixing
    out = norm(q + out_proj(concat_g h))             (G*Pout*Cg -> C), residual + LayerNorm

The generators are one ``Linear`` per kind (the same maths as SparseBEV's single
generator split into M and S, without the split copy); all queries and groups go through
batched matmuls, no Python loop.

``generator_dims = r`` (the leaner decoder; None = SparseBEV's full generators) makes the
generators low-rank: ``q -> generator_proj (C -> r) -> channel / point generator (r -> .)``,
i.e. each generator's ``C x N`` weight is constrained to rank r. It is a plain factorised
``Linear`` (no norm or activation between), so at r >= C it spans the full generators.

Cost (multiply-accumulates per query, C = embed dims, G groups, Cg = C / G)::

    channel generator  C * G * Cg^2            point generator  C * G * Pin * Pout
    channel mixing     G * Pin * Cg^2          point mixing     G * Pout * Pin * Cg
    output projection  G * Pout * Cg * C
    (low-rank: generator_proj C * r, and r in place of C in the two generators)

For C = 256, G = 4, Pin = 32 (4 images x 8 points), Pout = 128: 4.19 M + 4.19 M + 0.52 M
+ 1.05 M + 8.39 M = 18.4 M MAC per query (16.5 GMAC per layer for 900 queries), ~90 %
of it in the two generators and the output projection, i.e. three large GEMMs
(Q x C x 16384, Q x C x 16384, Q x 32768 x C) that run at BLAS speed. The generated
parameters and the mixed features take ``Q * G * (Cg^2 + Pin*Pout + Pout*Cg)`` floats
(~0.5 GB per layer for Q = 900 with autograd). ``flops_per_query`` returns the count.
SRCF-UAV-tiny's leaner setting, Pin = 16 (4 frames x 4 points), Pout = 32, r = 64: 0.02 +
1.05 + 0.13 + 0.26 + 0.13 + 2.10 = 3.7 M MAC per query (0.20x).
"""
from typing import Optional

import torch
import torch.nn.functional as F
from mmengine.model import BaseModule
from torch import Tensor, nn

from mmdet3d.registry import MODELS

__all__ = ['AdaptiveMixing']


@MODELS.register_module()
class AdaptiveMixing(BaseModule):
    """Args:
        embed_dims (int): C (query and sampled-feature width; divisible by num_groups).
        in_points (int): Pin = images x points per group (the sampling's V * P).
        out_points (int): Pout (SparseBEV 128).
        num_groups (int): G.
        generator_dims (int, optional): r, the rank of the low-rank generators (module
            docstring); None = full-rank generators from the query (SparseBEV).
    """

    def __init__(self,
                 embed_dims: int = 256,
                 in_points: int = 32,
                 out_points: int = 128,
                 num_groups: int = 4,
                 generator_dims: Optional[int] = None,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        assert embed_dims % num_groups == 0, 'embed_dims must be divisible by num_groups'
        self.embed_dims = embed_dims
        self.in_points = in_points
        self.out_points = out_points
        self.num_groups = num_groups
        self.group_dims = embed_dims // num_groups
        self.generator_dims = generator_dims
        Cg, G = self.group_dims, num_groups
        # low rank: one shared C -> r projection before both generators
        self.generator_proj = (nn.Identity() if generator_dims is None else
                               nn.Linear(embed_dims, generator_dims, bias=False))
        gen_in = embed_dims if generator_dims is None else generator_dims
        self.channel_generator = nn.Linear(gen_in, G * Cg * Cg)
        self.point_generator = nn.Linear(gen_in, G * out_points * in_points)
        self.out_proj = nn.Linear(G * out_points * Cg, embed_dims)
        self.norm = nn.LayerNorm(embed_dims)

    def init_weights(self) -> None:
        # SparseBEV / AdaMixer: the generated parameters start query-independent (bias
        # only); the query dependence is learnt.
        nn.init.zeros_(self.channel_generator.weight)
        nn.init.zeros_(self.point_generator.weight)
        self._is_init = True

    @staticmethod
    def flops_per_query(embed_dims: int = 256, in_points: int = 32, out_points: int = 128,
                        num_groups: int = 4, generator_dims: Optional[int] = None) -> dict:
        """Multiply-accumulates per query, by part (see the module docstring)."""
        C, G, Pin, Pout = embed_dims, num_groups, in_points, out_points
        Cg = C // G
        R = C if generator_dims is None else generator_dims     # the generators' input
        parts = dict(generator_proj=0 if generator_dims is None else C * R,
                     channel_generator=R * G * Cg * Cg, point_generator=R * G * Pin * Pout,
                     channel_mixing=G * Pin * Cg * Cg, point_mixing=G * Pout * Pin * Cg,
                     out_proj=G * Pout * Cg * C)
        parts['total'] = sum(parts.values())
        return parts

    def forward(self, x: Tensor, query: Tensor) -> Tensor:
        """Args:
            x (Tensor): (B, Q, G, Pin, Cg) sampled features.
            query (Tensor): (B, Q, C).

        Returns:
            Tensor: (B, Q, C) ``norm(query + out_proj(mixed))``.
        """
        B, Q, G, P, Cg = x.shape
        assert G == self.num_groups and P == self.in_points and Cg == self.group_dims, \
            f'expected (B, Q, {self.num_groups}, {self.in_points}, {self.group_dims}) ' \
            f'sampled features, got {tuple(x.shape)}'
        g = self.generator_proj(query)                              # (B, Q, r or C)
        M = self.channel_generator(g).view(B * Q, G, Cg, Cg)
        S = self.point_generator(g).view(B * Q, G, self.out_points, P)
        h = torch.matmul(x.reshape(B * Q, G, P, Cg), M)              # (BQ, G, Pin, Cg)
        h = F.relu_(F.layer_norm(h, (P, Cg)))       # in place: LN's backward keeps no output
        h = torch.matmul(S, h)                                       # (BQ, G, Pout, Cg)
        h = F.relu_(F.layer_norm(h, (self.out_points, Cg)))
        out = self.out_proj(h.reshape(B, Q, G * self.out_points * Cg))
        return self.norm(query + out)
