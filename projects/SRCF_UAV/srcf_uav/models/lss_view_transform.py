"""``LSSViewTransform``: RaCFormer's radar-aware LSS camera BEV, pure PyTorch.

On one FPN level of the key image (stride ``s``, ``h x w`` cells):

1. **Radar painting.** Every real radar point is projected with the key image's
   ``lidar2img``; at the feature cell of its *projected pixel* (only there: RaCFormer
   paints the whole image column and indexes the RCS map with the wrong point, both fixed
   here) a one-hot of its camera-depth bin (``D`` channels) and a one-hot of its rcs bin
   (``num_rcs_bins`` uniform bins over ``rcs_range``, clamped) are set (several points in
   one cell: the union). ``Conv-ReLU`` to ``radar_channels``.
2. **Depth net** on ``concat(image feature, radar channels)``: ``Conv3x3-GN-ReLU`` then
   ``Conv1x1`` to ``D`` depth logits and ``bev_channels`` context features.
3. **Lift.** Depth bins with linearly increasing spacing (LID) over ``depth_range``:
   edge ``e_i = d_min + (d_max - d_min) i (i + 1) / (D (D + 1))``, ``i = 0..D``, the bin
   centre halfway. Cell ``(r, c)``'s pixel centre ``((c + 0.5) s, (r + 0.5) s)`` at bin
   centre ``d`` is ``lidar2img^-1 [u d, v d, d, 1]`` in the platform frame.
4. **Pool.** ``bev[:, iy, ix] += softmax(depth)[d, r, c] * context[:, r, c]`` over the
   frustum points inside ``pc_range`` (x, y and z), cell ``ix = floor((x - x_min) / dx)``,
   by ``index_add_`` (RaCFormer's ``bev_pool_v2`` is CUDA only): the sum over the BEV
   equals the sum of the weighted context over the points kept.

The depth logits are returned for the depth loss (``RaCFormerHead``).

Symbols: ``B`` batch, ``C`` channels, ``D`` depth bins, ``h x w`` feature cells,
``Y x X`` BEV cells, ``N`` radar points.
"""
from typing import Dict, Optional, Sequence

import torch
from mmcv.cnn import build_norm_layer
from mmdet3d.registry import MODELS
from mmengine.model import BaseModule
from torch import Tensor, nn

from .ray_utils import project_points

__all__ = ['LSSViewTransform', 'lid_bin_edges']


def lid_bin_edges(d_min: float, d_max: float, num_bins: int) -> Tensor:
    """``(D + 1,)`` edges, linearly increasing spacing (module docstring)."""
    i = torch.arange(num_bins + 1, dtype=torch.float64)
    return (d_min + (d_max - d_min) * i * (i + 1) / (num_bins * (num_bins + 1))).float()


