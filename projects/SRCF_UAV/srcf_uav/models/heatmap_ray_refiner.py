"""``HeatmapRayRefiner``: move each detection onto the camera ray of the 2D proposal
heatmap's peak next to it, keeping its distance from the camera (our addition, test time).

Why: the radar measures range well and bearing poorly (a 3 Tx x 4 Rx TI radar resolves
~15 deg in azimuth, metres at 20 m), the camera the reverse. On SRCF-UAV-cpu after one
epoch the top detection's error to the drone (among those within 2 m) is 0.36-0.45 m along
the line of sight but 0.72-0.86 m across it (val, 2 checkpoints, 80 samples): the
decoder has not yet learnt to read the bearing from the image. The proposal head
(CenterNet, trained on the key image's 2D boxes) gives the bearing to a pixel: its
heatmap peak plus the regressed sub-cell offset. So, per detection:

1. project its gravity centre ``c`` into the key image (``lidar2img`` after augmentation)
   -> cell ``(i, j)`` of the heatmap (stride ``s = input / heatmap`` size);
2. take the heatmap's maximum over the classes in the ``(2 r + 1)^2`` cells around it
   (``r = window``); if it is at least ``score_thr``, its pixel is
   ``((j' + offset_u) s_x, (i' + offset_v) s_y)`` (the proposal head's own decoding, the
   offsets clamped to the cell, ``[0, 1]``);
3. the camera ray ``C + t d`` (``ray_utils.rays_from_lidar2img``, ``|d| = 1``) through it
   replaces the bearing: ``c' = C + |c - C| d``; the box moves by ``c' - c``, its size,
   yaw, velocity and score are kept. A detection behind the camera, outside the image by
   more than ``r`` cells, without a peak above ``score_thr``, or whose move would exceed
   ``max_shift`` metres (a peak that is not its object) stays where it is.
4. optionally (``score_weight = w > 0``) the score takes the image's word too:
   ``score' = score^(1 - w) * peak^w`` with ``peak`` the window's heatmap maximum of step 2
   (0 behind the camera or outside the image): the radar queries' ranking errs by which
   radar point is the drone, the heatmap says whether the image shows one there.

Symbols: M detections of a sample, H x W heatmap cells, K classes.
"""
from typing import Optional, Sequence, Tuple

import torch
from mmdet3d.registry import TASK_UTILS
from torch import Tensor

from .ray_utils import project_points, rays_from_lidar2img

__all__ = ['HeatmapRayRefiner']


@TASK_UTILS.register_module()
class HeatmapRayRefiner:
    """Snap detections' bearings to the proposal heatmap (see the module docstring).

    Args:
        window (int): r, the search radius in heatmap cells (>= 0).
        score_thr (float): the least heatmap value (sigmoid) a peak needs.
        max_shift (float | None): m; a longer move is not made (None: no limit).
        score_weight (float): w in [0, 1] of step 4 (0: scores kept).
    """

    def __init__(self, window: int = 2, score_thr: float = 0.05,
                 max_shift: Optional[float] = None, score_weight: float = 0.0) -> None:
        if int(window) != window or window < 0:
            raise ValueError(f'HeatmapRayRefiner: window must be an int >= 0, got {window}')
        self.window = int(window)
        self.score_thr = float(score_thr)
        self.max_shift = None if max_shift is None else float(max_shift)
        if not 0.0 <= score_weight <= 1.0:
            raise ValueError(f'HeatmapRayRefiner: score_weight must lie in [0, 1], got '
                             f'{score_weight}')
        self.score_weight = float(score_weight)

    def rescore(self, scores: Tensor, peak: Tensor) -> Tensor:
        """Step 4: ``scores^(1 - w) * peak^w`` (M,), ``scores`` itself when w = 0."""
        w = self.score_weight
        if w == 0.0:
            return scores
        return scores.pow(1.0 - w) * peak.to(scores.dtype).clamp(min=0.0).pow(w)

    def __call__(self, centres: Tensor, heatmap: Tensor, offset: Tensor, lidar2img: Tensor,
                 input_hw: Sequence[int]) -> Tuple[Tensor, Tensor, Tensor]:
        """One sample.

        Args:
            centres (Tensor): (M, 3) detection gravity centres (m, platform frame).
            heatmap (Tensor): (K, H, W) proposal heatmap (sigmoid).
            offset (Tensor): (2, H, W) the proposal head's sub-cell offsets (u, v).
            lidar2img (Tensor): (4, 4) of the key image.
            input_hw (Sequence[int]): the network input's (h, w) in pixels.

        Returns:
            tuple: refined centres (M, 3) (the input's dtype), moved (M,) bool and peak
            (M,), the heatmap maximum in each window (0 behind the camera or outside).
        """
        M = centres.shape[0]
        moved = torch.zeros(M, dtype=torch.bool, device=centres.device)
        if M == 0:
            return centres, moved, heatmap.new_zeros(0)
        hm = heatmap.amax(0)                                          # (H, W)
        H, W = hm.shape
        sx, sy = input_hw[1] / W, input_hw[0] / H
        c64 = centres.double()
        l2i = lidar2img.double()
        uv, depth = project_points(c64[None], l2i[None])              # (1, M, 2), (1, M)
        cell_x = torch.floor(uv[0, :, 0] / sx).long()
        cell_y = torch.floor(uv[0, :, 1] / sy).long()
        r = self.window
        d = torch.arange(-r, r + 1, device=centres.device)
        wy = cell_y[:, None, None] + d[None, :, None]                  # (M, 2r+1, 1)
        wx = cell_x[:, None, None] + d[None, None, :]                  # (M, 1, 2r+1)
        wy, wx = torch.broadcast_tensors(wy, wx)                       # (M, 2r+1, 2r+1)
        inside = (wy >= 0) & (wy < H) & (wx >= 0) & (wx < W)
        vals = hm[wy.clamp(0, H - 1), wx.clamp(0, W - 1)]
        vals = torch.where(inside, vals, vals.new_full((), -1.0)).reshape(M, -1)
        best, k = vals.max(dim=1)
        py = wy.reshape(M, -1).gather(1, k[:, None])[:, 0]
        px = wx.reshape(M, -1).gather(1, k[:, None])[:, 0]
        peak = torch.where(depth[0] > 0, best.clamp(min=0.0), best.new_zeros(()))
        moved = (depth[0] > 0) & (best >= self.score_thr)
        if not bool(moved.any()):
            return centres, moved, peak
        pyc, pxc = py.clamp(0, H - 1), px.clamp(0, W - 1)
        # CenterNet's offsets lie in [0, 1) of a cell (trained at GT centres only; clamped,
        # so that an untrained cell's regression cannot throw the bearing out of the cell)
        off = offset[:, pyc, pxc].double().clamp(0.0, 1.0)                # (2, M)
        pix = torch.stack([(px.double() + off[0]) * sx, (py.double() + off[1]) * sy], -1)
        origin, direction = rays_from_lidar2img(pix[None], l2i[None])  # (1, M, 3)
        origin, direction = origin[0], direction[0]
        direction = direction / direction.norm(dim=-1, keepdim=True)
        dist = (c64 - origin).norm(dim=-1, keepdim=True)
        snapped = origin + dist * direction
        if self.max_shift is not None:
            moved = moved & ((snapped - c64).norm(dim=-1) <= self.max_shift)
        out = torch.where(moved[:, None], snapped, c64)
        return out.to(centres.dtype), moved, peak
