"""Movers in the simulated colour camera: birds and people (``movers.py``) drawn into the frame.

Each mover is a few convex polygons in 3D (the platform frame), projected through the lens
(``Lens.project``, with the distortion) and filled on a supersampled patch, as the drone is:

- **bird**: a body along its heading and two wings whose tips beat up and down
  (``wing_beat_hz``, ``flap_deg``), a small dark blob whose outline changes frame to frame;
- **person**, **vehicle** and any other kind: its (length, width, height) box turned by its
  yaw (the outline of a box is the convex hull of its projected corners).

Movers are drawn far to near, each hidden where the background (buildings) or a nearer
mover already is; they write their distance into the frame's depth so that the drone is
hidden behind a nearer mover and drawn over a farther one. Shading: albedo times the diffuse
irradiance of a small convex body (``hull_sun_factor``). Numbers: the ``movers`` dict of the
``camera`` dict of ``configs/simulator/_base_/camera.py``.
"""
import math
from typing import List, Sequence

import cv2
import numpy as np

from .colour import srgb_to_linear
from .exposure import Exposure
from .lens import Lens

_SHIFT = 4  # fixed-point bits for cv2 polygon filling (sub-pixel vertex precision)
_ONE = 1 << _SHIFT
# the golden ratio's fraction: spreads per-mover wing-beat phases over a period
_PHASE_STEP = (math.sqrt(5.0) - 1.0) / 2.0


def _rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _box(size) -> np.ndarray:
    s = np.array([[(i >> k) & 1 for k in range(3)] for i in range(8)], np.float64) * 2 - 1
    return s * np.asarray(size, np.float64) / 2


class MoverRenderer:
    """Draws the movers of one recording through ``lens`` under ``exposure``'s lighting;
    ``cfg`` the ``camera`` dict (its ``movers`` dict)."""

    def __init__(self, cfg: dict, lens: Lens, exposure: Exposure):
        self.mc, self.lens, self.exposure = cfg['movers'], lens, exposure
        light = exposure.light
        self._irr = light['ambient'] + light['sun'] * self.mc['hull_sun_factor']

    def polygons(self, m, t: float) -> List[np.ndarray]:
        """The mover ``m`` (a ``MoverState``) at time ``t`` (s) as convex 3D polygons, each
        (P, 3) in the platform frame."""
        L, Wd, H = (float(v) for v in m.size)
        R = _rot_z(float(m.yaw))
        pos = np.asarray(m.position, np.float64)
        if m.kind != 'bird':
            return [pos + _box((L, Wd, H)) @ R.T]
        bc = self.mc['bird']
        phase = 2 * math.pi * (bc['wing_beat_hz'] * t + _PHASE_STEP * int(m.ident))
        flap = math.radians(bc['flap_deg']) * math.sin(phase)
        root = L * bc['wing_root_frac'] / 2  # wing chord at the root, along the body
        span = Wd / 2
        body = _box((L, Wd * bc['body_width_frac'], H))
        polys = [body]
        for side in (1.0, -1.0):
            tip = np.array([-root / 2, side * span * math.cos(flap), span * math.sin(flap)])
            polys.append(np.array([[root, 0.0, 0.0], [-root, 0.0, 0.0], tip]))
        return [pos + p @ R.T for p in polys]

    def color(self, kind: str) -> np.ndarray:
        """(3,) signal of a mover kind's diffuse surface."""
        rgb = self.mc['colors'].get(kind, self.mc['colors']['default'])
        return srgb_to_linear(rgb) * self._irr * self.exposure.refl_scale

    def draw(self, lin: np.ndarray, depth: np.ndarray, movers: Sequence, t: float) -> np.ndarray:
        """Draw ``movers`` (``MoverState`` list at time ``t``) into the linear frame ``lin``
        (H, W, 3) and its ray ``depth`` (H, W) (both in place, far to near). Returns the
        (H, W) float32 coverage of the movers."""
        lens = self.lens
        cover = np.zeros(depth.shape, np.float32)
        dists = [float(np.linalg.norm(np.asarray(m.position) - lens.t_cp)) for m in movers]
        for i in np.argsort(dists)[::-1]:
            m, dist = movers[i], dists[i]
            polys = self.polygons(m, t)
            uv, _, ok = lens.project(np.concatenate(polys))
            if not ok.all():  # partly behind the camera or off the lens: not drawn
                continue
            margin = self.mc['patch_margin_px'] + lens.spread_px
            x0 = max(int(math.floor(uv[:, 0].min())) - margin, 0)
            y0 = max(int(math.floor(uv[:, 1].min())) - margin, 0)
            x1 = min(int(math.ceil(uv[:, 0].max())) + margin + 1, lens.W)
            y1 = min(int(math.ceil(uv[:, 1].max())) + margin + 1, lens.H)
            if x1 <= x0 or y1 <= y0:
                continue
            w, h = x1 - x0, y1 - y0
            s = int(self.mc['supersample'])
            while s > 1 and w * h * s * s > self.mc['max_patch_pixels']:
                s -= 1
            cov = np.zeros((h * s, w * s), np.float32)
            ss = np.round(((uv - np.array([x0, y0]) + 0.5) * s - 0.5) * _ONE).astype(np.int32)
            start = 0
            for p in polys:
                hull = cv2.convexHull(ss[start:start + len(p)].reshape(-1, 1, 2))
                cv2.fillConvexPoly(cov, hull, 1.0, cv2.LINE_8, _SHIFT)
                start += len(p)
            if s > 1:
                cov = cv2.resize(cov, (w, h), interpolation=cv2.INTER_AREA)
            cov = lens.blur(cov)
            sub_d = depth[y0:y1, x0:x1]
            cov *= (sub_d >= dist)  # hidden behind buildings and nearer movers
            sub = lin[y0:y1, x0:x1]
            sub *= (1 - cov)[..., None]
            sub += cov[..., None] * self.color(m.kind).astype(np.float32)
            sub_d[cov > self.mc['depth_threshold']] = dist
            np.maximum(cover[y0:y1, x0:x1], cov, out=cover[y0:y1, x0:x1])
        return cover
