"""Camera rays for the 2D-proposal queries (paper section III-B, eqs. 1-4) and projections.

Pixel ``(u, v)`` -> normalised camera coordinates (eq. 2)
``x_n = (u - c_x) / f_x``, ``y_n = (v - c_y) / f_y`` -> camera-frame direction (eq. 3)
``d_cam = [x_n, y_n, 1]`` -> world (platform) direction (eq. 4) ``d_world = R d_cam``,
with ``R`` the camera-to-world rotation; the ray starts at the camera centre ``C``.
Because ``d_cam`` has unit z, ``C + s * d_world`` is the point at camera depth ``s``
(the ``d`` of ``[u d, v d, d] = lidar2img @ [x, y, z, 1]``).

``K``, ``R`` and ``C`` are those of the image *after augmentation*: either decomposed from
``lidar2img`` (``camera_from_lidar2img``, an RQ decomposition; a horizontally flipped image
gives a negative ``f_x``, which eqs. 2-4 handle as they are) or read from ``cam2img`` and
``lidar2cam`` (``camera_from_cam2img``). Both give the same rays for the matrices the
dataset writes (``lidar2img = cam2img @ lidar2cam``). All functions are batched over any
leading dims and are plain torch (differentiable where it makes sense).

``rays_from_lidar2img`` gives the same rays without the decomposition: with
``lidar2img = [M | t]``, ``d = M^-1 [u, v, 1]`` and ``C = -M^-1 t`` (times the norm of
M's last row, so that ``s`` stays the metric camera depth for a scaled matrix). Its 3x3
inverse is written out (adjugate over determinant) because ``torch.linalg``'s QR, solve
and inverse have no ONNX export; the query initialisation uses it, so the detector exports.
"""
from typing import Sequence, Tuple, Union

import numpy as np
import torch
from torch import Tensor

Number = Union[int, float]


def _mat3(m: Tensor) -> Tensor:
    """The upper-left 3x3 block of ``(..., 3|4, 3|4)``."""
    return m[..., :3, :3]


# ----------------------------------------------------------------------------- cameras
def camera_from_cam2img(cam2img: Tensor, lidar2cam: Tensor) -> Tuple[Tensor, Tensor, Tensor]:
    """``K``, camera-to-world ``R`` and camera centre ``C`` from cam2img and lidar2cam.

    Args:
        cam2img: ``(..., 3|4, 3|4)`` intrinsics (after augmentation; translation column of
            a 4x4 must be zero).
        lidar2cam: ``(..., 4, 4)`` platform -> camera.

    Returns:
        ``K (..., 3, 3)``, ``R (..., 3, 3)`` (camera -> platform), ``C (..., 3)``.
    """
    K = _mat3(cam2img)
    R_w2c = lidar2cam[..., :3, :3]
    t_w2c = lidar2cam[..., :3, 3]
    R = R_w2c.transpose(-1, -2)
    C = -(R @ t_w2c.unsqueeze(-1)).squeeze(-1)
    return K, R, C


def camera_from_lidar2img(lidar2img: Tensor) -> Tuple[Tensor, Tensor, Tensor]:
    """Decompose ``lidar2img = [K R_w2c | K t]`` into ``K``, camera-to-world ``R``, ``C``.

    RQ decomposition of the 3x3 block with a positive diagonal of ``K`` except ``f_x``,
    whose sign makes ``R`` a proper rotation (negative after a horizontal flip); ``K`` is
    scaled to ``K[2, 2] = 1``. ``C = -M^-1 t``.

    Args:
        lidar2img: ``(..., 4, 4)`` (or ``(..., 3, 4)``) platform -> image.
    """
    M = lidar2img[..., :3, :3]
    t = lidar2img[..., :3, 3]
    dtype = M.dtype
    Md = M.double()
    # RQ via QR of the row-reversed transpose: P M = R'^T Q'^T  with P the exchange matrix.
    P = torch.flip(torch.eye(3, dtype=Md.dtype, device=Md.device), dims=[0])
    Q_, R_ = torch.linalg.qr((P @ Md).transpose(-1, -2))
    K = P @ R_.transpose(-1, -2) @ P          # upper triangular
    Rot = P @ Q_.transpose(-1, -2)            # orthonormal, M = K Rot
    s = torch.sign(torch.diagonal(K, dim1=-2, dim2=-1))
    s = torch.where(s == 0, torch.ones_like(s), s)
    # a reflection (det -1) goes to K's first column: f_x < 0 (horizontal flip)
    s0 = s[..., 0] * torch.sign(torch.det(torch.diag_embed(s) @ Rot))
    s = torch.stack([s0, s[..., 1], s[..., 2]], dim=-1)
    S = torch.diag_embed(s)
    K = K @ S
    Rot = S @ Rot
    K = K / K[..., 2:3, 2:3]
    C = -torch.linalg.solve(Md, t.double().unsqueeze(-1)).squeeze(-1)
    return K.to(dtype), Rot.transpose(-1, -2).to(dtype), C.to(dtype)


