"""Lens of the simulated colour camera: where light lands on the image and how it spreads.

- **View rays**: per-pixel unit rays from the undistorted pixel grid
  (``cv2.undistortPointsIter`` of the calib's rational-polynomial lens), in the camera and
  platform frames; projections are trusted only inside the lens polynomial's monotonic
  region.
- **Projection**: 3D points projected with ``cv2.projectPoints`` (with the distortion, so a
  drawn footprint is exactly where the lens puts the 3D points).
- **Optics**: the lens PSF (a Gaussian blur), and point emitters (LEDs, stars, far lights)
  splatted at sub-pixel positions, then spread into an optics core + wide bloom.

Numbers: ``near_clip_m``, ``lens_valid_margin``, ``optics_blur_sigma_px``,
``reference_width_px`` and ``bloom`` of the ``camera`` dict of
``configs/simulator/_base_/camera.py``.
"""
import math
from typing import Tuple

import cv2
import numpy as np

from srcf_uav.recording import CameraCalib


def splat(layer: np.ndarray, u: np.ndarray, v: np.ndarray, energy: np.ndarray) -> None:
    """Add point energies bilinearly at sub-pixel positions (pixel centres at integers).
    ``layer`` (h, w, 3) float32, ``u``, ``v`` (N,), ``energy`` (N, 3); in place."""
    h, w = layer.shape[:2]
    u0, v0 = np.floor(u), np.floor(v)
    fu, fv = (u - u0)[:, None], (v - v0)[:, None]
    u0, v0 = u0.astype(np.int64), v0.astype(np.int64)
    for du, dv, wgt in ((0, 0, (1 - fu) * (1 - fv)), (1, 0, fu * (1 - fv)),
                        (0, 1, (1 - fu) * fv), (1, 1, fu * fv)):
        x, y = u0 + du, v0 + dv
        ok = (x >= 0) & (x < w) & (y >= 0) & (y < h)
        np.add.at(layer, (y[ok], x[ok]), (energy * wgt)[ok].astype(np.float32))


class Lens:
    """The lens and pose of one recording's camera.

    ``calib``: intrinsics + rational-polynomial distortion at the output size;
    ``cam2platform`` (4, 4) camera (OpenCV) -> platform; ``cfg`` the ``camera`` dict of the
    config. ``rays_cam`` / ``rays`` (H, W, 3): the unit view ray of each pixel in the camera
    / platform frame; ``r_valid``: the normalised radius inside which projections are
    trusted; ``px_scale``: how pixel-sized figures of the config scale to this resolution.
    """

    def __init__(self, calib: CameraCalib, cam2platform: np.ndarray, cfg: dict):
        self.cfg = cfg
        self.W, self.H = int(calib.width), int(calib.height)
        self.K, self.D = calib.K, calib.dist_coeffs
        self.fx, self.fy = calib.fx, calib.fy
        c2p = np.asarray(cam2platform, np.float64)
        self.R_cp, self.t_cp = c2p[:3, :3], c2p[:3, 3]  # camera -> platform
        self.R_pc = self.R_cp.T  # platform -> camera
        self.rvec = cv2.Rodrigues(self.R_pc)[0]
        self.tvec = -self.R_pc @ self.t_cp
        self.px_scale = self.W / cfg['reference_width_px']  # pixel-sized figures scale
        self._init_rays()

    def _init_rays(self):
        """Per-pixel unit view rays (H, W, 3) in camera and platform frames, from the
        undistorted pixel grid; and the normalised radius inside which projections are
        trusted (the lens polynomial is monotonic)."""
        u, v = np.meshgrid(np.arange(self.W, dtype=np.float64),
                           np.arange(self.H, dtype=np.float64))
        pix = np.stack([u, v], -1).reshape(-1, 1, 2)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-9)
        und = cv2.undistortPointsIter(pix, self.K, self.D, None, None, crit).reshape(-1, 2)
        rays = np.concatenate([und, np.ones((len(und), 1))], 1)
        rays /= np.linalg.norm(rays, axis=1, keepdims=True)
        self.rays_cam = rays.reshape(self.H, self.W, 3)
        self.rays = (rays @ self.R_cp.T).reshape(self.H, self.W, 3)
        und = und.reshape(self.H, self.W, 2)
        border = np.concatenate([und[0], und[-1], und[:, 0], und[:, -1]])
        r_border = float(np.linalg.norm(border, axis=1).max())
        r = np.linspace(0, r_border * self.cfg['lens_valid_margin'], 512)
        k = np.zeros(8)
        k[:len(self.D)] = self.D
        r2 = r * r
        rd = r * (1 + k[0] * r2 + k[1] * r2 ** 2 + k[4] * r2 ** 3) / \
            (1 + k[5] * r2 + k[6] * r2 ** 2 + k[7] * r2 ** 3)
        bad = np.nonzero(np.diff(rd) <= 0)[0]
        self.r_valid = float(r[bad[0]] if len(bad) else r[-1])

    def project(self, pts: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Platform points (N, 3) -> distorted pixels (N, 2), camera depth z (N,), and a
        validity flag (N,): in front of the near plane and inside the trusted lens
        region."""
        pts = np.asarray(pts, np.float64).reshape(-1, 3)
        cam = pts @ self.R_pc.T + self.tvec
        z = cam[:, 2]
        with np.errstate(divide='ignore', invalid='ignore'):
            rn = np.hypot(cam[:, 0], cam[:, 1]) / z
        ok = (z > self.cfg['near_clip_m']) & (rn < self.r_valid)
        uv = np.zeros((len(pts), 2))
        if ok.any():
            uv[ok] = cv2.projectPoints(cam[ok].reshape(-1, 1, 3), np.zeros(3), np.zeros(3),
                                       self.K, self.D)[0].reshape(-1, 2)
        return uv, z, ok

    # ------------------------------------------------------------------ optics
    @property
    def spread_px(self) -> int:
        """How far (px, rounded up) the PSF and the bloom carry light: 3 sigma of the
        widest."""
        b = self.cfg['bloom']
        return math.ceil(3 * max(b['core_sigma_px'], b['bloom_sigma_px'],
                                 self.cfg['optics_blur_sigma_px']) * self.px_scale)

    def blur(self, img: np.ndarray) -> np.ndarray:
        """The lens PSF: a Gaussian blur of ``img`` (returned as is without one)."""
        sigma = self.cfg['optics_blur_sigma_px'] * self.px_scale
        if sigma > 0:
            img = cv2.GaussianBlur(img, (0, 0), sigma)
        return img

    def bloom(self, layer: np.ndarray) -> np.ndarray:
        """Point emitters -> optics core + wide bloom (energy-preserving mix)."""
        b = self.cfg['bloom']
        core = cv2.GaussianBlur(layer, (0, 0), b['core_sigma_px'] * self.px_scale)
        wide = cv2.GaussianBlur(layer, (0, 0), b['bloom_sigma_px'] * self.px_scale)
        return (1 - b['bloom_fraction']) * core + b['bloom_fraction'] * wide
