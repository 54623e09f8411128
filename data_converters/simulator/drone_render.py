"""Drone rendering of the simulated colour camera: the drone's layers over the background.

- **Geometry** (body frame): body box, arms along the motor diagonal, motors,
  semi-transparent rotor discs, optional landing gear, LEDs (``drone_geometry``).
- **Rendering**: 3D points projected through the lens (``Lens.project``: with the
  distortion, so the footprint is exactly where the lens puts the 3D box) and filled as
  convex polygons on a supersampled patch around the drone (far parts first, back faces
  culled), box-downsampled (anti-aliasing), once per motion-blur sub-frame and averaged.
  Only the patch is rendered: cost does not grow with the image size. LEDs are point
  emitters (hidden behind the body box) through the lens's bloom: red at the front arms,
  green at the rear (DJI's arm lights), blinking as configured (``leds``).

Numbers: the ``drone`` dict of the ``camera`` dict of ``configs/simulator/_base_/camera.py``
(its ``default`` shape, overridden per drone model).
"""
import math
from typing import List, Tuple

import cv2
import numpy as np

from ..drones import DroneSpec
from .colour import srgb_to_linear
from .exposure import Exposure
from .lens import Lens, splat
from .state import DroneState

_SHIFT = 4  # fixed-point bits for cv2 polygon filling (sub-pixel vertex precision)
_ONE = 1 << _SHIFT


# ----------------------------------------------------------------------------- geometry
def _box_corners(center, half, R=np.eye(3)) -> np.ndarray:
    """(8, 3) corners of a box (centre (3,), half sizes (3,), axes rotation (3, 3)).
    Corner index bits: x = bit 0, y = bit 1, z = bit 2."""
    s = np.array([[(i >> k) & 1 for k in range(3)] for i in range(8)], np.float64) * 2 - 1
    return np.asarray(center, np.float64) + (s * np.asarray(half)) @ np.asarray(R).T


# faces of _box_corners as (corner indices in order, outward normal in box axes)
_BOX_FACES = (((0, 2, 6, 4), (-1, 0, 0)), ((1, 3, 7, 5), (1, 0, 0)),
              ((0, 1, 5, 4), (0, -1, 0)), ((2, 3, 7, 6), (0, 1, 0)),
              ((0, 1, 3, 2), (0, 0, -1)), ((4, 5, 7, 6), (0, 0, 1)))


def _cylinder(center, radius, z0, z1, n) -> np.ndarray:
    """(2n, 3) points on the rims of a vertical cylinder (body frame)."""
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.stack([center[0] + radius * np.cos(a), center[1] + radius * np.sin(a)], 1)
    return np.concatenate([np.c_[ring, np.full(n, z0)], np.c_[ring, np.full(n, z1)]])


