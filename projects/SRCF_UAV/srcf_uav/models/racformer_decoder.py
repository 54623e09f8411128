"""RaCFormer decoder for one camera, on the SparseBEV-style layer of SRCF-UAV.

One layer (``RaCFormerDecoderLayer``, a ``SRCFUAVDecoderLayer`` without radar attention
and DVA fusion)::

    q += MLP(metric centre)                                   positional encoding
    q  = ScaleAdaptiveSelfAttention(q, centres)
    s  = RaySpatialTemporalSampling(q, box, ray, r_l)         G x P x R points per image
    m  = AdaptiveMixing(s, q)                                 V*P*R -> out_points
    b_r = RayBEVSampling_radar(q, centre, ray, r_l, radar BEV)   zeros without radar
    b_c = RayBEVSampling_lss(q, centre, ray, r_l, LSS BEV)
    q  = LN(Linear(3C -> C)(concat(m, b_r, b_c)))            RaCFormer's fusion
    q  = norm(q + FFN(q))
    cls = cls_branch(q)   delta = reg_branch(q)   box = polar_refine(box, delta)

``r_l`` is the ray radius of layer ``l`` (``ray_radius``, one per layer, m; RaCFormer
shrinks it over the layers), the ray the horizontal line from the camera centre
through the query centre.

Polar refinement (RaCFormer) of the centre, about the key camera's centre ``C``, the rest
as ``SRCFUAVDecoderLayer.refine_bbox``::

    theta = atan2(c_y - C_y, c_x - C_x) + (2 sigmoid(delta_0) - 1) * theta_step
    d     = max_distance * sigmoid(logit(||c - C||_xy / max_distance) + delta_1)
    z_n   = sigmoid(logit(z_n) + delta_2)

(``theta_step = fov / num_rays``: a query moves at most one ray spacing per layer.) The
state stays the project's query-space box, so the loss, the matching and the decoding
are SRCF-UAV's. ``polar_refine=False`` keeps the Cartesian logit update.
"""
import copy
from typing import List, Optional, Sequence

import torch
from mmdet3d.registry import MODELS
from torch import Tensor, nn

from .box_coding import LOG_H, LOG_L, LOG_W, normalize_xyz, query_centers, query_yaw
from .ray_sampling import RayBEVSampling, RaySpatialTemporalSampling, ray_directions
from .srcf_uav_decoder import SRCFUAVDecoder, SRCFUAVDecoderLayer, decoder_geometry

__all__ = ['RaCFormerDecoderLayer', 'RaCFormerDecoder']


def _logit(x: Tensor, eps: float = 1e-5) -> Tensor:
    x = x.clamp(eps, 1 - eps)
    return torch.log(x / (1 - x))