def _cross(a: Tensor, b: Tensor) -> Tensor:
    """``a x b`` over the last dim (3) with plain indexing (exports to ONNX)."""
    return torch.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                        a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                        a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], dim=-1)


def inverse_3x3(m: Tensor) -> Tensor:
    """``(..., 3, 3)`` inverse as adjugate / determinant: with rows ``a, b, c`` the inverse's
    columns are ``b x c, c x a, a x b`` over ``det = a . (b x c)``."""
    a, b, c = m[..., 0, :], m[..., 1, :], m[..., 2, :]
    bc, ca, ab = _cross(b, c), _cross(c, a), _cross(a, b)
    det = (a * bc).sum(-1)[..., None, None]
    return torch.stack([bc, ca, ab], dim=-1) / det


def rays_from_lidar2img(uv: Tensor, lidar2img: Tensor) -> Tuple[Tensor, Tensor]:
    """``pixels_to_rays(uv, *camera_from_lidar2img(lidar2img))`` without the RQ
    decomposition (module docstring): pixels ``(..., N, 2)``, ``lidar2img (..., 4, 4)``
    (or ``3 x 4``) -> origins, directions ``(..., N, 3)``; ``C + s d`` at camera depth s."""
    M = lidar2img[..., :3, :3]
    t = lidar2img[..., :3, 3]
    M_inv = inverse_3x3(M)
    scale = M[..., 2, :].norm(dim=-1)[..., None, None]             # |K_22| (1 when unscaled)
    pix = torch.cat([uv, torch.ones_like(uv[..., :1])], dim=-1)     # (..., N, 3)
    # products written as broadcast sums: onnxruntime fuses a float64 matmul with a
    # transpose into an op that has no float64 kernel
    dirs = (pix.unsqueeze(-2) * (M_inv * scale).unsqueeze(-3)).sum(-1)
    C = -(M_inv * t.unsqueeze(-2)).sum(-1)
    return C.unsqueeze(-2).expand_as(dirs), dirs


# ----------------------------------------------------------------------------- rays
def pixel_to_camera_dir(uv: Tensor, K: Tensor) -> Tensor:
    """Eqs. (2)-(3): pixels ``(..., N, 2)`` -> ``d_cam = [x_n, y_n, 1]`` ``(..., N, 3)``.

    ``K`` is ``(..., 3, 3)`` (leading dims broadcast with ``uv``'s without ``N``); a skew
    term ``K[0, 1]`` (zero for the dataset's cameras) is honoured.
    """
    fx = K[..., 0, 0].unsqueeze(-1)
    fy = K[..., 1, 1].unsqueeze(-1)
    cx = K[..., 0, 2].unsqueeze(-1)
    cy = K[..., 1, 2].unsqueeze(-1)
    skew = K[..., 0, 1].unsqueeze(-1)
    y_n = (uv[..., 1] - cy) / fy
    x_n = (uv[..., 0] - cx - skew * y_n) / fx
    return torch.stack([x_n, y_n, torch.ones_like(x_n)], dim=-1)


def camera_to_world_dir(d_cam: Tensor, R: Tensor) -> Tensor:
    """Eq. (4): ``d_world = R d_cam`` for ``d_cam (..., N, 3)``, ``R (..., 3, 3)``."""
    return d_cam @ R.transpose(-1, -2)


def pixels_to_rays(uv: Tensor, K: Tensor, R: Tensor, C: Tensor) -> Tuple[Tensor, Tensor]:
    """Eqs. (1)-(4): pixels ``(..., N, 2)`` -> ray origins and directions ``(..., N, 3)``.

    The direction is *not* normalised: ``C + s * d`` lies at camera depth ``s``.
    """
    d_world = camera_to_world_dir(pixel_to_camera_dir(uv, K), R)
    origins = C.unsqueeze(-2).expand_as(d_world)
    return origins, d_world


def linspace_depths(depth_min: Number, depth_max: Number, num: int,
                    device=None, dtype=torch.float32) -> Tensor:
    """``num`` depths uniform over ``[depth_min, depth_max]`` (both ends; one: midpoint)."""
    if num == 1:
        return torch.tensor([0.5 * (depth_min + depth_max)], device=device, dtype=dtype)
    return torch.linspace(depth_min, depth_max, num, device=device, dtype=dtype)


def sample_ray_points(origins: Tensor, dirs: Tensor, depths: Tensor) -> Tensor:
    """Points along rays: ``origins, dirs (..., N, 3)``, ``depths (D,)`` or ``(..., N, D)``
    -> ``(..., N, D, 3)`` = ``origin + depth * dir``."""
    if depths.dim() == 1:
        depths = depths.expand(origins.shape[:-1] + depths.shape)
    return origins.unsqueeze(-2) + depths.unsqueeze(-1) * dirs.unsqueeze(-2)


