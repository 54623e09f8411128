"""``PolarQueryInit``: RaCFormer's polar query initialisation for one camera.

RaCFormer puts ``num_rays x num_rings`` queries on circles around the ego car (360
degrees). With one camera on a static platform the rays start at the *camera centre* and
span the camera's horizontal field of view, read per sample from the key image's
``lidar2img`` (after augmentation) and its width:

* the azimuth (BEV angle ``atan2(y - C_y, x - C_x)`` in the platform frame, counter-clockwise
  from +x) of image column ``u`` is that of the camera ray through pixel ``(u, c_y)``
  (eqs. 1-4 of ``ray_utils``); the FOV runs from the azimuth of column 0 to that of
  column ``W``;
* ray ``i`` sits at the centre of the ``i``-th of ``num_rays`` equal angular sectors,
  ``theta_i = theta_lo + (i + 0.5) / num_rays * fov``; ring ``k`` at the horizontal
  distance ``d_k`` (``num_rings`` values uniform over ``ring_range``, both ends), z at
  ``height``. Query order: ray-major (``i * num_rings + k``).

With ``learn_polar`` (RaCFormer / SparseBEV learn their initial query boxes) the
per-query (ray fraction, ring distance, height) are parameters in logit space,
initialised to that grid: the ray fraction is relative to the sample's FOV, so a learnt
query keeps its place in the image under augmentation. The queries are handed to the
decoder in the project's query space (``box_coding``); their polar geometry
(``cam_centre``, ``theta_step = fov / num_rays``) goes with them for the polar
refinement of ``RaCFormerDecoderLayer``.

Symbols: ``B`` batch, ``Q = num_rays * num_rings`` queries, ``C`` embed dims.
"""
import math
from typing import Dict, List, Optional, Sequence, Tuple

import torch
from mmdet3d.registry import MODELS
from mmengine.model import BaseModule
from torch import Tensor, nn

from .box_coding import normalize_xyz
from .ray_utils import (camera_from_lidar2img, key_lidar2img, linspace_depths, meta_hw,
                        pixels_to_rays)

__all__ = ['PolarQueryInit', 'column_azimuth', 'camera_fov']


def column_azimuth(lidar2img: Tensor, u: Tensor) -> Tensor:
    """Azimuth (rad, ``atan2(dy, dx)`` in the platform frame) of the camera ray through
    image column ``u`` at the principal row.

    Args:
        lidar2img (Tensor): (B, 4, 4).
        u (Tensor): (B, N) pixel columns.

    Returns:
        Tensor: (B, N) azimuths in (-pi, pi].
    """
    K, R, C = camera_from_lidar2img(lidar2img.double())
    v = K[:, 1, 2:3].expand_as(u)
    _, dirs = pixels_to_rays(torch.stack([u.double(), v], -1), K, R, C)
    return torch.atan2(dirs[..., 1], dirs[..., 0]).to(u.dtype)


def camera_fov(lidar2img: Tensor, widths: Sequence[float]) -> Tuple[Tensor, Tensor, Tensor]:
    """The camera centre and the horizontal FOV of the key images.

    Args:
        lidar2img (Tensor): (B, 4, 4) key images.
        widths: B image widths (px).

    Returns:
        tuple: ``cam_centre (B, 3)``, ``theta_lo (B,)`` the azimuth of the FOV edge the
        rays start from, ``fov (B,)`` (rad, > 0; the FOV spans ``[theta_lo, theta_lo +
        fov]`` counter-clockwise).
    """
    l2i = lidar2img.double()
    w = torch.as_tensor(list(widths), dtype=torch.float64, device=l2i.device)
    u = torch.stack([torch.zeros_like(w), w], -1)                     # (B, 2)
    az = column_azimuth(l2i, u)
    # the signed angle from column 0 to column W, wrapped into (-pi, pi]
    diff = torch.remainder(az[:, 1] - az[:, 0] + math.pi, 2 * math.pi) - math.pi
    theta_lo = torch.where(diff >= 0, az[:, 0], az[:, 1])
    _, _, C = camera_from_lidar2img(l2i)
    return C, theta_lo, diff.abs()


