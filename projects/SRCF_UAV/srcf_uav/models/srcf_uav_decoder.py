"""SRCF-UAV transformer decoder (paper section III-C) on a SparseBEV-style layer.

One layer (``SRCFUAVDecoderLayer``)::

    q += MLP(metric centre)                                  positional encoding
    q  = ScaleAdaptiveSelfAttention(q, centres)              residual + norm inside
    radar = radar_attn(radar)                                optional (None = off)
    s  = SpatialTemporalSampling(q, box, image features)     (B, Q, G, V*P, C/G)
    q  = fusion(q, centres, velocity, radar, radar_origin)   optional (None = off)
    q  = AdaptiveMixing(s, q)                                residual + norm inside
    q  = norm(q + FFN(q))
    cls = cls_branch(q)   delta = reg_branch(q)   box = refine(box, delta)

Refinement (query space of ``box_coding`` / ``docs/model_design.md``)::

    xyz_n   = sigmoid(logit(xyz_n) + delta[0:3])          stays in (0, 1)
    log wlh = log wlh + delta[3:6]                         residual on the log sizes
    sin/cos = delta[6:8]                                   replaced (SparseBEV)
    vx, vy  = delta[8:10] / dt_frame  (velocity_time_norm)  replaced (SparseBEV)

``dt_frame`` is the time from the key frame to the previous frame (``time_diff`` of the
first image of frame 1, i.e. image index ``num_cams``), as SparseBEV: the branch then
predicts a displacement per frame interval and the output is in m/s. Samples with a
single frame (or ``dt_frame < 1e-5``) use 1. ``velocity_time_norm=False`` predicts m/s
directly. Note SparseBEV *replaces* the log sizes; here they are refined residually.

The decoder (``SRCFUAVDecoder``) runs L layers (one shared layer as SparseBEV, or L
independent ones); the refined box, detached, is the next layer's input box; the radar
features updated by the radar self-attention carry over from layer to layer. With
``radar=None`` the radar self-attention and the fusion are skipped (image-only
SparseBEV baseline).
"""
import copy
from typing import List, Optional, Sequence, Tuple

import numpy as np
import torch
from mmengine.model import BaseModule, ModuleList
from torch import Tensor, nn

from mmdet3d.registry import MODELS

from .adaptive_mixing import AdaptiveMixing
from .box_coding import LOG_H, LOG_L, LOG_W, query_centers, query_yaw
from .ray_utils import meta_hw
from .scale_adaptive_attention import ScaleAdaptiveSelfAttention
from .spatial_temporal_sampling import SpatialTemporalSampling

__all__ = ['SRCFUAVDecoderLayer', 'SRCFUAVDecoder', 'decoder_geometry']


MIN_FRAME_DT = 1e-5        # s: a shorter key -> previous frame interval counts as none
NUMPY_DTYPES = {torch.float32: np.float32, torch.float64: np.float64}


def _inverse_sigmoid(x: Tensor, eps: float = 1e-5) -> Tensor:
    x = x.clamp(0, 1)
    return torch.log(x.clamp(min=eps) / (1 - x).clamp(min=eps))


def _input_shape(meta: dict) -> Tuple[int, int]:
    """(H, W) of the padded network input: ``batch_input_shape`` > ``pad_shape`` >
    ``img_shape`` (a per-image list -> the first)."""
    return meta_hw(meta, ('batch_input_shape', 'pad_shape', 'img_shape'))


def _stack(values, dtype) -> np.ndarray:
    return np.stack([v.detach().cpu().numpy() if isinstance(v, Tensor) else np.asarray(v)
                     for v in values]).astype(dtype)


def _stack_tensors(values, dtype: torch.dtype, device) -> Tensor:
    """``torch.stack`` of per-sample values, staying on the device when they are tensors
    (the detector's metas: no device -> host -> device round trip, a sync on a GPU, and
    a traced / exported graph keeps them as inputs), through numpy otherwise."""
    if all(isinstance(v, Tensor) for v in values):
        return torch.stack([v.to(device, dtype) for v in values])
    return torch.from_numpy(_stack(values, NUMPY_DTYPES[dtype])).to(device)


