"""Small geometry helpers on numpy arrays shared by the simulator and the converter."""
import numpy as np


def transform_points(T: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    """Apply a 4x4 rigid transform to (N, 3) points."""
    xyz = np.asarray(xyz, np.float64)
    return xyz @ T[:3, :3].T + T[:3, 3]


def wrap_angle(a):
    """Wrap angles (any shape, radians) to [-pi, pi)."""
    return (np.asarray(a, np.float64) + np.pi) % (2 * np.pi) - np.pi