@MODELS.register_module()
class LSSViewTransform(BaseModule):
    """Args:
        in_channels (int): FPN channels.
        bev_channels (int): C of the BEV map (context features).
        num_depth_bins (int): D.
        depth_range (2 floats): (d_min, d_max) camera depth (m).
        pc_range (6 floats): the BEV covers (x, y); points outside (x, y, z) are dropped.
        bev_cell (2 floats): (dx, dy) m.
        level (int): FPN level of the key image used.
        mid_channels (int): width of the depth net's hidden conv.
        radar_channels (int): channels of the painted radar input after its conv; 0 =
            no radar input (image-only LSS).
        num_rcs_bins (int), rcs_range (2 floats): the rcs one-hot (dBsm).
        norm_cfg (dict): norm of the depth net's hidden conv.
    """

    def __init__(self,
                 in_channels: int = 256,
                 bev_channels: int = 128,
                 num_depth_bins: int = 96,
                 depth_range: Sequence[float] = (1.0, 45.0),
                 pc_range: Sequence[float] = (-36.0, 0.0, -2.0, 36.0, 36.0, 16.0),
                 bev_cell: Sequence[float] = (0.8, 0.8),
                 level: int = 1,
                 mid_channels: int = 128,
                 radar_channels: int = 32,
                 num_rcs_bins: int = 64,
                 rcs_range: Sequence[float] = (-20.0, 20.0),
                 norm_cfg: dict = dict(type='GN', num_groups=8),
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        self.in_channels, self.bev_channels = in_channels, bev_channels
        self.num_depth_bins = D = int(num_depth_bins)
        self.pc_range = [float(v) for v in pc_range]
        self.bev_cell = (float(bev_cell[0]), float(bev_cell[1]))
        self.bev_size = (int(round((self.pc_range[4] - self.pc_range[1]) / self.bev_cell[1])),
                         int(round((self.pc_range[3] - self.pc_range[0]) / self.bev_cell[0])))
        self.level = level
        self.radar_channels = radar_channels
        self.num_rcs_bins = num_rcs_bins
        self.rcs_range = (float(rcs_range[0]), float(rcs_range[1]))
        edges = lid_bin_edges(float(depth_range[0]), float(depth_range[1]), D)
        self.register_buffer('depth_edges', edges, persistent=False)
        self.register_buffer('depth_centres', 0.5 * (edges[1:] + edges[:-1]), persistent=False)

        in_depth = in_channels
        self.radar_net = None
        if radar_channels:
            self.radar_net = nn.Sequential(
                nn.Conv2d(D + num_rcs_bins, radar_channels, 1), nn.ReLU(inplace=True))
            in_depth += radar_channels
        self.depth_net = nn.Sequential(
            nn.Conv2d(in_depth, mid_channels, 3, padding=1, bias=False),
            build_norm_layer(norm_cfg, mid_channels)[1], nn.ReLU(inplace=True),
            nn.Conv2d(mid_channels, D + bev_channels, 1))

    # ------------------------------------------------------------------ parts
    def depth_bin(self, depth: Tensor) -> Tensor:
        """Bin index of camera depths (any shape), -1 outside ``depth_range``."""
        e = self.depth_edges.to(depth.dtype)
        idx = torch.bucketize(depth.contiguous(), e, right=True) - 1
        return torch.where((depth >= e[0]) & (depth < e[-1]), idx, torch.full_like(idx, -1))

    @torch.no_grad()
    def paint_radar(self, xyz: Tensor, rcs: Tensor, mask: Tensor, lidar2img: Tensor,
                    feat_hw: Sequence[int], stride: Sequence[float]) -> Tensor:
        """One-hot maps ``(B, D + num_rcs_bins, h, w)`` at the radar points' projected
        cells (module docstring, step 1).

        Args:
            xyz (Tensor): (B, N, 3) platform frame. rcs (Tensor): (B, N). mask: (B, N).
            lidar2img (Tensor): (B, 4, 4) key images.
            feat_hw: (h, w). stride: (s_y, s_x) input pixels per cell.
        """
        B = xyz.shape[0]
        h, w = int(feat_hw[0]), int(feat_hw[1])
        D, K = self.num_depth_bins, self.num_rcs_bins
        out = xyz.new_zeros(B, D + K, h, w, dtype=torch.float32)
        if xyz.shape[1] == 0:
            return out
        uv, depth = project_points(xyz.float(), lidar2img.float())
        col = torch.floor(uv[..., 0] / stride[1]).long()
        row = torch.floor(uv[..., 1] / stride[0]).long()
        dbin = self.depth_bin(depth)
        lo, hi = self.rcs_range
        rbin = ((rcs.float() - lo) / (hi - lo) * K).floor().long().clamp(0, K - 1)
        ok = mask.bool() & (dbin >= 0) & (col >= 0) & (col < w) & (row >= 0) & (row < h)
        b = torch.arange(B, device=xyz.device)[:, None].expand_as(col)
        b, row, col, dbin, rbin = b[ok], row[ok], col[ok], dbin[ok], rbin[ok]
        one = out.new_ones(b.shape[0])
        out.index_put_((b, dbin, row, col), one)
        out.index_put_((b, D + rbin, row, col), one)
        return out

    @torch.no_grad()
    def frustum(self, lidar2img: Tensor, feat_hw: Sequence[int], stride: Sequence[float]
                ) -> Dict[str, Tensor]:
        """The frustum points' BEV cells.

        Returns:
            dict: ``points (B, D, h, w, 3)`` metric, ``index (B, D, h, w)`` long flat BEV
            cell ``b * Y * X + iy * X + ix``, ``valid (B, D, h, w)`` bool.
        """
        B = lidar2img.shape[0]
        h, w = int(feat_hw[0]), int(feat_hw[1])
        dev = lidar2img.device
        u = (torch.arange(w, device=dev, dtype=torch.float64) + 0.5) * stride[1]
        v = (torch.arange(h, device=dev, dtype=torch.float64) + 0.5) * stride[0]
        d = self.depth_centres.to(dev, torch.float64)
        dd, vv, uu = torch.meshgrid(d, v, u, indexing='ij')            # (D, h, w)
        pix = torch.stack([uu * dd, vv * dd, dd, torch.ones_like(dd)], -1)  # (D, h, w, 4)
        inv = torch.linalg.inv(lidar2img.double())                     # (B, 4, 4)
        pts = torch.einsum('bij,dhwj->bdhwi', inv, pix)[..., :3]
        pr = self.pc_range
        Y, X = self.bev_size
        ix = torch.floor((pts[..., 0] - pr[0]) / self.bev_cell[0]).long()
        iy = torch.floor((pts[..., 1] - pr[1]) / self.bev_cell[1]).long()
        valid = (ix >= 0) & (ix < X) & (iy >= 0) & (iy < Y) & \
            (pts[..., 2] >= pr[2]) & (pts[..., 2] < pr[5])
        b = torch.arange(B, device=dev).view(B, 1, 1, 1)
        index = b * (Y * X) + iy.clamp(0, Y - 1) * X + ix.clamp(0, X - 1)
        return dict(points=pts.float(), index=index, valid=valid)

    def pool(self, depth_prob: Tensor, context: Tensor, index: Tensor, valid: Tensor
             ) -> Tensor:
        """``bev (B, C, Y, X)`` = sum of ``depth_prob (B, D, h, w) x context (B, C, h, w)``
        into the cells ``index`` where ``valid`` (module docstring, step 4)."""
        B, C = context.shape[:2]
        Y, X = self.bev_size
        ctx = context.permute(0, 2, 3, 1)                              # (B, h, w, C)
        sel = valid.nonzero(as_tuple=True)                             # b, d, r, c
        vals = depth_prob[sel][:, None] * ctx[sel[0], sel[2], sel[3]]  # (M, C)
        bev = vals.new_zeros(B * Y * X, C)
        bev.index_add_(0, index[sel], vals)
        return bev.view(B, Y, X, C).permute(0, 3, 1, 2).contiguous()

    # ------------------------------------------------------------------ forward
    def forward(self, key_feats, lidar2img: Tensor, pad_shape: Sequence[int], radar=None
                ) -> Dict[str, Tensor]:
        """Args:
            key_feats (list[Tensor]): the key image's FPN levels ``[(B, C, H_l, W_l)]``.
            lidar2img (Tensor): (B, 4, 4) key images (after augmentation).
            pad_shape: (H, W) of the padded network input.
            radar: ``RadarFeatures`` (``xyz``, ``conf`` = rcs, ``mask``) or None.

        Returns:
            dict: ``bev (B, C, Y, X)``, ``depth_logits (B, D, h, w)``, ``stride (s_y, s_x)``.
        """
        feat = key_feats[self.level]
        B, _, h, w = feat.shape
        stride = (float(pad_shape[0]) / h, float(pad_shape[1]) / w)
        x = feat
        if self.radar_net is not None:
            if radar is not None and getattr(radar, 'xyz', None) is not None:
                painted = self.paint_radar(radar.xyz, radar.conf, radar.mask, lidar2img,
                                           (h, w), stride)
            else:
                painted = feat.new_zeros(B, self.num_depth_bins + self.num_rcs_bins, h, w)
            x = torch.cat([x, self.radar_net(painted.to(feat.dtype))], 1)
        out = self.depth_net(x)
        depth_logits = out[:, :self.num_depth_bins]
        context = out[:, self.num_depth_bins:]
        fr = self.frustum(lidar2img, (h, w), stride)
        bev = self.pool(depth_logits.softmax(1), context, fr['index'], fr['valid'])
        return dict(bev=bev, depth_logits=depth_logits, stride=stride)