def drone_geometry(drone: DroneSpec, shape: dict) -> Tuple[np.ndarray, List[dict], np.ndarray]:
    """Body-frame geometry of a multirotor (x forward, y left, z up, origin body centre).

    Returns ``points`` (P, 3), ``parts`` (each a dict: ``idx`` indices into points,
    ``kind`` 'face' | 'hull' | 'disc', ``albedo`` (3,) linear, ``normal`` (3,) body frame for
    faces), ``leds`` (M, 3). The opaque parts fill the length x width x height box; the rotor
    discs reach beyond it (DJI sizes are without propellers)."""
    L, W, H = drone.length, drone.width, drone.height
    body_alb = srgb_to_linear(drone.body_color)
    rotor_alb = srgb_to_linear(shape['rotor_color'])
    pts: List[np.ndarray] = []
    parts: List[dict] = []

    def add(p, kind, albedo, normal=None):
        start = sum(len(q) for q in pts)
        pts.append(np.asarray(p, np.float64))
        parts.append(dict(idx=np.arange(start, start + len(p)), kind=kind,
                          albedo=np.asarray(albedo, np.float64),
                          normal=None if normal is None else np.asarray(normal, np.float64)))

    bl, bw, bh = L * shape['body_length_frac'], W * shape['body_width_frac'], \
        H * shape['body_height_frac']
    bz = H * shape['body_z_frac']
    corners = _box_corners((0, 0, bz), (bl / 2, bw / 2, bh / 2))
    for idx, n in _BOX_FACES:
        add(corners[list(idx)], 'face', body_alb, n)

    # motors on the diagonal: the motor-to-motor diagonal split in the length:width ratio
    half_diag = drone.diagonal / 2
    norm = math.hypot(L, W)
    ma, mb = half_diag * L / norm, half_diag * W / norm
    at = H * shape['arm_thickness_frac']
    az = H * shape['arm_z_frac']
    rz = H * shape['rotor_z_frac']
    mr = drone.rotor_diameter * shape['motor_radius_frac']
    leds = []
    for sx, sy in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
        m = np.array([sx * ma, sy * mb])
        d = m / np.linalg.norm(m)
        # arm from the body wall (not the centre: it must not paint over the body) to motor
        t_in = min((bl / 2) / abs(d[0]), (bw / 2) / abs(d[1]))
        length = np.linalg.norm(m) - t_in
        mid = d * (t_in + length / 2)
        Ra = np.array([[d[0], -d[1], 0], [d[1], d[0], 0], [0, 0, 1]])
        add(_box_corners((mid[0], mid[1], az), (length / 2, at / 2, at / 2), Ra), 'hull',
            body_alb)
        add(_cylinder(m, mr, az - at / 2, rz, shape['motor_samples']), 'hull', body_alb)
        a = np.linspace(0, 2 * np.pi, shape['rotor_samples'], endpoint=False)
        rr = drone.rotor_diameter / 2
        add(np.c_[m[0] + rr * np.cos(a), m[1] + rr * np.sin(a), np.full(len(a), rz)],
            'disc', rotor_alb)
        leds.append((m[0], m[1], az - at / 2))
    if shape['landing_gear']:
        gl = H * shape['gear_leg_frac']
        gy = W * shape['gear_spread_frac']
        gx = bl / 2 * shape['gear_x_frac']
        z_bot, z_top = -H / 2, bz - bh / 2
        for sy in (1, -1):
            for sx in (1, -1):
                add(_box_corners((sx * gx, sy * gy, (z_bot + z_top) / 2),
                                 (gl / 2, gl / 2, (z_top - z_bot) / 2)), 'hull', body_alb)
            add(_box_corners((0, sy * gy, z_bot + gl / 2), (bl / 2, gl / 2, gl / 2)), 'hull',
                body_alb)
    return np.concatenate(pts), parts, np.asarray(leds, np.float64)