@MODELS.register_module()
class RaCFormerDecoderLayer(SRCFUAVDecoderLayer):
    """Args (besides ``SRCFUAVDecoderLayer``'s; ``radar_attn`` / ``fusion`` must be None):
        num_points (int): P box-relative image offsets per group.
        num_ray_points (int): R image ray points per offset (RaCFormer 3).
        bev_channels (int): channels of both BEV maps.
        bev_heads, bev_points, bev_ray_points (int): ``RayBEVSampling`` H, P, R
            (RaCFormer 4, 4, 5).
        bev_offset_range (float): m, ``RayBEVSampling.offset_range``.
        polar_refine (bool): the polar update (module docstring).
        max_distance (float): m, the distance normalisation of the polar update.
        centre_eps (float): refined normalised centres kept in [eps, 1 - eps].
    """

    def __init__(self,
                 pc_range: Sequence[float],
                 embed_dims: int = 256,
                 num_points: int = 4,
                 num_ray_points: int = 3,
                 num_groups: int = 4,
                 num_levels: int = 4,
                 offset_init_range: float = 0.5,
                 bev_channels: int = 256,
                 bev_heads: int = 4,
                 bev_points: int = 4,
                 bev_ray_points: int = 5,
                 bev_offset_range: float = 2.0,
                 polar_refine: bool = True,
                 max_distance: float = 50.0,
                 centre_eps: float = 1e-3,
                 **kwargs) -> None:
        assert kwargs.get('radar_attn') is None and kwargs.get('fusion') is None, \
            'RaCFormer has no radar self-attention / DVA fusion'
        super().__init__(pc_range, embed_dims=embed_dims, num_groups=num_groups,
                         num_points=num_points * num_ray_points, num_levels=num_levels,
                         offset_init_range=offset_init_range, **kwargs)
        # the ray version of the sampling (the mixing above already takes V * P * R)
        self.sampling = RaySpatialTemporalSampling(embed_dims, num_groups, num_points,
                                                   num_ray_points, num_levels,
                                                   offset_init_range)
        bev = dict(embed_dims=embed_dims, bev_channels=bev_channels, num_heads=bev_heads,
                   num_points=bev_points, num_ray_points=bev_ray_points, pc_range=pc_range,
                   offset_range=bev_offset_range)
        self.radar_bev_sampling = RayBEVSampling(**bev)
        self.lss_bev_sampling = RayBEVSampling(**bev)
        self.fusion_proj = nn.Linear(3 * embed_dims, embed_dims)
        self.fusion_norm = nn.LayerNorm(embed_dims)
        self.polar_refine = polar_refine
        self.max_distance = float(max_distance)
        self.centre_eps = float(centre_eps)

    def refine_bbox(self, query_bbox: Tensor, delta: Tensor, frame_dt: Optional[Tensor],
                    polar: Optional[dict] = None) -> Tensor:
        """``SRCFUAVDecoderLayer.refine_bbox`` with the polar centre update when
        ``polar`` (``cam_centre (B, 3)``, ``theta_step (B,)``) is given."""
        out = super().refine_bbox(query_bbox, delta, frame_dt)
        if not self.polar_refine or polar is None:
            return out
        c = query_centers(query_bbox, self.pc_range)                   # (B, Q, 3)
        C = polar['cam_centre'].to(c.dtype)[:, None]                   # (B, 1, 3)
        rel = c[..., :2] - C[..., :2]
        theta = torch.atan2(rel[..., 1], rel[..., 0])
        theta = theta + (2 * delta[..., 0].sigmoid() - 1) * \
            polar['theta_step'].to(c.dtype)[:, None]
        d_n = rel.norm(dim=-1) / self.max_distance
        d = torch.sigmoid(_logit(d_n) + delta[..., 1]) * self.max_distance
        z_n = torch.sigmoid(_logit(query_bbox[..., 2]) + delta[..., 2])
        xy = torch.stack([C[..., 0] + d * theta.cos(), C[..., 1] + d * theta.sin()], -1)
        xy_n = normalize_xyz(torch.cat([xy, c[..., 2:]], -1), self.pc_range)[..., :2]
        eps = self.centre_eps
        xyz_n = torch.cat([xy_n, z_n[..., None]], -1).clamp(eps, 1 - eps)
        return torch.cat([xyz_n, out[..., 3:]], -1)

    def forward(self, query_bbox: Tensor, query_feat: Tensor, mlvl_feats: List[Tensor],
                geometry: dict, bevs: dict, ray_radius: float,
                attn_mask: Optional[Tensor] = None):
        """Args:
            query_bbox (Tensor): (B, Q, 10). query_feat (Tensor): (B, Q, C).
            mlvl_feats (list[Tensor]): L levels ``(B, V, C, H_l, W_l)``.
            geometry (dict): ``decoder_geometry`` + ``polar`` (``cam_centre``,
                ``theta_step``).
            bevs (dict): ``radar`` (B, C_bev, Y, X) or None, ``lss`` (B, C_bev, Y, X).
            ray_radius (float): this layer's r (m).
            attn_mask (Tensor, optional): bool (Q, Q).

        Returns:
            tuple: query_feat (B, Q, C), cls_score (B, Q, classes), bbox_pred (B, Q, 10).
        """
        centers = query_centers(query_bbox, self.pc_range)
        query_feat = query_feat + self.pos_encoder(centers)
        query_feat = self.self_attn(query_feat, centers, attn_mask)
        ray = ray_directions(centers, geometry['polar']['cam_centre'])

        sizes = query_bbox[..., [LOG_L, LOG_W, LOG_H]].clamp(max=10.0).exp()
        yaw = query_yaw(query_bbox)
        velocity = query_bbox[..., 8:10]
        sampled = self.sampling(query_feat, centers, sizes, yaw, velocity, mlvl_feats,
                                geometry['lidar2img'], geometry['time_diff'],
                                geometry['pad_shape'], ray_dir=ray, ray_radius=ray_radius)
        mixed = self.mixing(sampled, query_feat)
        lss = self.lss_bev_sampling(query_feat, centers, ray, ray_radius, bevs['lss'])
        if bevs.get('radar') is not None:
            radar = self.radar_bev_sampling(query_feat, centers, ray, ray_radius,
                                            bevs['radar'])
        else:
            radar = torch.zeros_like(mixed)
        query_feat = self.fusion_norm(self.fusion_proj(torch.cat([mixed, radar, lss], -1)))
        query_feat = self.ffn_norm(query_feat + self.ffn(query_feat))

        cls_score = self.cls_branch(query_feat)
        delta = self.reg_branch(query_feat)
        bbox_pred = self.refine_bbox(query_bbox, delta, geometry.get('frame_dt'),
                                     geometry.get('polar'))
        return query_feat, cls_score, bbox_pred


