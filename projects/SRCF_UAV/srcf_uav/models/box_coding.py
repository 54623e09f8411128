"""Box coding: the one place that converts data boxes <-> the 10-D query space.

Data / metric boxes (``LiDARInstance3DBoxes``, box_dim 9, platform frame)::

    (x, y, z_bottom, l, w, h, yaw, vx, vy)        l = x_size (along the nose)

Query state / regression space ``(..., 10)`` (``docs/model_design.md``)::

    (cx_n, cy_n, cz_n, log w, log l, log h, sin yaw, cos yaw, vx, vy)

with the *geometric centre* normalised to [0, 1] by
``pc_range = (x_min, y_min, z_min, x_max, y_max, z_max)``; sizes in metres (log), velocity
in m/s (not normalised). Everything here is plain differentiable torch and works on any
leading shape ``(..., D)``.
"""
from typing import Sequence, Union

import math

import torch
from torch import Tensor

PcRange = Union[Sequence[float], Tensor]

QUERY_DIM = 10
BOX_DIM = 9

# index names of the query space, for readers of the other modules
CX, CY, CZ, LOG_W, LOG_L, LOG_H, SIN, COS, VX, VY = range(10)
CENTER = slice(CX, CZ + 1)          # (cx_n, cy_n, cz_n)
LOG_SIZE = slice(LOG_W, LOG_H + 1)  # (log w, log l, log h)


def _range_tensor(pc_range: PcRange, like: Tensor) -> Tensor:
    """``pc_range`` as a (6,) tensor on ``like``'s device and dtype."""
    pcr = torch.as_tensor(pc_range, dtype=like.dtype, device=like.device)
    assert pcr.shape == (6,), f'pc_range must have 6 values, got {tuple(pcr.shape)}'
    return pcr


def normalize_xyz(xyz: Tensor, pc_range: PcRange) -> Tensor:
    """Metric ``(..., 3)`` -> ``[0, 1]`` by ``pc_range`` (no clamping)."""
    pcr = _range_tensor(pc_range, xyz)
    return (xyz - pcr[:3]) / (pcr[3:] - pcr[:3])


def denormalize_xyz(xyz_n: Tensor, pc_range: PcRange) -> Tensor:
    """``[0, 1]`` ``(..., 3)`` -> metric by ``pc_range``."""
    pcr = _range_tensor(pc_range, xyz_n)
    return xyz_n * (pcr[3:] - pcr[:3]) + pcr[:3]


def _as_box_tensor(boxes) -> Tensor:
    """A ``BaseInstance3DBoxes`` (its ``.tensor``) or a tensor ``(..., 7 | 9)``."""
    t = boxes.tensor if hasattr(boxes, 'tensor') else boxes
    t = torch.as_tensor(t)
    if not t.is_floating_point():
        t = t.float()
    assert t.shape[-1] in (7, 9), f'boxes must be (..., 7) or (..., 9), got {tuple(t.shape)}'
    if t.shape[-1] == 7:  # no velocity: zeros
        t = torch.cat([t, t.new_zeros(t.shape[:-1] + (2,))], dim=-1)
    return t


def lidar_to_query(boxes9, pc_range: PcRange) -> Tensor:
    """``LiDARInstance3DBoxes`` / ``(..., 9)`` (bottom centre) -> query space ``(..., 10)``.

    The centre z is lifted from the box bottom to the geometric centre before
    normalising; a box without velocity (``(..., 7)``) gets ``vx = vy = 0``.
    """
    b = _as_box_tensor(boxes9)
    x, y, zb, l, w, h, yaw, vx, vy = b.unbind(-1)
    centre = torch.stack([x, y, zb + 0.5 * h], dim=-1)
    c_n = normalize_xyz(centre, pc_range)
    return torch.cat([
        c_n,
        torch.stack([w.log(), l.log(), h.log(), yaw.sin(), yaw.cos(), vx, vy], dim=-1),
    ], dim=-1)


def query_centers(q10: Tensor, pc_range: PcRange) -> Tensor:
    """Query space ``(..., >=3)`` -> metric geometric centres ``(..., 3)``."""
    return denormalize_xyz(q10[..., :3], pc_range)


def query_yaw(q10: Tensor) -> Tensor:
    """Yaw in ``[-pi, pi)`` from (sin, cos) (the magnitudes need not be normalised)."""
    yaw = torch.atan2(q10[..., SIN], q10[..., COS])
    # atan2 gives (-pi, pi]; the data convention is [-pi, pi)
    return torch.where(yaw >= math.pi, yaw - 2 * math.pi, yaw)


def query_to_lidar(q10: Tensor, pc_range: PcRange) -> Tensor:
    """Query space ``(..., 10)`` -> ``(..., 9)`` ``(x, y, z_bottom, l, w, h, yaw, vx, vy)``.

    Sizes are ``exp`` of the logs, yaw is ``atan2(sin, cos)`` wrapped to [-pi, pi), z is
    lowered from the centre to the box bottom.
    """
    assert q10.shape[-1] == QUERY_DIM, f'query state must be (..., 10), got {tuple(q10.shape)}'
    centre = query_centers(q10, pc_range)
    w, l, h = q10[..., LOG_W].exp(), q10[..., LOG_L].exp(), q10[..., LOG_H].exp()
    yaw = query_yaw(q10)
    return torch.stack([
        centre[..., 0], centre[..., 1], centre[..., 2] - 0.5 * h,
        l, w, h, yaw, q10[..., VX], q10[..., VY]
    ], dim=-1)


def query_to_boxes(q10: Tensor, pc_range: PcRange):
    """Query space ``(N, 10)`` -> ``LiDARInstance3DBoxes`` (box_dim 9, bottom origin)."""
    from mmdet3d.structures import LiDARInstance3DBoxes
    return LiDARInstance3DBoxes(query_to_lidar(q10, pc_range).reshape(-1, BOX_DIM),
                                box_dim=BOX_DIM, origin=(0.5, 0.5, 0.0))
