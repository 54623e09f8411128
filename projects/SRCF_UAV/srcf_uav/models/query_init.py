"""``RadarImageQueryInit``: radar + 2D-proposal + uniform query initialisation (III-B).

A fixed number of queries ``Q = num_uniform + num_radar + num_proposal``, in that order:

* **uniform** (``num_uniform``): a BEV grid over ``pc_range`` (x, y) at ``uniform_height``
  (see :func:`bev_grid` for how the count maps to the grid).
* **radar** (``num_radar``): radar points that are real (``mask``), have
  ``|v_r|`` in ``radar_velocity_range``, lie inside ``pc_range``, project into the key
  image with positive depth (the camera FoV) and, optionally, ``conf >= radar_min_conf``;
  the ``num_radar`` ranked first by ``radar_rank`` become queries centred
  on the point, with the Doppler-consistent velocity ``v_r * u[:2]``, ``u`` the unit line
  of sight from ``radar_origin`` (the xy part of the smallest 3D velocity whose radial
  component is ``v_r``). ``radar_rank``: ``'conf'`` (the rcs, dBsm: large static
  structures first), or ``'snr'`` (rcs - 40 log10 range + a constant, the radar
  equation's echo strength: what the radar's own CFAR ranks by, no preference for big
  objects far away), or ``'learned'`` (the logits of a ``RadarObjectness`` head on the
  encoded points, ``radar_objectness``: a drone score learnt from the GT, our
  addition). With a Doppler radar's ``v_max`` the measured ``v_r`` is already wrapped
  into ``[-v_max, v_max)``, so ``radar_velocity_range`` past ``v_max`` filters nothing:
  a mover filter is ``(threshold, v_max)``.
* **proposal** (``num_proposal = num_proposals x num_depths``): the top ``num_proposals``
  peaks of the proposal head on the key frame, each a ray through ``K^-1``, the
  camera-to-world ``R`` and the camera centre (eqs. 1-4, from the key image's
  ``lidar2img`` after augmentation), with ``num_depths`` points uniform in camera depth
  over ``[depth_min, depth_max]`` (clipped to the part of the ray inside ``pc_range`` when
  ``clip_rays_to_range``). Order: proposal-major (``p * num_depths + d``).
  ``proposal_mode='3d'`` keeps the 3D points (the paper), ``'bev'`` (RayFormer-style)
  keeps their (x, y) and puts z at ``uniform_height`` (the clipping then uses x, y only).

A radar slot without a valid point, or a proposal slot whose score is below
``proposal_score_thr`` (or beyond the heatmap's size), is *filled*: it takes the position
of the same slot in a fill grid (:func:`bev_grid` with that block's count, at
``uniform_height``), zero velocity and the uniform embedding, so shapes never change.

With ``learn_uniform_boxes`` (SparseBEV's learned query boxes) the uniform block's centres
and sizes are parameters, initialised to the grid and ``size_prior`` (centres kept inside
the range by a sigmoid), learnt with the rest of the model: the baseline's queries then
move to where drones are rather than staying on a grid at one height.

With ``radar_objectness`` (our addition, not in the paper) the module also scores every
encoded radar point (``RadarObjectness``, trained by
:meth:`RadarImageQueryInit.objectness_loss` on the GT centres), and each valid radar
query's feature gets ``objectness_embed(s)``, ``s`` the sigmoid of its point's score
(detached; last layer zero at start): the decoder's classifier starts from a point-level
drone score learnt on every radar point.

With ``heatmap_prior`` (our addition, not in the paper) every query's feature also gets
``heatmap_embed(h)``, ``h`` the proposal head's heatmap (the max over classes, detached) read
bilinearly where the query's initial centre projects into the key image (0 behind the
camera or outside the image): the 2D detector's evidence at a radar point or a uniform
query, which the decoder's classifier would otherwise have to learn to read from the
sampled features. ``heatmap_embed``'s last layer starts at zero, so an untrained prior
changes nothing.

State per query (query space, ``box_coding``): normalised centre (clamped to
``[centre_eps, 1 - centre_eps]``), ``log`` of ``size_prior = (w, l, h)``, yaw 0
(sin 0, cos 1), velocity (0, or Doppler for radar queries). Feature: a learned embedding
per source (uniform / radar / proposal) + an MLP positional encoding of the normalised
centre. Proposal positions carry no gradient (the peaks are discrete); the proposal head
learns from its own loss (:meth:`RadarImageQueryInit.loss`).
"""
import math
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from mmdet3d.registry import MODELS
from mmengine.model import BaseModule
from mmengine.structures import InstanceData
from torch import Tensor

