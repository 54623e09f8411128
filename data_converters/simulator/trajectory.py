"""Smooth random drone flights inside the paper's collection envelope.

A waypoint schedule (fly-to and hover segments, waypoints mostly inside the camera's field
of view) drives a tracking controller integrated at ``integration_hz``:
waypoint -> first-order target lag -> saturated position loop (speed cap, braking
distance) -> velocity lag
(acceleration cap) -> acceleration lag (jerk cap). Jerk is constant over each integration
step, so the stored trajectory is piecewise cubic with continuous position, velocity and
acceleration (C2), and ``state_at`` evaluates it exactly between steps.

Segments: hover (the waypoint stays), cruise (a new waypoint at a moderate speed) and dash
(the farthest reachable waypoint of a batch, at a high speed: the paper's 0-15 m/s reach
their top). Yaw is decoupled from the heading, per segment (``yaw_modes``): ``follow`` the
velocity heading with a lag (a slow free turn while hovering), ``offset`` the heading plus
+-90 deg (sideways) or 180 deg (backward flight), ``hold`` a fixed yaw, ``spin`` at a
constant rate. Pitch and roll come from the thrust vector a multirotor needs (acceleration
+ drag + gravity). All numbers come from the simulator config's ``flight`` dict.
"""
import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from srcf_uav.recording import wrap_angle

from .state import DroneState

_REQUIRED = ('max_horizontal_m', 'max_vertical_m', 'min_range_m', 'min_height_above_ground_m',
             'ground_z', 'speed_cap_mps', 'speed_min_mps', 'accel_max_mps2', 'jerk_max_mps3',
             'target_tau_s', 'pos_gain_per_s', 'speed_tau_s', 'vel_tau_s', 'acc_tau_s',
             'integration_hz', 'time_pad_s', 'hover_prob', 'segment_s', 'hover_s',
             'yaw_follow_speed_mps', 'yaw_gain_per_s', 'yaw_tau_s', 'yaw_rate_max_dps',
             'hover_yaw_rate_dps', 'gravity_mps2', 'drag_per_s', 'rotor_rpm',
             'camera_pitch_deg', 'camera_fov_deg', 'fov_margin_deg', 'outside_fov_prob',
             'max_tries',
             'waypoint_range_margin', 'brake_decel_mps2', 'dash_prob', 'dash_speed_mps',
             'dash_max_range_m', 'move_time_frac', 'yaw_modes', 'yaw_offsets_deg', 'spin_rate_dps')

# yaw modes of a segment (``yaw_modes`` keys, in this order)
_YAW_MODES = ('follow', 'offset', 'hold', 'spin')

# candidates drawn per rejection-sampling round of a waypoint
_BATCH = 64


def _check(cfg: dict):
    missing = [k for k in _REQUIRED if k not in cfg]
    if missing:
        raise KeyError(f'config flight: missing fields {missing}')


@dataclass
class FlightStates:
    """Vectorised truth at N instants (sensor clock): ``t`` (N,); ``position``,
    ``velocity``, ``acceleration`` (N, 3) platform frame; ``yaw``, ``pitch``, ``roll``,
    ``yaw_rate``, ``rotor_phase`` (N,) rad (yaw wrapped to [-pi, pi))."""
    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    yaw: np.ndarray
    yaw_rate: np.ndarray
    pitch: np.ndarray
    roll: np.ndarray
    rotor_phase: np.ndarray

    def __len__(self):
        return len(self.t)

    def state(self, i: int) -> DroneState:
        return DroneState(t=float(self.t[i]), position=self.position[i].copy(),
                          velocity=self.velocity[i].copy(), yaw=float(self.yaw[i]),
                          pitch=float(self.pitch[i]), roll=float(self.roll[i]),
                          rotor_phase=float(self.rotor_phase[i]))


