"""The tripod rig: camera and radar extrinsics (sensor -> platform 4x4) and the camera
intrinsics, from the simulator config's ``rig`` dict.

Both sensors face north (+y of the platform frame). The camera frame is OpenCV's (x right,
y down, z forward) pitched up by the recording's camera pitch; the radar frame is TI's
(x lateral right, y boresight, z up) pitched up by ``rig.radar_pitch_deg``.
"""
from typing import Tuple

import numpy as np

from srcf_uav.recording import CameraCalib

_REQUIRED = ('camera_xyz', 'radar_xyz', 'radar_pitch_deg', 'camera_intrinsics')


def _check(cfg: dict):
    missing = [k for k in _REQUIRED if k not in cfg]
    if missing:
        raise KeyError(f'config rig: missing fields {missing}')


def _pitched_north(pitch_rad: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(right, forward, up) unit vectors of a sensor facing north pitched up by pitch."""
    cp, sp = np.cos(pitch_rad), np.sin(pitch_rad)
    return (np.array([1.0, 0.0, 0.0]), np.array([0.0, cp, sp]), np.array([0.0, -sp, cp]))


def _rigid(cols, xyz) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.stack(cols, axis=1)
    T[:3, 3] = np.asarray(xyz, np.float64)
    return T


def cam2platform(cfg: dict, camera_pitch_deg: float) -> np.ndarray:
    """(4, 4) camera (OpenCV) -> platform; columns are the camera axes in the platform."""
    _check(cfg)
    right, fwd, up = _pitched_north(np.radians(camera_pitch_deg))
    return _rigid((right, -up, fwd), cfg['camera_xyz'])


def radar2platform(cfg: dict) -> np.ndarray:
    """(4, 4) radar (TI: x right, y boresight, z up) -> platform."""
    _check(cfg)
    right, fwd, up = _pitched_north(np.radians(cfg['radar_pitch_deg']))
    return _rigid((right, fwd, up), cfg['radar_xyz'])


def camera_calib(cfg: dict, width: int, height: int) -> CameraCalib:
    """The configured lens (``rig.camera_intrinsics`` at its native size) scaled to the
    output resolution ``width`` x ``height``."""
    _check(cfg)
    c = cfg['camera_intrinsics']
    missing = [k for k in ('width', 'height', 'fx', 'fy', 'cx', 'cy', 'distortion_model',
                           'distortion') if k not in c]
    if missing:
        raise KeyError(f'config rig.camera_intrinsics: missing fields {missing}')
    native = CameraCalib(int(c['width']), int(c['height']), float(c['fx']), float(c['fy']),
                         float(c['cx']), float(c['cy']), c['distortion_model'],
                         [float(v) for v in c['distortion']])
    if (int(width), int(height)) == (native.width, native.height):
        return native
    return native.scaled(int(width), int(height))


__all__ = ['cam2platform', 'radar2platform', 'camera_calib']
