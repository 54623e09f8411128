"""Geometry of one sample in the platform frame: the drone's box (corners, the points inside
it, its 2D box in the image), the pinhole projection, and radar rows -> platform points with
their RCS (the ``x, y, z, rcs, v_r, dt`` features of the info files).
"""
import math
from typing import List, Optional

import numpy as np

from srcf_uav.recording import transform_points

NUM_PTS_FEATS = 6                    # x, y, z, rcs, v_r, dt


def yaw_matrix(yaw: float) -> np.ndarray:
    """(3, 3) rotation about +z by ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def box_corners(box) -> np.ndarray:
    """Bottom-centre box (7,) ``x, y, z, l, w, h, yaw`` -> (8, 3) corners, platform frame."""
    x, y, z, l, w, h, yaw = [float(v) for v in box[:7]]
    dx = np.array([-1, -1, -1, -1, 1, 1, 1, 1]) * l / 2
    dy = np.array([-1, -1, 1, 1, -1, -1, 1, 1]) * w / 2
    dz = np.array([0, 1, 0, 1, 0, 1, 0, 1]) * h
    local = np.stack([dx, dy, dz], axis=1)
    return local @ yaw_matrix(yaw).T + np.array([x, y, z])


def points_in_box(xyz, box, margin: float = 0.0) -> np.ndarray:
    """(N,) bool: points (N, 3) inside the bottom-centre box (7,) grown by ``margin`` m on
    every side."""
    xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
    x, y, z, l, w, h, yaw = [float(v) for v in box[:7]]
    local = (xyz - np.array([x, y, z])) @ yaw_matrix(yaw)   # R^T applied to row vectors
    return ((np.abs(local[:, 0]) <= l / 2 + margin) & (np.abs(local[:, 1]) <= w / 2 + margin)
            & (local[:, 2] >= -margin) & (local[:, 2] <= h + margin))


def project(K: np.ndarray, lidar2cam: np.ndarray, xyz, min_depth: Optional[float] = None):
    """Platform points (N, 3) -> pixel coordinates (N, 2) in the pinhole image and camera
    depth (N,). With ``min_depth`` the depth used for the division is clamped to it."""
    cam = transform_points(lidar2cam, np.asarray(xyz, np.float64).reshape(-1, 3))
    depth = cam[:, 2]
    d = depth if min_depth is None else np.maximum(depth, min_depth)
    uv = (cam[:, :2] / d[:, None]) @ K[:2, :2].T + K[:2, 2]
    return uv, depth


def box_to_2d(box, K, lidar2cam, width: int, height: int, min_depth: float) -> List[float]:
    """2D box ``[x1, y1, x2, y2]`` of the 8 projected corners of ``box`` (7,), clipped to
    the ``width`` x ``height`` image; corners nearer than ``min_depth`` are clamped to it."""
    uv, _ = project(K, lidar2cam, box_corners(box), min_depth)
    x1, y1 = np.clip(uv.min(0), 0, [width, height])
    x2, y2 = np.clip(uv.max(0), 0, [width, height])
    return [float(x1), float(y1), float(x2), float(y2)]


def radar_rcs(points, radar_constant_db: float, min_range: float) -> np.ndarray:
    """(N,) RCS in dBsm of radar-frame rows (N, 6) ``x, y, z, v_r, snr, noise`` by the radar
    equation ``rcs = snr - C + 40 log10(range)``, range = norm of the point (radar frame)."""
    pts = np.asarray(points, np.float64).reshape(-1, 6)
    rng = np.maximum(np.linalg.norm(pts[:, :3], axis=1), min_range)
    return pts[:, 4] - radar_constant_db + 40.0 * np.log10(rng)


def radar_to_platform(points, radar2platform, dt: float, radar_constant_db: float,
                      min_range: float) -> np.ndarray:
    """Radar-frame rows (N, 6) ``x, y, z, v_r, snr, noise`` -> float32 (N, 6)
    ``x, y, z, rcs, v_r, dt`` in the platform frame."""
    pts = np.asarray(points, np.float64).reshape(-1, 6)
    out = np.empty((len(pts), NUM_PTS_FEATS), np.float32)
    out[:, :3] = transform_points(radar2platform, pts[:, :3])
    out[:, 3] = radar_rcs(pts, radar_constant_db, min_range)
    out[:, 4] = pts[:, 3]
    out[:, 5] = dt
    return out


__all__ = ['NUM_PTS_FEATS', 'yaw_matrix', 'box_corners', 'points_in_box', 'project',
           'box_to_2d', 'radar_rcs', 'radar_to_platform']