def clip_rays_to_range(origins: Tensor, dirs: Tensor, depth_min: Number, depth_max: Number,
                       pc_range: Union[Sequence[float], Tensor],
                       dims: Sequence[int] = (0, 1, 2)) -> Tuple[Tensor, Tensor, Tensor]:
    """Depth interval of each ray inside the box ``pc_range`` (slab test on ``dims``).

    Returns ``near, far (..., N)`` within ``[depth_min, depth_max]`` and ``hit (..., N)``
    (False where the ray misses the box within that interval; then near/far are the
    unclipped ``depth_min``/``depth_max``).
    """
    pcr = torch.as_tensor(pc_range, dtype=origins.dtype, device=origins.device)
    near = torch.full(origins.shape[:-1], float(depth_min), dtype=origins.dtype,
                      device=origins.device)
    far = torch.full_like(near, float(depth_max))
    for i in dims:
        o, d = origins[..., i], dirs[..., i]
        lo, hi = pcr[i], pcr[i + 3]
        small = d.abs() < 1e-12
        d_safe = torch.where(small, torch.ones_like(d), d)
        t1, t2 = (lo - o) / d_safe, (hi - o) / d_safe
        t_lo, t_hi = torch.minimum(t1, t2), torch.maximum(t1, t2)
        inside = (o >= lo) & (o <= hi)
        # parallel to the slab: all depths if the origin is inside, none otherwise
        t_lo = torch.where(small, torch.where(inside, torch.full_like(o, -float('inf')),
                                              torch.full_like(o, float('inf'))), t_lo)
        t_hi = torch.where(small, torch.where(inside, torch.full_like(o, float('inf')),
                                              torch.full_like(o, -float('inf'))), t_hi)
        near = torch.maximum(near, t_lo)
        far = torch.minimum(far, t_hi)
    hit = far > near
    near = torch.where(hit, near, torch.full_like(near, float(depth_min)))
    far = torch.where(hit, far, torch.full_like(far, float(depth_max)))
    return near, far, hit


# ----------------------------------------------------------------------------- projection
def project_points(points: Tensor, lidar2img: Tensor,
                   eps: float = 1e-6) -> Tuple[Tensor, Tensor]:
    """Platform points ``(..., N, 3)`` -> pixels ``(..., N, 2)`` and depth ``(..., N)``.

    ``lidar2img (..., 4, 4)`` broadcasts over ``N``. The pixel of a point with depth
    <= ``eps`` is computed with the depth clamped to ``eps`` (meaningless; check depth).
    """
    M = lidar2img[..., :3, :3]
    t = lidar2img[..., :3, 3]
    cam = points @ M.transpose(-1, -2) + t.unsqueeze(-2)
    depth = cam[..., 2]
    uv = cam[..., :2] / depth.clamp(min=eps).unsqueeze(-1)
    return uv, depth


def in_image(uv: Tensor, depth: Tensor, img_hw: Sequence[int], eps: float = 1e-3) -> Tensor:
    """Mask of points in front of the camera (depth > eps) inside ``[0, W) x [0, H)``."""
    h, w = img_hw[0], img_hw[1]
    return ((depth > eps) & (uv[..., 0] >= 0) & (uv[..., 0] < w)
            & (uv[..., 1] >= 0) & (uv[..., 1] < h))


def shape_hw(shape) -> Tuple[int, int]:
    """(H, W) of an ``(H, W[, C])`` image shape, or of the first entry of a per-image list
    of them (the key image)."""
    if isinstance(shape, (list, tuple)) and len(shape) and isinstance(shape[0], (list, tuple)):
        shape = shape[0]
    return int(shape[0]), int(shape[1])


def key_lidar2img(meta: dict, device=None, dtype: torch.dtype = torch.float64) -> Tensor:
    """The key (first) view's ``lidar2img`` of one sample's meta as ``(4, 4)``: the meta
    holds one ``(4, 4)`` or ``V`` of them (``(V, 4, 4)``, a list of tensors or arrays)."""
    m = meta.get('lidar2img')
    if m is None:
        raise KeyError('meta needs lidar2img')
    if isinstance(m, (list, tuple)) and len(m) and isinstance(m[0], Tensor):
        m = torch.stack(list(m))
    m = m.detach() if isinstance(m, Tensor) else torch.as_tensor(np.asarray(m))
    return m.to(device=device if device is not None else m.device,
                dtype=dtype).reshape(-1, 4, 4)[0]


def meta_hw(meta: dict, keys: Sequence[str]) -> Tuple[int, int]:
    """(H, W) from the first of ``keys`` that ``meta`` holds (see :func:`shape_hw`)."""
    for key in keys:
        if meta.get(key) is not None:
            return shape_hw(meta[key])
    raise KeyError(f'meta needs one of {list(keys)}')