# ----------------------------------------------------------------------------- renderer
class DroneRenderer:
    """Renders one ``drone`` through ``lens`` under ``exposure``'s lighting; ``cfg`` the
    ``camera`` dict (its ``drone`` dict: the shape, ``default`` updated by the drone's
    key; its ``leds``: colours and blinking); ``blink_phase`` the blinking LEDs' phase
    (fraction of a period)."""

    def __init__(self, drone: DroneSpec, cfg: dict, lens: Lens, exposure: Exposure,
                 blink_phase: float = 0.0):
        self.cfg, self.lens, self.exposure = cfg, lens, exposure
        shape = dict(cfg['drone']['default'])
        shape.update(cfg['drone'].get(drone.key, {}) or {})
        self._pts_body, self._parts, self._leds_body = drone_geometry(drone, shape)
        self._shape = shape
        self._body_idx = np.concatenate([p['idx'] for p in self._parts if p['kind'] == 'face'])
        # LED energy = radiance * area * fx * fy / Z^2 (px units), Z applied per frame;
        # DJI's arm lights: red at the front arms, green at the rear ones (body x > 0 front)
        led_area = np.pi * shape['led_radius_m'] ** 2
        lc = cfg['drone']['leds']
        self._led_front = self._leds_body[:, 0] > 0
        colors = np.where(self._led_front[:, None], srgb_to_linear(lc['front_color']),
                          srgb_to_linear(lc['rear_color']))
        self._led_energy = (colors * shape['led_radiance'] * led_area
                            * lens.fx * lens.fy * exposure.emit_scale)  # (M, 3)
        self._blink_hz = np.where(self._led_front, lc['front_blink_hz'], lc['rear_blink_hz'])
        self._duty = np.where(self._led_front, lc['front_duty'], lc['rear_duty'])
        self._blink_phase = float(blink_phase)

    def led_on(self, t: float) -> np.ndarray:
        """(M,) 1.0 where an LED is lit at time ``t`` (s), else 0.0: a blinking LED (rate
        > 0) is lit over the first ``duty`` of each period (phase per recording)."""
        cyc = np.mod(t * self._blink_hz + self._blink_phase, 1.0)
        return np.where((self._blink_hz <= 0) | (cyc < self._duty), 1.0, 0.0)

    def layers(self, states: List[DroneState], need_mask: bool = True):
        """Render the drone over the sub-frame states on a supersampled patch.

        Returns None (nothing visible) or (x0, y0, col (h, w, 3) premultiplied signal,
        alpha (h, w), opaque_max (h, w) max over sub-frames of the opaque coverage (zeros
        unless ``need_mask``), leds (h, w, 3) emitter signal)."""
        dc = self.cfg['drone']
        lens = self.lens
        nsub = len(states)
        P = len(self._pts_body)
        world = np.concatenate([s.position + self._pts_body @ s.body_to_platform().T
                                for s in states])
        leds_w = np.concatenate([s.position + self._leds_body @ s.body_to_platform().T
                                 for s in states])
        uv, z, ok = lens.project(np.concatenate([world, leds_w]))
        uv_p, z_p, ok_p = uv[:nsub * P].reshape(nsub, P, 2), z[:nsub * P].reshape(nsub, P), \
            ok[:nsub * P].reshape(nsub, P)
        nl = len(self._leds_body)
        uv_l, z_l, ok_l = uv[nsub * P:], z[nsub * P:], ok[nsub * P:]
        # a part is drawn in a sub-frame only if all its points project validly
        draw = np.array([[ok_p[k, p['idx']].all() for p in self._parts] for k in range(nsub)])
        if not draw.any():
            return None
        used = np.zeros((nsub, P), bool)
        for k in range(nsub):
            for j, p in enumerate(self._parts):
                if draw[k, j]:
                    used[k, p['idx']] = True
        pu = uv_p[used]
        margin = dc['patch_margin_px'] + lens.spread_px
        x0 = max(int(math.floor(pu[:, 0].min())) - margin, 0)
        y0 = max(int(math.floor(pu[:, 1].min())) - margin, 0)
        x1 = min(int(math.ceil(pu[:, 0].max())) + margin + 1, lens.W)
        y1 = min(int(math.ceil(pu[:, 1].max())) + margin + 1, lens.H)
        if x1 <= x0 or y1 <= y0:
            return None
        w, h = x1 - x0, y1 - y0
        s = int(dc['supersample'])
        # the work is patch area * s^2 * sub-frames: lower s for near / blurred drones
        # (motion blur already averages along the motion)
        while s > 1 and w * h * s * s * nsub > dc['max_patch_pixels']:
            s -= 1
        hs, ws = h * s, w * s
        col_acc = np.zeros((hs, ws, 3), np.float32)
        alpha_acc = np.zeros((hs, ws), np.float32)
        opq_max = np.zeros((h, w), np.float32)
        col = np.zeros_like(col_acc)
        alpha = np.zeros_like(alpha_acc)
        opq = np.zeros_like(alpha_acc)
        # pixel u (centre) covers [u - .5, u + .5]; its s x s sub-pixels have centres at
        # u - .5 + (j + .5) / s -> supersampled coordinate (u - x0 + .5) * s - .5
        to_ss = np.array([x0, y0], np.float64)
        cam_pos = lens.t_cp
        refl_scale = self.exposure.refl_scale
        hull_sun = self._shape['hull_sun_factor']
        irr_hull = self.exposure.light['ambient'] + self.exposure.light['sun'] * hull_sun
        disc_alpha = self._shape['rotor_alpha']
        for k, st in enumerate(states):
            if k:
                col.fill(0)
                alpha.fill(0)
                opq.fill(0)
            R = st.body_to_platform()
            ss = np.round(((uv_p[k] - to_ss + 0.5) * s - 0.5) * _ONE).astype(np.int32)
            order = np.argsort([-z_p[k, p['idx']].mean() for p in self._parts])  # far first
            for j in order:
                if not draw[k, j]:
                    continue
                part = self._parts[j]
                if part['kind'] == 'face':
                    n_w = R @ part['normal']
                    centre = world[k * P + part['idx']].mean(0)
                    if n_w @ (centre - cam_pos) >= 0:  # back face
                        continue
                    sig = part['albedo'] * self.exposure.irradiance(n_w[None])[0] * refl_scale
                else:
                    sig = part['albedo'] * irr_hull * refl_scale
                hull = cv2.convexHull(ss[part['idx']].reshape(-1, 1, 2))
                if part['kind'] == 'disc':
                    self._blend_disc(col, alpha, hull, sig, disc_alpha)
                    continue
                color = tuple(float(c) for c in sig)
                cv2.fillConvexPoly(col, hull, color, cv2.LINE_8, _SHIFT)
                cv2.fillConvexPoly(alpha, hull, 1.0, cv2.LINE_8, _SHIFT)
                cv2.fillConvexPoly(opq, hull, 1.0, cv2.LINE_8, _SHIFT)
            col_acc += col
            alpha_acc += alpha
            if need_mask:
                np.maximum(opq_max, self._down(opq, s, w, h), out=opq_max)
        col_d = lens.blur(self._down(col_acc, s, w, h) / nsub)
        alpha_d = lens.blur(self._down(alpha_acc, s, w, h) / nsub)
        leds = np.zeros((h, w, 3), np.float32)
        ok_l = ok_l & ~self._leds_behind_body(uv_p, z_p, ok_p, uv_l, z_l)
        if nl and ok_l.any():
            on = np.concatenate([self.led_on(st.t) for st in states])
            e = np.tile(self._led_energy, (nsub, 1)) * on[:, None] / (z_l[:, None] ** 2) / nsub
            splat(leds, uv_l[ok_l, 0] - x0, uv_l[ok_l, 1] - y0, e[ok_l])
            leds = lens.bloom(leds)
        return x0, y0, col_d, alpha_d, opq_max, leds

    def _leds_behind_body(self, uv_p, z_p, ok_p, uv_l, z_l) -> np.ndarray:
        """(nsub * M,) True for LEDs hidden by the body box: inside its projected outline
        and farther than its centre (the one self-occlusion that shows: rear LEDs)."""
        nsub, nl = len(uv_p), len(self._leds_body)
        hidden = np.zeros(nsub * nl, bool)
        bi = self._body_idx
        for k in range(nsub):
            if not ok_p[k, bi].all():
                continue
            hull = cv2.convexHull(uv_p[k, bi].astype(np.float32).reshape(-1, 1, 2))
            zc = z_p[k, bi].mean()
            for i in range(nl):
                j = k * nl + i
                if z_l[j] > zc and cv2.pointPolygonTest(
                        hull, (float(uv_l[j, 0]), float(uv_l[j, 1])), False) >= 0:
                    hidden[j] = True
        return hidden

    @staticmethod
    def _down(img: np.ndarray, s: int, w: int, h: int) -> np.ndarray:
        """Box-downsample a supersampled patch by the integer factor ``s``."""
        return img if s == 1 else cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)

    @staticmethod
    def _blend_disc(col, alpha, hull, sig, a):
        """Premultiplied 'over' of a semi-transparent convex polygon (in place)."""
        x, y, bw, bh = cv2.boundingRect(hull)  # in fixed-point units
        xa, ya = max(x >> _SHIFT, 0), max(y >> _SHIFT, 0)
        xb = min(((x + bw) >> _SHIFT) + 2, col.shape[1])
        yb = min(((y + bh) >> _SHIFT) + 2, col.shape[0])
        if xb <= xa or yb <= ya:
            return
        m = np.zeros((yb - ya, xb - xa), np.float32)
        off = np.array([xa, ya], np.int32) * _ONE
        cv2.fillConvexPoly(m, hull - off, float(a), cv2.LINE_8, _SHIFT)
        sub_c, sub_a = col[ya:yb, xa:xb], alpha[ya:yb, xa:xb]
        sub_c *= (1 - m)[..., None]
        sub_c += m[..., None] * np.asarray(sig, np.float32)
        sub_a *= (1 - m)
        sub_a += m