@MODELS.register_module()
class PolarQueryInit(BaseModule):
    """Args:
        num_rays (int): rays across the FOV.
        num_rings (int): queries per ray.
        ring_range (2 floats): (d_min, d_max), horizontal distance (m) from the camera
            centre of the first and last ring.
        height (float): z (m, box centre) of the queries.
        max_distance (float): the distance normalisation of the logit update (the
            decoder's ``max_distance``; d stays in (0, max_distance)).
        size_prior (3 floats): (w, l, h) m of every initial query.
        embed_dims (int): C.
        pc_range (6 floats): query-centre normalisation range.
        learn_polar (bool): learn the per-query polar position (module docstring).
        centre_eps (float): normalised centres / fractions kept in [eps, 1 - eps].
    """

    def __init__(self,
                 num_rays: int = 150,
                 num_rings: int = 6,
                 ring_range: Sequence[float] = (3.0, 35.0),
                 height: float = 4.0,
                 max_distance: float = 50.0,
                 size_prior: Sequence[float] = (0.4, 0.4, 0.15),
                 embed_dims: int = 256,
                 pc_range: Sequence[float] = (-36.0, 0.0, -2.0, 36.0, 36.0, 16.0),
                 learn_polar: bool = True,
                 centre_eps: float = 1e-3,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        assert num_rays >= 1 and num_rings >= 1
        d_min, d_max = float(ring_range[0]), float(ring_range[1])
        assert 0 < d_min <= d_max < max_distance, 'need 0 < d_min <= d_max < max_distance'
        self.num_rays, self.num_rings = int(num_rays), int(num_rings)
        self.num_queries = self.num_rays * self.num_rings
        self.max_distance = float(max_distance)
        self.pc_range = [float(v) for v in pc_range]
        self.embed_dims = embed_dims
        self.centre_eps = float(centre_eps)
        self.learn_polar = learn_polar

        frac = (torch.arange(self.num_rays, dtype=torch.float32) + 0.5) / self.num_rays
        dist = linspace_depths(d_min, d_max, self.num_rings)
        z_n = (float(height) - self.pc_range[2]) / (self.pc_range[5] - self.pc_range[2])
        assert 0 < z_n < 1, 'height outside pc_range'
        grid = torch.stack([frac[:, None].expand(-1, self.num_rings),
                            (dist / self.max_distance)[None].expand(self.num_rays, -1),
                            torch.full((self.num_rays, self.num_rings), z_n)], -1)
        polar = torch.logit(grid.reshape(-1, 3).clamp(centre_eps, 1 - centre_eps))
        if learn_polar:
            self.polar_logit = nn.Parameter(polar)                      # (Q, 3)
        else:
            self.register_buffer('polar_logit', polar, persistent=False)
        self.register_buffer('log_size', torch.tensor(size_prior, dtype=torch.float32).log(),
                             persistent=False)
        self.query_embed = nn.Embedding(self.num_queries, embed_dims)

    def polar_geometry(self, metas: List[dict], device) -> Dict[str, Tensor]:
        """``cam_centre (B, 3)``, ``theta_lo (B,)``, ``fov (B,)``, ``theta_step (B,)``
        (float32) of the key images."""
        l2i = torch.stack([key_lidar2img(m, device) for m in metas])
        widths = [meta_hw(m, ('img_shape', 'pad_shape', 'batch_input_shape'))[1]
                  for m in metas]
        C, theta_lo, fov = camera_fov(l2i, widths)
        return dict(cam_centre=C.float(), theta_lo=theta_lo.float(), fov=fov.float(),
                    theta_step=(fov / self.num_rays).float())

    def polar_to_xyz(self, polar: Tensor, geo: Dict[str, Tensor]) -> Tensor:
        """``polar (Q, 3)`` (ray fraction, d / max_distance, z_n) -> metric ``(B, Q, 3)``."""
        frac, d_n, z_n = polar.unbind(-1)
        theta = geo['theta_lo'][:, None] + frac[None] * geo['fov'][:, None]   # (B, Q)
        d = (d_n[None] * self.max_distance).expand_as(theta)
        C = geo['cam_centre']
        z = self.pc_range[2] + z_n[None] * (self.pc_range[5] - self.pc_range[2])
        return torch.stack([C[:, None, 0] + d * theta.cos(), C[:, None, 1] + d * theta.sin(),
                            z.expand_as(theta)], -1)

    def forward(self, key_feats: List[Tensor], radar=None,
                metas: Optional[List[dict]] = None) -> Dict[str, object]:
        """Args:
            key_feats: the key frame's FPN levels ``[(B, C, H_l, W_l)]`` (batch, device).
            radar: unused (RaCFormer's queries do not come from radar points).
            metas: per-sample metainfo (``lidar2img`` key first, ``img_shape``).

        Returns:
            dict(query_bbox (B, Q, 10), query_feat (B, Q, C), query_source (B, Q) zeros,
            proposal None, polar (``polar_geometry``)).
        """
        ref = key_feats[0]
        B, device, dtype = ref.shape[0], ref.device, ref.dtype
        geo = self.polar_geometry(metas, device)
        xyz = self.polar_to_xyz(self.polar_logit.float().sigmoid(), geo)
        xyz_n = normalize_xyz(xyz, self.pc_range).clamp(self.centre_eps, 1 - self.centre_eps)
        Q = self.num_queries
        yaw = torch.cat([xyz_n.new_zeros(B, Q, 1), xyz_n.new_ones(B, Q, 1)], -1)
        query_bbox = torch.cat([xyz_n, self.log_size.expand(B, Q, 3), yaw,
                                xyz_n.new_zeros(B, Q, 2)], -1)   # fp32 (also under bf16)
        query_feat = self.query_embed.weight.to(dtype)[None].expand(B, -1, -1)
        return dict(query_bbox=query_bbox, query_feat=query_feat,
                    query_source=torch.zeros(B, Q, dtype=torch.long, device=device),
                    proposal=None, polar=geo)