@MODELS.register_module()
class RaCFormerDecoder(SRCFUAVDecoder):
    """L RaCFormer layers (shared weights by default, as RaCFormer / SparseBEV).

    Args:
        ray_radius (sequence of float): r (m) per layer, ``num_layers`` values.
        (the rest as ``SRCFUAVDecoder``; ``layer_cfg.type`` defaults to
        ``RaCFormerDecoderLayer``).
    """

    def __init__(self,
                 num_layers: int = 6,
                 ray_radius: Sequence[float] = (5.2, 4.2, 3.6, 2.9, 2.3, 1.9),
                 pc_range: Optional[Sequence[float]] = None,
                 share_weights: bool = True,
                 layer_cfg: Optional[dict] = None,
                 init_cfg: Optional[dict] = None) -> None:
        cfg = copy.deepcopy(dict(layer_cfg or {}))
        cfg.setdefault('type', 'RaCFormerDecoderLayer')
        super().__init__(num_layers, pc_range, share_weights, cfg, init_cfg)
        assert len(ray_radius) == num_layers, 'one ray radius per layer'
        self.ray_radius = [float(r) for r in ray_radius]

    def forward(self, query_bbox: Tensor, query_feat: Tensor, mlvl_feats: List[Tensor],
                metas: Sequence[dict], bevs: dict, geometry: Optional[dict] = None,
                attn_mask: Optional[Tensor] = None, **kwargs):
        """Per-layer ``cls_scores [(B, Q, classes)]`` and ``bbox_preds [(B, Q, 10)]``;
        ``geometry`` needs ``polar`` (``PolarQueryInit``'s geometry)."""
        B = query_bbox.shape[0]
        mlvl_feats = [self._as_bv(f, B) for f in mlvl_feats]
        if geometry is None:
            geometry = decoder_geometry(metas, query_bbox.device, self.num_images)
        cls_scores, bbox_preds = [], []
        for i in range(self.num_layers):
            layer = self.layers[0 if self.share_weights else i]
            query_feat, cls_score, bbox_pred = layer(
                query_bbox, query_feat, mlvl_feats, geometry, bevs, self.ray_radius[i],
                attn_mask)
            cls_scores.append(cls_score)
            bbox_preds.append(bbox_pred)
            query_bbox = bbox_pred.detach()
        return cls_scores, bbox_preds