class Flight:
    """One flight: the integrated grid and its exact piecewise-cubic evaluation.

    Grid arrays (K,): times ``t_start + k * dt``; ``p``, ``v``, ``a`` (K, 3); ``j`` (K-1, 3)
    jerk per step; ``psi`` (K,) unwrapped yaw and ``r`` (K,) yaw rate."""

    def __init__(self, cfg: dict, t_start: float, dt: float, p, v, a, j, psi, r,
                 waypoints: np.ndarray, hover: np.ndarray):
        self.cfg = cfg
        self.t_start = float(t_start)
        self.dt = float(dt)
        self.p, self.v, self.a, self.j = p, v, a, j
        self.psi, self.r = psi, r
        self.waypoints = waypoints
        self.hover = hover
        self.t_end = self.t_start + (len(p) - 1) * self.dt

    # ------------------------------------------------------------------ sampling
    @classmethod
    def sample(cls, cfg: dict, rng: np.random.Generator, duration_s: float, t0: float,
               camera_pitch_deg: Optional[float] = None) -> 'Flight':
        """A random flight covering ``[t0 - time_pad_s, t0 + duration_s + time_pad_s]``
        (sensor clock, s) that respects the envelope; retried up to ``max_tries``."""
        _check(cfg)
        if camera_pitch_deg is not None:
            cfg = dict(cfg, camera_pitch_deg=float(camera_pitch_deg))
        pad = cfg['time_pad_s']
        for _ in range(int(cfg['max_tries'])):
            f = cls._integrate(cfg, rng, t0 - pad, duration_s + 2 * pad)
            if f.check_envelope() is None:
                return f
        raise RuntimeError(f'config flight: no flight within the envelope after '
                           f'{cfg["max_tries"]} tries ({f.check_envelope()}); widen the '
                           f'envelope or the FoV margins')

    def check_envelope(self) -> Optional[str]:
        """None when the grid respects the envelope, else what it broke."""
        c = self.cfg
        h = np.linalg.norm(self.p[:, :2], axis=1)
        rng_ = np.linalg.norm(self.p, axis=1)
        sp = np.linalg.norm(self.v, axis=1)
        checks = (('horizontal distance', h.max(), h.max() <= c['max_horizontal_m']),
                  ('vertical distance', np.abs(self.p[:, 2]).max(),
                   np.abs(self.p[:, 2]).max() <= c['max_vertical_m']),
                  ('height above ground', self.p[:, 2].min() - c['ground_z'],
                   self.p[:, 2].min() - c['ground_z'] >= c['min_height_above_ground_m']),
                  ('range', rng_.min(), rng_.min() >= c['min_range_m']),
                  ('speed', sp.max(), sp.max() <= c['speed_cap_mps'] * (1 + 1e-6)))
        for name, val, ok in checks:
            if not ok:
                return f'{name} {val:.2f}'
        return None

    @staticmethod
    def _waypoint(cfg, rng, prev: Optional[np.ndarray], farthest: bool = False) -> np.ndarray:
        """One waypoint: inside the envelope (with margins), mostly inside the camera FoV,
        and (after ``prev``) reachable along a chord that keeps the minimum range;
        ``farthest``: the candidate of the batch farthest from ``prev`` (a dash)."""
        half_h = math.radians(cfg['camera_fov_deg'][0] / 2 - cfg['fov_margin_deg'][0])
        half_v = math.radians(cfg['camera_fov_deg'][1] / 2 - cfg['fov_margin_deg'][1])
        pitch = math.radians(cfg['camera_pitch_deg'])
        z_lo = max(cfg['ground_z'] + cfg['min_height_above_ground_m'], -cfg['max_vertical_m'])
        z_hi = cfg['max_vertical_m']
        r_lo = cfg['min_range_m'] * cfg['waypoint_range_margin']
        r_hi = cfg['max_horizontal_m']
        for _ in range(int(cfg['max_tries'])):
            n = _BATCH
            rh = rng.uniform(r_lo, r_hi, n)
            inside = rng.random(n) >= cfg['outside_fov_prob']
            az = np.where(inside, rng.uniform(-half_h, half_h, n),
                          rng.uniform(-np.pi / 2, np.pi / 2, n))
            el = rng.uniform(pitch - half_v, pitch + half_v, n)
            z = np.where(inside, rh * np.tan(el), rng.uniform(z_lo, z_hi, n))
            # az from north (+y), clockwise to east (+x)
            pts = np.stack([rh * np.sin(az), rh * np.cos(az), z], axis=1)
            ok = (z >= z_lo) & (z <= z_hi) & (np.linalg.norm(pts, axis=1) >= r_lo)
            if prev is not None:
                d = pts - prev
                s = np.clip(-(d @ prev) / np.maximum(np.sum(d * d, 1), 1e-9), 0, 1)
                closest = prev + s[:, None] * d
                # waypoint_range_margin: the controller's path bends a little off the chord
                ok &= np.linalg.norm(closest, axis=1) >= r_lo
            if farthest:  # dashes stay where the sensors still see a small drone
                ok &= rh <= cfg['dash_max_range_m']
            idx = np.flatnonzero(ok)
            if len(idx) and farthest and prev is not None:
                return pts[idx[np.argmax(np.linalg.norm(pts[idx] - prev, axis=1))]]
            if len(idx):
                return pts[idx[0]]
        raise RuntimeError('config flight: cannot draw a waypoint inside the envelope and '
                           'the camera FoV; check camera_fov_deg, fov_margin_deg, '
                           'max_vertical_m, ground_z')

    @staticmethod
    def _travel_s(cfg, dist: float, speed: float) -> float:
        """Time (s) to fly ``dist`` m at cruise ``speed`` m/s: the cruise, the extra time
        of accelerating and braking, and the controller's lags."""
        v = min(speed, math.sqrt(cfg['accel_max_mps2'] * dist))
        return (dist / max(v, 1e-6) + v / (2 * cfg['accel_max_mps2'])
                + v / (2 * cfg['brake_decel_mps2']) + cfg['target_tau_s'] + cfg['vel_tau_s'])

    @classmethod
    def _integrate(cls, cfg, rng, t_start: float, span_s: float) -> 'Flight':
        hz = cfg['integration_hz']
        dt = 1.0 / hz
        k_steps = int(math.ceil(span_s * hz)) + 1
        # the segment schedule
        seg_t, seg_w, seg_s, seg_yr, seg_h = [], [], [], [], []
        seg_mode, seg_yaw = [], []  # yaw mode index; its target offset / yaw / rate (rad)
        modes = cfg['yaw_modes']
        mode_p = np.array([modes[m] for m in _YAW_MODES], np.float64)
        mode_p /= mode_p.sum()
        vcap = cfg['speed_cap_mps']
        w = w_init = cls._waypoint(cfg, rng, None)  # where the flight starts
        t = 0.0
        while t <= span_s:
            u = rng.random()
            hover = u < cfg['hover_prob']
            if hover:
                dur = rng.uniform(*cfg['hover_s'])
                speed = cfg['speed_min_mps']
            else:
                dash = u < cfg['hover_prob'] + cfg['dash_prob']
                prev, w = w, cls._waypoint(cfg, rng, w, farthest=dash)
                if dash:
                    lo, hi = cfg['dash_speed_mps']
                    speed = rng.uniform(min(lo, vcap), min(hi, vcap))
                else:
                    speed = rng.uniform(cfg['speed_min_mps'], vcap)
                # the next segment starts about when this one arrives (a fraction of the
                # travel time: early = fly through, late = a short stop), within segment_s
                dur = float(np.clip(cls._travel_s(cfg, np.linalg.norm(w - prev), speed)
                                    * rng.uniform(*cfg['move_time_frac']), *cfg['segment_s']))
            seg_t.append(t)
            seg_w.append(w)
            seg_s.append(speed)
            seg_yr.append(math.radians(rng.uniform(*cfg['hover_yaw_rate_dps'])))
            seg_h.append(hover)
            mode = int(rng.choice(len(_YAW_MODES), p=mode_p))
            if _YAW_MODES[mode] == 'offset':
                target = math.radians(float(rng.choice(cfg['yaw_offsets_deg'])))
            elif _YAW_MODES[mode] == 'hold':
                target = rng.uniform(-math.pi, math.pi)
            elif _YAW_MODES[mode] == 'spin':
                target = math.radians(rng.uniform(*cfg['spin_rate_dps'])) * rng.choice((-1, 1))
            else:
                target = 0.0
            seg_mode.append(mode)
            seg_yaw.append(target)
            t += dur
        seg_t.append(float('inf'))

        a_tgt = 1 - math.exp(-dt / cfg['target_tau_s'])
        a_spd = 1 - math.exp(-dt / cfg['speed_tau_s'])
        a_yaw = 1 - math.exp(-dt / cfg['yaw_tau_s'])
        kp, tv, ta = cfg['pos_gain_per_s'], cfg['vel_tau_s'], cfg['acc_tau_s']
        brake2 = 2 * cfg['brake_decel_mps2']
        amax, jmax = cfg['accel_max_mps2'], cfg['jerk_max_mps3']
        follow, ky = cfg['yaw_follow_speed_mps'], cfg['yaw_gain_per_s']
        rmax = math.radians(cfg['yaw_rate_max_dps'])
        spin, hold = _YAW_MODES.index('spin'), _YAW_MODES.index('hold')

        P = np.empty((k_steps, 3))
        V = np.zeros((k_steps, 3))
        A = np.zeros((k_steps, 3))
        J = np.zeros((max(k_steps - 1, 0), 3))
        PSI = np.empty(k_steps)
        R = np.zeros(k_steps)
        # plain floats: this loop runs K times per flight
        px, py, pz = (float(x) for x in w_init)
        gx, gy, gz = px, py, pz
        vx = vy = vz = ax = ay = az = 0.0
        s = seg_s[0]
        psi = rng.uniform(-math.pi, math.pi)
        r = 0.0
        si = 0
        for k in range(k_steps):
            P[k] = (px, py, pz)
            V[k] = (vx, vy, vz)
            A[k] = (ax, ay, az)
            PSI[k] = psi
            R[k] = r
            if k == k_steps - 1:
                break
            tk = k * dt
            while tk >= seg_t[si + 1]:
                si += 1
            wx, wy, wz = seg_w[si]
            gx += (wx - gx) * a_tgt
            gy += (wy - gy) * a_tgt
            gz += (wz - gz) * a_tgt
            s += (seg_s[si] - s) * a_spd
            cx, cy, cz = kp * (gx - px), kp * (gy - py), kp * (gz - pz)
            n = math.sqrt(cx * cx + cy * cy + cz * cz)
            # linear near the target, braking-distance limited further out, then the cap
            lim = min(s, vcap, math.sqrt(brake2 * n / kp))
            if n > lim:
                cx, cy, cz = cx * lim / n, cy * lim / n, cz * lim / n
            qx, qy, qz = (cx - vx) / tv, (cy - vy) / tv, (cz - vz) / tv
            n = math.sqrt(qx * qx + qy * qy + qz * qz)
            if n > amax:
                qx, qy, qz = qx * amax / n, qy * amax / n, qz * amax / n
            jx, jy, jz = (qx - ax) / ta, (qy - ay) / ta, (qz - az) / ta
            n = math.sqrt(jx * jx + jy * jy + jz * jz)
            if n > jmax:
                jx, jy, jz = jx * jmax / n, jy * jmax / n, jz * jmax / n
            J[k] = (jx, jy, jz)
            d2, d3 = dt * dt / 2, dt * dt * dt / 6
            px += vx * dt + ax * d2 + jx * d3
            py += vy * dt + ay * d2 + jy * d3
            pz += vz * dt + az * d2 + jz * d3
            vx += ax * dt + jx * d2
            vy += ay * dt + jy * d2
            vz += az * dt + jz * d2
            ax += jx * dt
            ay += jy * dt
            az += jz * dt
            # yaw by the segment's mode; follow / offset: the heading weight rises smoothly
            # with horizontal speed (a slow free turn when hovering)
            mode = seg_mode[si]
            if mode == spin:
                r_des = max(-rmax, min(rmax, seg_yaw[si]))
            elif mode == hold:
                err = (seg_yaw[si] - psi + math.pi) % (2 * math.pi) - math.pi
                r_des = max(-rmax, min(rmax, ky * err))
            else:
                sh = math.hypot(vx, vy)
                x = min(sh / follow, 1.0)
                wgt = x * x * (3 - 2 * x)
                err = (math.atan2(vy, vx) + seg_yaw[si] - psi + math.pi) % (2 * math.pi) \
                    - math.pi
                r_des = wgt * max(-rmax, min(rmax, ky * err)) + (1 - wgt) * seg_yr[si]
            r_new = r + (r_des - r) * a_yaw
            psi += 0.5 * (r + r_new) * dt
            r = r_new
        return cls(cfg, t_start, dt, P, V, A, J, PSI, R, np.asarray(seg_w),
                   np.asarray(seg_h, bool))

    # ------------------------------------------------------------------ evaluation
    def states_at(self, ts) -> FlightStates:
        """Exact truth at the (N,) sensor-clock times ``ts`` (s), inside
        ``[t_start, t_end]``."""
        ts = np.atleast_1d(np.asarray(ts, np.float64))
        tol = 1e-6
        if ts.size and (ts.min() < self.t_start - tol or ts.max() > self.t_end + tol):
            raise ValueError(f'flight covers [{self.t_start:.3f}, {self.t_end:.3f}] s; asked '
                             f'[{ts.min():.3f}, {ts.max():.3f}] (raise flight.time_pad_s)')
        rel = ts - self.t_start
        k = np.clip(np.floor(rel / self.dt).astype(np.int64), 0, len(self.p) - 2)
        tau = (rel - k * self.dt)[:, None]
        p0, v0, a0, j0 = self.p[k], self.v[k], self.a[k], self.j[k]
        pos = p0 + v0 * tau + a0 * tau ** 2 / 2 + j0 * tau ** 3 / 6
        vel = v0 + a0 * tau + j0 * tau ** 2 / 2
        acc = a0 + j0 * tau
        t1 = tau[:, 0]
        r0, r1 = self.r[k], self.r[k + 1]
        psi = self.psi[k] + r0 * t1 + (r1 - r0) * t1 ** 2 / (2 * self.dt)
        rate = r0 + (r1 - r0) * t1 / self.dt
        pitch, roll = self._attitude(vel, acc, psi)
        phase = np.mod(2 * np.pi * self.cfg['rotor_rpm'] / 60.0 * rel, 2 * np.pi)
        return FlightStates(ts, pos, vel, acc, wrap_angle(psi), rate, pitch, roll, phase)

    def state_at(self, t: float) -> DroneState:
        """The truth at one sensor-clock time ``t`` (s)."""
        return self.states_at([t]).state(0)

    def _attitude(self, vel, acc, psi):
        """Pitch (nose up +) and roll (right wing down +) tilting the thrust along
        ``acc + drag * vel + g z``."""
        f = acc + self.cfg['drag_per_s'] * vel
        f[:, 2] += self.cfg['gravity_mps2']
        c, s = np.cos(psi), np.sin(psi)
        f_fwd = f[:, 0] * c + f[:, 1] * s
        f_left = -f[:, 0] * s + f[:, 1] * c
        norm = np.linalg.norm(f, axis=1)
        pitch = -np.arctan2(f_fwd, f[:, 2])
        roll = -np.arcsin(np.clip(f_left / np.maximum(norm, 1e-9), -1, 1))
        return pitch, roll


__all__ = ['Flight', 'FlightStates']