def _cams_per_frame(meta: dict, num_images: int) -> int:
    """Cameras per frame: ``num_cams``, else ``V // num_frames``, else 1 (``num_views``
    is V, all images, in this project's metainfo)."""
    if meta.get('num_cams'):
        return int(meta['num_cams'])
    if meta.get('num_frames'):
        return max(1, num_images // int(meta['num_frames']))
    return 1


def decoder_geometry(metas: Sequence[dict], device, num_images: Optional[int] = None
                     ) -> dict:
    """The per-image geometry the decoder needs, from the per-sample metainfo.

    Uses ``lidar2img (V, 4, 4)``, ``img_timestamp (V,)`` (absolute seconds; the
    difference to the key image is taken in float64 before float32; without it the
    precomputed ``time_diff (V,)`` = ``t_key - t_v`` is used, else zeros),
    ``batch_input_shape`` / ``pad_shape`` / ``img_shape``, ``num_cams`` (cameras per
    frame; else ``V // num_frames``; else 1) and ``radar_origin (3,)`` (default zeros).

    Returns:
        dict: ``lidar2img (B, V, 4, 4)``, ``time_diff (B, V)`` (``t_key - t_v``, >= 0 for
        history), ``pad_shape (H, W)``, ``frame_dt (B,)`` (key -> previous frame, 1 where
        there is none or it is < 1e-5), ``radar_origin (B, 3)``.
    """
    lidar2img = _stack_tensors([m['lidar2img'] for m in metas], torch.float32, device)
    B, V = lidar2img.shape[:2]
    if num_images is not None:
        assert V == num_images, f'the decoder is built for {num_images} images, got {V}'
    if all('img_timestamp' in m for m in metas):
        ts = _stack([m['img_timestamp'] for m in metas], np.float64).reshape(B, V)
        time_diff = torch.from_numpy((ts[:, :1] - ts).astype(np.float32)).to(device)
    elif all('time_diff' in m for m in metas):
        time_diff = _stack_tensors([m['time_diff'] for m in metas], torch.float32,
                                   device).reshape(B, V)
    else:
        time_diff = torch.zeros(B, V, device=device)
    num_cams = _cams_per_frame(metas[0], V)
    if V > num_cams:
        frame_dt = time_diff[:, num_cams]
        frame_dt = torch.where(frame_dt < MIN_FRAME_DT, torch.ones_like(frame_dt), frame_dt)
    else:
        frame_dt = torch.ones(B, device=device)
    if all(m.get('radar_origin') is not None for m in metas):
        origin = _stack_tensors([m['radar_origin'] for m in metas], torch.float32, device)
    else:
        origin = torch.zeros(B, 3, device=device)
    return dict(lidar2img=lidar2img, time_diff=time_diff, pad_shape=_input_shape(metas[0]),
                frame_dt=frame_dt, radar_origin=origin.reshape(B, 3))


def mlp_branch(embed_dims: int, out_dims: int, num_fcs: int, norm: bool) -> nn.Sequential:
    """A DETR prediction branch: num_fcs x (Linear [+ LayerNorm] + ReLU), then Linear."""
    layers = []
    for _ in range(num_fcs):
        layers.append(nn.Linear(embed_dims, embed_dims))
        if norm:
            layers.append(nn.LayerNorm(embed_dims))
        layers.append(nn.ReLU(inplace=True))
    layers.append(nn.Linear(embed_dims, out_dims))
    return nn.Sequential(*layers)


@MODELS.register_module()
class SRCFUAVDecoderLayer(BaseModule):
    """One decoder layer.

    Args:
        pc_range (6 floats): query-centre normalisation range.
        embed_dims (int): C.
        num_classes (int): classification outputs.
        num_images (int): V = frames x cameras per sample (fixes AdaptiveMixing's
            ``in_points = V * num_points``; the sampling itself takes any V).
        num_heads (int), dropout (float): query self-attention.
        num_groups, num_points, num_levels (int): sampling G, P, L.
        out_points (int): AdaptiveMixing Pout.
        generator_dims (int, optional): AdaptiveMixing's low-rank generator width r
            (None = SparseBEV's full-rank generators).
        ffn_hidden (int), ffn_drop (float): FFN.
        num_cls_fcs, num_reg_fcs (int): hidden Linear-LN-ReLU blocks of the branches.
        reg_norm (bool): LayerNorm in the regression branch (SparseBEV has none there).
        radar_attn (dict or None): ``RadarSelfAttention`` config (MODELS), None = off.
        fusion (dict or None): fusion config (MODELS, e.g. ``DVAFusion``), None = off.
        velocity_time_norm (bool): divide the predicted velocity by the frame interval
            (SparseBEV; see the module docstring).
        offset_init_range (float): SpatialTemporalSampling offset init.
        cls_prior_prob (float): initial class probability (focal-loss bias init).
    """

    def __init__(self,
                 pc_range: Sequence[float],
                 embed_dims: int = 256,
                 num_classes: int = 1,
                 num_images: int = 4,
                 num_heads: int = 8,
                 dropout: float = 0.1,
                 num_groups: int = 4,
                 num_points: int = 8,
                 num_levels: int = 4,
                 out_points: int = 128,
                 generator_dims: Optional[int] = None,
                 ffn_hidden: int = 512,
                 ffn_drop: float = 0.1,
                 num_cls_fcs: int = 2,
                 num_reg_fcs: int = 2,
                 reg_norm: bool = True,
                 code_size: int = 10,
                 radar_attn: Optional[dict] = None,
                 fusion: Optional[dict] = None,
                 velocity_time_norm: bool = True,
                 offset_init_range: float = 0.5,
                 cls_prior_prob: float = 0.01,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        assert code_size == 10, 'the query space is 10-D (docs/model_design.md)'
        self.pc_range = [float(v) for v in pc_range]
        assert len(self.pc_range) == 6, 'pc_range needs 6 values'
        self.embed_dims = embed_dims
        self.num_classes = num_classes
        self.num_images = num_images
        self.velocity_time_norm = velocity_time_norm
        self.cls_prior_prob = cls_prior_prob

        self.pos_encoder = nn.Sequential(
            nn.Linear(3, embed_dims), nn.LayerNorm(embed_dims), nn.ReLU(inplace=True),
            nn.Linear(embed_dims, embed_dims), nn.LayerNorm(embed_dims),
            nn.ReLU(inplace=True))
        self.self_attn = ScaleAdaptiveSelfAttention(embed_dims, num_heads, dropout)
        self.radar_attn = MODELS.build(radar_attn) if radar_attn is not None else None
        self.sampling = SpatialTemporalSampling(embed_dims, num_groups, num_points,
                                                num_levels, offset_init_range)
        self.fusion = MODELS.build(fusion) if fusion is not None else None
        self.mixing = AdaptiveMixing(embed_dims, num_images * num_points, out_points,
                                     num_groups, generator_dims)
        self.ffn = nn.Sequential(
            nn.Linear(embed_dims, ffn_hidden), nn.ReLU(inplace=True), nn.Dropout(ffn_drop),
            nn.Linear(ffn_hidden, embed_dims), nn.Dropout(ffn_drop))
        self.ffn_norm = nn.LayerNorm(embed_dims)
        self.cls_branch = mlp_branch(embed_dims, num_classes, num_cls_fcs, True)
        self.reg_branch = mlp_branch(embed_dims, code_size, num_reg_fcs, reg_norm)

    def init_weights(self) -> None:
        super().init_weights()
        p = self.cls_prior_prob
        nn.init.constant_(self.cls_branch[-1].bias, float(-np.log((1 - p) / p)))

    def refine_bbox(self, query_bbox: Tensor, delta: Tensor,
                    frame_dt: Optional[Tensor]) -> Tensor:
        """Query-space refinement (module docstring); ``frame_dt (B,)`` or None."""
        logit = _inverse_sigmoid(query_bbox[..., 0:3]) + delta[..., 0:3]
        # |logit| <= 13.8 keeps sigmoid strictly inside (0, 1) in float32
        xyz = torch.sigmoid(logit.clamp(-13.8, 13.8))
        log_size = query_bbox[..., 3:6] + delta[..., 3:6]
        rot = delta[..., 6:8]
        vel = delta[..., 8:10]
        if self.velocity_time_norm and frame_dt is not None:
            vel = vel / frame_dt.to(vel.dtype)[:, None, None]
        return torch.cat([xyz, log_size, rot, vel], dim=-1)

    def forward(self, query_bbox: Tensor, query_feat: Tensor, mlvl_feats: List[Tensor],
                geometry: dict, radar=None, attn_mask: Optional[Tensor] = None):
        """Args:
            query_bbox (Tensor): (B, Q, 10) query space.
            query_feat (Tensor): (B, Q, C).
            mlvl_feats (list[Tensor]): L levels ``(B, V, C, H_l, W_l)``.
            geometry (dict): ``decoder_geometry`` output.
            radar (RadarFeatures or None).
            attn_mask (Tensor, optional): bool (Q, Q), True = blocked.

        Returns:
            tuple: query_feat (B, Q, C), cls_score (B, Q, num_classes), bbox_pred
            (B, Q, 10), radar (updated or None).
        """
        centers = query_centers(query_bbox, self.pc_range)          # (B, Q, 3) metric
        query_feat = query_feat + self.pos_encoder(centers)
        query_feat = self.self_attn(query_feat, centers, attn_mask)
        if radar is not None and self.radar_attn is not None:
            radar = self.radar_attn(radar)

        # (x_size, y_size, z_size) = (l, w, h); clamp keeps exp finite for wild boxes
        sizes = query_bbox[..., [LOG_L, LOG_W, LOG_H]].clamp(max=10.0).exp()
        yaw = query_yaw(query_bbox)
        velocity = query_bbox[..., 8:10]
        sampled = self.sampling(query_feat, centers, sizes, yaw, velocity, mlvl_feats,
                                geometry['lidar2img'], geometry['time_diff'],
                                geometry['pad_shape'])
        if radar is not None and self.fusion is not None:
            query_feat = self.fusion(query_feat, centers, velocity, radar,
                                     geometry['radar_origin'])
        query_feat = self.mixing(sampled, query_feat)
        query_feat = self.ffn_norm(query_feat + self.ffn(query_feat))

        cls_score = self.cls_branch(query_feat)
        delta = self.reg_branch(query_feat)
        frame_dt = geometry.get('frame_dt')
        bbox_pred = self.refine_bbox(query_bbox, delta, frame_dt)
        return query_feat, cls_score, bbox_pred, radar


@MODELS.register_module()
class SRCFUAVDecoder(BaseModule):
    """L refinement layers.

    Args:
        num_layers (int): L.
        pc_range (6 floats): passed to the layers (unless the layer config has one).
        share_weights (bool): one layer applied L times (SparseBEV) or L layers.
        layer_cfg (dict): ``SRCFUAVDecoderLayer`` kwargs (``type`` optional).
    """

    def __init__(self,
                 num_layers: int = 6,
                 pc_range: Optional[Sequence[float]] = None,
                 share_weights: bool = True,
                 layer_cfg: Optional[dict] = None,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        cfg = dict(layer_cfg or {})
        cfg.setdefault('type', 'SRCFUAVDecoderLayer')
        if pc_range is not None:
            cfg.setdefault('pc_range', list(pc_range))
        self.num_layers = num_layers
        self.share_weights = share_weights
        n = 1 if share_weights else num_layers
        self.layers = ModuleList([MODELS.build(copy.deepcopy(cfg)) for _ in range(n)])
        self.num_images = self.layers[0].num_images

    @staticmethod
    def _as_bv(feat: Tensor, B: int) -> Tensor:
        if feat.dim() == 4:                                          # (B*V, C, H, W)
            return feat.view(B, feat.shape[0] // B, *feat.shape[1:])
        return feat

    def forward(self, query_bbox: Tensor, query_feat: Tensor, mlvl_feats: List[Tensor],
                metas: Sequence[dict], radar=None, attn_mask: Optional[Tensor] = None,
                geometry: Optional[dict] = None):
        """Args:
            query_bbox (Tensor): (B, Q, 10) initial boxes (query space).
            query_feat (Tensor): (B, Q, C).
            mlvl_feats (list[Tensor]): per level ``(B, V, C, H_l, W_l)`` (or
                ``(B*V, C, H_l, W_l)``), key frame's images first.
            metas (list[dict]): per-sample metainfo (see ``decoder_geometry``).
            radar (RadarFeatures or None): None = image only.
            attn_mask (Tensor, optional): bool (Q, Q) self-attention mask.
            geometry (dict, optional): precomputed ``decoder_geometry(metas, ...)``.

        Returns:
            tuple(list[Tensor], list[Tensor]): per layer ``cls_scores (B, Q, classes)``
            and ``bbox_preds (B, Q, 10)``.
        """
        B = query_bbox.shape[0]
        mlvl_feats = [self._as_bv(f, B) for f in mlvl_feats]
        if geometry is None:
            geometry = decoder_geometry(metas, query_bbox.device, self.num_images)
        cls_scores, bbox_preds = [], []
        for i in range(self.num_layers):
            layer = self.layers[0 if self.share_weights else i]
            query_feat, cls_score, bbox_pred, radar = layer(
                query_bbox, query_feat, mlvl_feats, geometry, radar, attn_mask)
            cls_scores.append(cls_score)
            bbox_preds.append(bbox_pred)
            query_bbox = bbox_pred.detach()
        return cls_scores, bbox_preds