from .box_coding import denormalize_xyz, normalize_xyz
from .proposal_head import UAVProposalHead, input_shape_of
from .ray_utils import (clip_rays_to_range, in_image, key_lidar2img, linspace_depths, meta_hw,
                        project_points, rays_from_lidar2img)

SOURCE_UNIFORM, SOURCE_RADAR, SOURCE_PROPOSAL, SOURCE_FILLED = 0, 1, 2, 3
RADAR_RANKS = ('conf', 'snr', 'learned')
# radar equation: echo power ~ rcs / R^4, i.e. SNR (dB) = rcs (dBsm) - 40 log10 R + const
RADAR_RANGE_EXPONENT_DB = 40.0
MIN_RANGE_M = 1e-3            # range floor of the SNR ranking's log


# ----------------------------------------------------------------------------- helpers
def bev_grid(num: int, pc_range: Sequence[float], height: float,
             grid: Optional[Sequence[int]] = None) -> Tensor:
    """``num`` BEV points ``(num, 3)`` over ``pc_range``'s (x, y) at z = ``height``.

    Cell centres of an ``nx x ny`` grid (x fastest). ``grid=(nx, ny)`` sets it
    (``nx * ny == num``); otherwise the factor pair ``nx * ny == num`` whose aspect
    ``nx / ny`` is closest to the range's ``L_x / L_y``; if even that is off by more than
    2x (e.g. a prime ``num``), a ``ceil`` grid with ``ny = round(sqrt(num L_y / L_x))`` is
    built and ``num`` of its points are taken at evenly spaced indices (first and last
    cells included).
    """
    if num <= 0:
        return torch.zeros(0, 3)
    x0, y0, _, x1, y1, _ = [float(v) for v in pc_range]
    lx, ly = x1 - x0, y1 - y0
    target = math.log(lx / ly)
    subsample = False
    if grid is not None:
        nx, ny = int(grid[0]), int(grid[1])
        assert nx * ny == num, f'uniform grid {nx}x{ny} != {num} queries'
    else:
        pairs = [(d, num // d) for d in range(1, num + 1) if num % d == 0]
        nx, ny = min(pairs, key=lambda p: abs(math.log(p[0] / p[1]) - target))
        if abs(math.log(nx / ny) - target) > math.log(2.0):
            ny = max(1, int(round(math.sqrt(num * ly / lx))))
            nx = int(math.ceil(num / ny))
            subsample = nx * ny != num
    xs = x0 + (torch.arange(nx, dtype=torch.float64) + 0.5) * lx / nx
    ys = y0 + (torch.arange(ny, dtype=torch.float64) + 0.5) * ly / ny
    gy, gx = torch.meshgrid(ys, xs, indexing='ij')
    pts = torch.stack([gx.reshape(-1), gy.reshape(-1),
                       torch.full((nx * ny,), float(height), dtype=torch.float64)], -1)
    if subsample:
        idx = torch.linspace(0, nx * ny - 1, num, dtype=torch.float64).round().long()
        pts = pts[idx]
    return pts.float()


def _field(obj, name: str):
    """``obj.name`` or ``obj[name]`` (RadarFeatures dataclass or dict)."""
    if isinstance(obj, dict):
        return obj.get(name)
    return getattr(obj, name, None)


def _meta_tensor(meta: dict, key: str, device, dtype=torch.float64) -> Optional[Tensor]:
    if key not in meta or meta[key] is None:
        return None
    v = meta[key]
    if isinstance(v, (list, tuple)) and len(v) and isinstance(v[0], Tensor):
        v = torch.stack(list(v))
    return torch.as_tensor(np.asarray(v) if not isinstance(v, Tensor) else v,
                           dtype=dtype).to(device)


def _radar_origins(metas: List[dict], device, dtype) -> Tensor:
    """``(B, 3)`` radar positions (``radar_origin``, zeros when absent)."""
    return torch.stack([
        _meta_tensor(m, 'radar_origin', device) if 'radar_origin' in m
        else torch.zeros(3, dtype=torch.float64, device=device) for m in metas]).to(dtype)


def _img_hw(meta: dict) -> Tuple[int, int]:
    """(H, W) of the valid key image (``img_shape``, else ``pad_shape`` / batch shape)."""
    return meta_hw(meta, ('img_shape', 'pad_shape', 'batch_input_shape'))


def heatmap_at_points(heatmap: Tensor, xyz: Tensor, lidar2img: Tensor,
                      input_hw: Sequence[int], eps: float = 1e-3) -> Tensor:
    """The heatmap ``(B, K, H, W)`` (max over K) read bilinearly where the points ``xyz
    (B, Q, 3)`` project through ``lidar2img (B, 4, 4)`` into the network input of size
    ``input_hw`` -> ``(B, Q)``; 0 for points behind the camera (depth <= eps) or outside.

    The heatmap's cell ``i`` covers input pixels ``[i s, (i + 1) s)`` (CenterNet, as
    ``UAVProposalHead``), i.e. ``grid_sample`` with ``align_corners=False`` on
    ``u / W_in``."""
    uv, depth = project_points(xyz, lidar2img.to(xyz.dtype))
    in_h, in_w = float(input_hw[0]), float(input_hw[1])
    grid = torch.stack([uv[..., 0] / in_w, uv[..., 1] / in_h], -1) * 2 - 1   # (B, Q, 2)
    hm = heatmap.amax(1, keepdim=True).to(xyz.dtype)                         # (B, 1, H, W)
    val = F.grid_sample(hm, grid.unsqueeze(1), mode='bilinear', padding_mode='zeros',
                        align_corners=False)[:, 0, 0]                        # (B, Q)
    return torch.where(depth > eps, val, torch.zeros_like(val))


def _parse_depths(proposal_depths) -> Tuple[Optional[Tuple[float, float]], Tensor]:
    """-> ((depth_min, depth_max) or None, depths (D,)).

    ``dict(depth_min, depth_max, num_depths)`` (uniform, clippable) or an explicit list of
    depths (used as they are, no clipping)."""
    if isinstance(proposal_depths, dict):
        dmin = float(proposal_depths['depth_min'])
        dmax = float(proposal_depths['depth_max'])
        num = int(proposal_depths['num_depths'])
        assert num >= 1 and dmax >= dmin > 0, f'bad proposal_depths {proposal_depths}'
        return (dmin, dmax), linspace_depths(dmin, dmax, num)
    depths = torch.as_tensor([float(d) for d in proposal_depths])
    assert depths.numel() >= 1 and bool((depths > 0).all()), 'depths must be > 0'
    return None, depths


# ----------------------------------------------------------------------------- module
@MODELS.register_module()
class RadarImageQueryInit(BaseModule):
    """Radar and image assisted query initialisation (see the module docstring).

    Args:
        num_uniform, num_radar, num_proposal (int): query counts per source
            (``num_proposal`` = proposals x depths; 0 disables a source).
        proposal_depths (dict | list): ``dict(depth_min, depth_max, num_depths)`` or an
            explicit list of camera depths (m).
        proposal_mode (str): ``'3d'`` (paper) or ``'bev'`` (RayFormer-style).
        uniform_height (float): z (m, box centre) of the uniform / bev / filled queries.
        radar_velocity_range (tuple | None): ``(min, max)`` of ``|v_r|`` (m/s), inclusive.
        size_prior (tuple): ``(w, l, h)`` (m) of every initial query.
        embed_dims (int): C.
        proposal_head (dict | None): ``UAVProposalHead`` config, or a bare head config
            (``type='mmdet.CenterNetHead'``) which is wrapped with ``proposal_level``.
        pc_range (tuple): ``(x_min, y_min, z_min, x_max, y_max, z_max)``.
        proposal_level (int): FPN level of a wrapped bare head.
        proposal_score_thr (float): proposals scoring below are filled.
        radar_min_conf (float | None): radar points with ``conf`` below are dropped.
        radar_rank (str): ``'conf'``, ``'snr'`` or ``'learned'`` (module docstring).
        fov_margin (float): pixels a radar point may lie outside the key image.
        clip_rays_to_range (bool): sample depths in the part of the ray inside pc_range.
        uniform_grid (tuple | None): ``(nx, ny)`` of the uniform grid (default: automatic).
        centre_eps (float): normalised centres are clamped to ``[eps, 1 - eps]``.
        learn_uniform_boxes (bool): the uniform queries' centres and log sizes are learnt
            (SparseBEV) instead of fixed.
        heatmap_prior (bool): add the proposal heatmap at each query's projection to its
            feature (module docstring; needs a proposal head).
        radar_objectness (dict | None): ``RadarObjectness`` config (``embed_dims`` filled
            from this module's): score the radar points, feed the score to the radar
            queries and, with ``radar_rank='learned'``, rank them by it.
    """

    def __init__(self,
                 num_uniform: int = 900,
                 num_radar: int = 0,
                 num_proposal: int = 0,
                 proposal_depths: Union[dict, Sequence[float]] = dict(
                     depth_min=2.0, depth_max=40.0, num_depths=8),
                 proposal_mode: str = '3d',
                 uniform_height: float = 0.0,
                 radar_velocity_range: Optional[Sequence[float]] = (0.0, float('inf')),
                 size_prior: Sequence[float] = (0.4, 0.4, 0.2),
                 embed_dims: int = 256,
                 proposal_head: Optional[dict] = None,
                 pc_range: Sequence[float] = (-40.0, 0.0, -5.0, 40.0, 40.0, 20.0),
                 proposal_level: int = 0,
                 proposal_score_thr: float = 0.05,
                 radar_min_conf: Optional[float] = None,
                 radar_rank: str = 'conf',
                 fov_margin: float = 0.0,
                 clip_rays_to_range: bool = True,
                 uniform_grid: Optional[Sequence[int]] = None,
                 centre_eps: float = 1e-3,
                 learn_uniform_boxes: bool = False,
                 heatmap_prior: bool = False,
                 radar_objectness: Optional[dict] = None,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        assert proposal_mode in ('3d', 'bev'), f'proposal_mode {proposal_mode!r}'
        assert min(num_uniform, num_radar, num_proposal) >= 0
        self.num_uniform, self.num_radar, self.num_proposal = \
            int(num_uniform), int(num_radar), int(num_proposal)
        self.num_queries = self.num_uniform + self.num_radar + self.num_proposal
        assert self.num_queries > 0, 'no queries configured'
        self.proposal_mode = proposal_mode
        self.uniform_height = float(uniform_height)
        self.radar_velocity_range = None if radar_velocity_range is None else \
            (float(radar_velocity_range[0]), float(radar_velocity_range[1]))
        assert len(size_prior) == 3 and min(size_prior) > 0, 'size_prior = (w, l, h) > 0'
        self.embed_dims = embed_dims
        self.pc_range = tuple(float(v) for v in pc_range)
        self.proposal_score_thr = float(proposal_score_thr)
        self.radar_min_conf = radar_min_conf
        assert radar_rank in RADAR_RANKS, f'radar_rank {radar_rank!r} not in {RADAR_RANKS}'
        self.radar_rank = radar_rank
        self.fov_margin = float(fov_margin)
        self.clip_rays_to_range = clip_rays_to_range
        self.centre_eps = float(centre_eps)

        self.depth_interval, depths = _parse_depths(proposal_depths)
        self.num_depths = depths.numel()
        self.register_buffer('depths', depths, persistent=False)
        if self.num_proposal:
            assert self.num_proposal % self.num_depths == 0, \
                f'num_proposal {num_proposal} must be proposals x {self.num_depths} depths'
        self.num_proposals = self.num_proposal // self.num_depths

        self.proposal_head = None
        if proposal_head is not None:
            cfg = dict(proposal_head)
            t = cfg.get('type')
            is_wrapper = t is UAVProposalHead or (
                isinstance(t, str) and t.split('.')[-1] == 'UAVProposalHead')
            if not is_wrapper:  # a bare head (e.g. mmdet.CenterNetHead): wrap it
                cfg = dict(type=UAVProposalHead, head=cfg, level=proposal_level,
                           num_proposals=max(self.num_proposals, 1))
            self.proposal_head = MODELS.build(cfg)
        assert self.num_proposal == 0 or self.proposal_head is not None, \
            'num_proposal > 0 needs a proposal_head'

        h = self.uniform_height
        self.register_buffer('uniform_xyz', bev_grid(self.num_uniform, pc_range, h,
                                                     uniform_grid), persistent=False)
        self.register_buffer('radar_fill_xyz', bev_grid(self.num_radar, pc_range, h),
                             persistent=False)
        self.register_buffer('proposal_fill_xyz', bev_grid(self.num_proposal, pc_range, h),
                             persistent=False)
        self.register_buffer('log_size', torch.tensor(size_prior, dtype=torch.float32).log(),
                             persistent=False)

        self.uniform_box = None
        if learn_uniform_boxes and self.num_uniform:
            # (num_uniform, 6): logit of the normalised centre, log (w, l, h)
            xyz_n = normalize_xyz(self.uniform_xyz, pc_range).clamp(
                self.centre_eps, 1 - self.centre_eps)
            self.uniform_box = nn.Parameter(torch.cat(
                [torch.logit(xyz_n), self.log_size.expand(self.num_uniform, 3)], -1))

        self.source_embed = nn.Embedding(3, embed_dims)
        self.pos_encoder = nn.Sequential(
            nn.Linear(3, embed_dims), nn.LayerNorm(embed_dims), nn.ReLU(inplace=True),
            nn.Linear(embed_dims, embed_dims))
        self.heatmap_embed = None
        if heatmap_prior:
            if self.proposal_head is None:
                raise ValueError('RadarImageQueryInit: heatmap_prior needs a proposal_head')
            self.heatmap_embed = self._scalar_embed(embed_dims)
        self.radar_objectness = self.objectness_embed = None
        if radar_objectness is not None:
            cfg = dict(radar_objectness)
            cfg.setdefault('type', 'RadarObjectness')
            cfg.setdefault('embed_dims', embed_dims)
            self.radar_objectness = MODELS.build(cfg)
            self.objectness_embed = self._scalar_embed(embed_dims)
        if radar_rank == 'learned' and self.radar_objectness is None:
            raise ValueError("RadarImageQueryInit: radar_rank='learned' needs "
                             'radar_objectness')

    @classmethod
    def _scalar_embed(cls, embed_dims: int) -> nn.Sequential:
        """A scalar prior -> ``(..., C)`` feature MLP whose last layer starts at zero
        (``heatmap_embed``, ``objectness_embed``: an untrained prior adds nothing)."""
        mlp = nn.Sequential(nn.Linear(1, embed_dims), nn.ReLU(inplace=True),
                            nn.Linear(embed_dims, embed_dims))
        cls._zero_last(mlp)
        return mlp

    @staticmethod
    def _zero_last(mlp: nn.Sequential) -> None:
        nn.init.zeros_(mlp[-1].weight)
        nn.init.zeros_(mlp[-1].bias)

    def init_weights(self) -> None:
        super().init_weights()
        for embed in (self.heatmap_embed, self.objectness_embed):
            if embed is not None:   # an untrained prior adds nothing
                self._zero_last(embed)

    # ------------------------------------------------------------------ sources
    def _radar_queries(self, radar, metas: List[dict], B: int, device, dtype,
                       logits: Optional[Tensor] = None
                       ) -> Tuple[Tensor, Tensor, Tensor, Tensor]:
        """-> xyz (B, R, 3), vel (B, R, 2), valid (B, R), the selected points' objectness
        logits (B, R) (0 where there is none; ``logits (B, N)`` from ``radar_objectness``)."""
        R = self.num_radar
        xyz_out = self.radar_fill_xyz.to(device, dtype).unsqueeze(0).repeat(B, 1, 1)
        vel_out = xyz_out.new_zeros(B, R, 2)
        valid_out = torch.zeros(B, R, dtype=torch.bool, device=device)
        logit_out = xyz_out.new_zeros(B, R)
        if radar is None or _field(radar, 'xyz') is None:
            return xyz_out, vel_out, valid_out, logit_out
        xyz = _field(radar, 'xyz').to(device, dtype)
        N = xyz.shape[1]
        if N == 0:
            return xyz_out, vel_out, valid_out, logit_out
        vr = _field(radar, 'vr').to(device, dtype)
        conf = _field(radar, 'conf')
        conf = torch.zeros_like(vr) if conf is None else conf.to(device, dtype)
        mask = _field(radar, 'mask')
        valid = torch.ones_like(vr, dtype=torch.bool) if mask is None else mask.to(device).bool()
        if self.radar_velocity_range is not None:
            vmin, vmax = self.radar_velocity_range
            valid = valid & (vr.abs() >= vmin) & (vr.abs() <= vmax)
        if self.radar_min_conf is not None:
            valid = valid & (conf >= self.radar_min_conf)
        pcr = torch.as_tensor(self.pc_range, device=device, dtype=dtype)
        valid = valid & ((xyz >= pcr[:3]) & (xyz <= pcr[3:])).all(-1)
        # camera FoV: projects into the key image with positive depth
        l2i = torch.stack([key_lidar2img(m, device) for m in metas]).to(dtype)
        uv, depth = project_points(xyz, l2i)
        for b in range(B):
            h, w = _img_hw(metas[b])
            m = self.fov_margin
            inside = in_image(uv[b] + m, depth[b], (h + 2 * m, w + 2 * m))
            valid[b] = valid[b] & inside
        origin = _radar_origins(metas, device, dtype).unsqueeze(1)       # (B, 1, 3)
        rank = conf
        if self.radar_rank == 'snr':
            rng = (xyz - origin).norm(dim=-1)
            rank = conf - RADAR_RANGE_EXPONENT_DB * rng.clamp(min=MIN_RANGE_M).log10()
        elif self.radar_rank == 'learned':
            if logits is None:
                raise ValueError("RadarImageQueryInit: radar_rank='learned' needs the radar "
                                 'features (RadarFeatures.feats) to score the points')
            rank = logits.detach().to(dtype)
        score = torch.where(valid, rank, torch.full_like(rank, -float('inf')))
        k = min(R, N)
        top, idx = score.topk(k, dim=1)
        sel_valid = torch.isfinite(top)
        sel_xyz = torch.gather(xyz, 1, idx.unsqueeze(-1).expand(-1, -1, 3))
        sel_vr = torch.gather(vr, 1, idx)
        los = sel_xyz - origin
        los = los / los.norm(dim=-1, keepdim=True).clamp(min=1e-6)
        sel_vel = sel_vr.unsqueeze(-1) * los[..., :2]
        xyz_out[:, :k] = torch.where(sel_valid.unsqueeze(-1), sel_xyz, xyz_out[:, :k])
        vel_out[:, :k] = torch.where(sel_valid.unsqueeze(-1), sel_vel, vel_out[:, :k])
        valid_out[:, :k] = sel_valid
        if logits is not None:
            sel_logit = torch.gather(logits.to(dtype), 1, idx)
            logit_out[:, :k] = torch.where(sel_valid, sel_logit, logit_out[:, :k])
        return xyz_out, vel_out, valid_out, logit_out

    def _proposal_queries(self, proposals: Dict[str, Tensor], metas: List[dict], B: int,
                          device, dtype) -> Tuple[Tensor, Tensor]:
        """-> xyz (B, num_proposal, 3), valid (B, num_proposal)."""
        P, D = self.num_proposals, self.num_depths
        centers = proposals['centers'].to(device)
        scores = proposals['scores'].to(device)
        k = centers.shape[1]
        if k < P:  # heatmap smaller than the asked k: pad as invalid
            centers = torch.cat([centers, centers.new_zeros(B, P - k, 2)], 1)
            scores = torch.cat([scores, scores.new_full((B, P - k), -1.0)], 1)
        centers, scores = centers[:, :P], scores[:, :P]
        valid = scores >= self.proposal_score_thr  # (B, P)
        # rays in float64 from the key image's lidar2img (eqs. 1-4, as the RQ
        # decomposition's K, R, C give them; ray_utils.rays_from_lidar2img)
        l2i = torch.stack([key_lidar2img(m, device) for m in metas])
        origins, dirs = rays_from_lidar2img(centers.double(), l2i)   # (B, P, 3)
        depths = self.depths.to(device, torch.float64)
        if self.clip_rays_to_range and self.depth_interval is not None:
            dims = (0, 1, 2) if self.proposal_mode == '3d' else (0, 1)
            # the box shrunk by centre_eps, so the clamp below leaves ray points alone
            pcr = torch.as_tensor(self.pc_range, dtype=torch.float64, device=device)
            margin = (pcr[3:] - pcr[:3]) * self.centre_eps
            box = torch.cat([pcr[:3] + margin, pcr[3:] - margin])
            near, far, _ = clip_rays_to_range(origins, dirs, *self.depth_interval, box, dims)
            dmin, dmax = self.depth_interval
            frac = (depths - dmin) / max(dmax - dmin, 1e-12) if D > 1 else \
                depths.new_full((1,), 0.5)
            depths = near.unsqueeze(-1) + frac * (far - near).unsqueeze(-1)  # (B, P, D)
        pts = origins.unsqueeze(-2) + depths.unsqueeze(-1) * dirs.unsqueeze(-2)
        if self.proposal_mode == 'bev':
            pts = torch.cat([pts[..., :2], torch.full_like(pts[..., 2:], self.uniform_height)],
                            -1)
        pts = pts.reshape(B, P * D, 3).to(dtype)
        valid = valid.unsqueeze(-1).expand(B, P, D).reshape(B, P * D)
        fill = self.proposal_fill_xyz.to(device, dtype).unsqueeze(0).expand(B, -1, -1)
        return torch.where(valid.unsqueeze(-1), pts, fill), valid

    # ------------------------------------------------------------------ forward
    def forward(self, key_feats: List[Tensor], radar=None,
                metas: Optional[List[dict]] = None) -> Dict[str, object]:
        """Initial queries.

        Args:
            key_feats: the key frame's FPN levels ``[(B, C, H_l, W_l)]``.
            radar: ``RadarFeatures`` (``xyz (B, N, 3)``, ``vr``, ``conf``, ``mask``) or None.
            metas: per-sample metainfo (``lidar2img`` (V, 4, 4) key first, ``img_shape``,
                ``radar_origin``, ``batch_input_shape``/``pad_shape``).

        Returns:
            dict(query_bbox (B, Q, 10), query_feat (B, Q, C), query_source (B, Q) long
            (0 uniform, 1 radar, 2 proposal, 3 filled), proposal (head outputs + decoded
            ``centers``/``scores``/``valid``, or None), radar_objectness (``logits (B, N)``,
            ``xyz``, ``mask`` of the points, or None)).
        """
        ref = key_feats[0] if isinstance(key_feats, (list, tuple)) else key_feats
        B, device, dtype = ref.shape[0], ref.device, ref.dtype
        metas = metas if metas is not None else [{} for _ in range(B)]
        xyz_parts, vel_parts, src_parts = [], [], []
        objectness = None
        if self.radar_objectness is not None and radar is not None \
                and _field(radar, 'feats') is not None:
            objectness = dict(logits=self.radar_objectness(_field(radar, 'feats')),
                              xyz=_field(radar, 'xyz'), mask=_field(radar, 'mask'))

        if self.num_uniform:
            uniform = self.uniform_xyz if self.uniform_box is None else denormalize_xyz(
                self.uniform_box[:, :3].sigmoid(), self.pc_range)
            xyz_parts.append(uniform.to(device, dtype).unsqueeze(0).expand(B, -1, -1))
            vel_parts.append(ref.new_zeros(B, self.num_uniform, 2))
            src_parts.append(torch.full((B, self.num_uniform), SOURCE_UNIFORM,
                                        dtype=torch.long, device=device))
        if self.num_radar:
            xyz, vel, valid, radar_logit = self._radar_queries(
                radar, metas, B, device, dtype,
                None if objectness is None else objectness['logits'])
            xyz_parts.append(xyz)
            vel_parts.append(vel)
            src_parts.append(torch.where(valid, SOURCE_RADAR, SOURCE_FILLED))

        proposal = None
        if self.proposal_head is not None:
            proposal = dict(self.proposal_head(key_feats))
            if self.num_proposal:
                proposal.update(self.proposal_head.get_proposals(proposal, metas,
                                                                 k=self.num_proposals))
                xyz, valid = self._proposal_queries(proposal, metas, B, device, dtype)
                proposal['valid'] = valid
                xyz_parts.append(xyz)
                vel_parts.append(ref.new_zeros(B, self.num_proposal, 2))
                src_parts.append(torch.where(valid, SOURCE_PROPOSAL, SOURCE_FILLED))

        xyz = torch.cat(xyz_parts, 1)
        vel = torch.cat(vel_parts, 1)
        source = torch.cat(src_parts, 1)
        xyz_n = normalize_xyz(xyz, self.pc_range).clamp(self.centre_eps, 1 - self.centre_eps)
        Q = xyz.shape[1]
        log_size = self.log_size.to(device, dtype).expand(B, Q, 3)
        if self.uniform_box is not None:   # the learnt sizes of the uniform block (first)
            log_size = torch.cat([self.uniform_box[:, 3:].to(dtype).expand(B, -1, -1),
                                  log_size[:, self.num_uniform:]], 1)
        yaw = torch.cat([ref.new_zeros(B, Q, 1), ref.new_ones(B, Q, 1)], -1)
        query_bbox = torch.cat([xyz_n, log_size, yaw, vel], -1)

        embed_idx = torch.where(source == SOURCE_FILLED, SOURCE_UNIFORM, source)
        query_feat = self.source_embed(embed_idx) + self.pos_encoder(xyz_n)
        if self.heatmap_embed is not None and proposal is not None:
            l2i = torch.stack([key_lidar2img(m, device) for m in metas])
            h = heatmap_at_points(proposal['heatmap'].detach(), xyz.detach(), l2i,
                                  input_shape_of(metas[0]))
            query_feat = query_feat + self.heatmap_embed(h.unsqueeze(-1).to(query_feat.dtype))
        if objectness is not None and self.num_radar:
            # the radar block's feature + the embedded score of its point (valid ones)
            lo, hi = self.num_uniform, self.num_uniform + self.num_radar
            s = radar_logit.detach().sigmoid().unsqueeze(-1).to(query_feat.dtype)
            add = self.objectness_embed(s) * (source[:, lo:hi] == SOURCE_RADAR).unsqueeze(-1)
            query_feat = torch.cat([query_feat[:, :lo], query_feat[:, lo:hi] + add,
                                    query_feat[:, hi:]], 1)
        return dict(query_bbox=query_bbox, query_feat=query_feat, query_source=source,
                    proposal=proposal, radar_objectness=objectness)

    # ------------------------------------------------------------------ loss
    def loss(self, proposal_out: Optional[Dict[str, Tensor]],
             batch_gt_instances_2d: List[InstanceData], metas: List[dict]) -> Dict[str, Tensor]:
        """The proposal head's loss (empty without a proposal head / output)."""
        if self.proposal_head is None or proposal_out is None:
            return {}
        return self.proposal_head.loss(proposal_out, batch_gt_instances_2d, metas)

    def objectness_loss(self, objectness: Optional[Dict[str, Tensor]],
                        gt_centres: List[Tensor]) -> Dict[str, Tensor]:
        """``RadarObjectness``'s loss on the forward's ``radar_objectness`` output and the
        per-sample ``(G, 3)`` GT gravity centres (empty without the module / output)."""
        if self.radar_objectness is None or objectness is None:
            return {}
        return self.radar_objectness.loss(objectness['logits'], objectness['xyz'],
                                          objectness['mask'], gt_centres)
