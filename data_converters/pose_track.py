"""The drone's pose track: the flight log on the sensor clock in the platform frame.

Rows with GPSLevel >= ``min_gps_level`` are kept; ``t_sensor = t_log - clock_offset_s``
(meta.json's convention); WGS84 -> UTM grid by :class:`~srcf_uav_converters.geo.PlatformFrame`;
compass headings -> platform yaw with the grid's true north and east (:func:`grid_axes`).
:meth:`PoseTrack.interpolate` gives the pose at any sensor time (cubic Hermite on positions
with the logged velocities, linear velocity, yaw on the circle). Used by the converter
(:mod:`~srcf_uav_converters.uav_converter`) and clock alignment
(:mod:`~srcf_uav_converters.clock_align`).
"""
from dataclasses import dataclass

import numpy as np

from srcf_uav.recording import wrap_angle

from .dji_log_layouts import FlightLog


# ============================================================================ axes
def grid_axes(frame, cfg):
    """``(north, east)``, each (2,): the platform-grid directions of true north and east
    (``grid_correction``: measured at the platform origin over ``grid_probe_m``; else the
    literal axes +y / +x)."""
    if cfg['grid_correction']:
        return frame.true_axes_in_grid(cfg['grid_probe_m'])
    return np.array([0.0, 1.0]), np.array([1.0, 0.0])


# ============================================================================ angles
def heading_to_yaw(heading_deg, north=np.array([0.0, 1.0]), east=np.array([1.0, 0.0])):
    """Compass heading (deg clockwise from true north, (N,)) -> platform yaw (N,) in
    [-pi, pi), counter-clockwise from +x. With the literal axes this is
    ``pi/2 - radians(heading)``; ``north``/``east`` (2,) from
    :meth:`PlatformFrame.true_axes_in_grid` add the grid convergence."""
    h = np.radians(np.asarray(heading_deg, np.float64))
    d = np.cos(h)[..., None] * north + np.sin(h)[..., None] * east
    return wrap_angle(np.arctan2(d[..., 1], d[..., 0]))


# ============================================================================ pose track
@dataclass
class PoseTrack:
    """Valid drone log rows on the sensor clock, platform frame. ``t`` (M,) seconds relative
    to the recording's reference second; ``pos`` (M, 3) body centre; ``vel`` (M, 3) m/s;
    ``yaw`` (M,) rad; ``gps_level`` (M,) int."""
    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    yaw: np.ndarray
    gps_level: np.ndarray

    def interpolate(self, tq, max_gap: float, eps: float = 0.0):
        """Pose at sensor times ``tq`` (K,). Returns ``valid`` (K,) bool (a valid row within
        ``max_gap`` s before and after; a row within ``eps`` s of ``tq`` counts as both),
        ``pos`` (K, 3), ``vel`` (K, 3), ``yaw`` (K,), ``gps_level`` (K,); invalid entries
        are NaN / 0."""
        tq = np.asarray(tq, np.float64)
        k, m = len(tq), len(self.t)
        pos = np.full((k, 3), np.nan)
        vel = np.full((k, 3), np.nan)
        yaw = np.full(k, np.nan)
        gps = np.zeros(k, int)
        if m == 0 or k == 0:
            return np.zeros(k, bool), pos, vel, yaw, gps
        i0 = np.searchsorted(self.t, tq + eps, side='right') - 1   # t[i0] <= tq (+ eps)
        i1 = np.searchsorted(self.t, tq - eps, side='left')        # t[i1] >= tq (- eps)
        i1 = np.where((i0 >= 0) & (i0 < i1), i1, np.maximum(i0, 0))  # exact row: i1 = i0
        ok0 = i0 >= 0
        ok1 = i1 < m
        a = np.clip(i0, 0, m - 1)
        b = np.clip(i1, 0, m - 1)
        valid = (ok0 & ok1 & (tq - self.t[a] <= max_gap + eps)
                 & (self.t[b] - tq <= max_gap + eps))
        a, b, tv = a[valid], b[valid], tq[valid]
        h = self.t[b] - self.t[a]
        same = h <= 0
        hs = np.where(same, 1.0, h)
        s = np.where(same, 0.0, np.clip((tv - self.t[a]) / hs, 0.0, 1.0))[:, None]
        h00 = 2 * s ** 3 - 3 * s ** 2 + 1
        h10 = s ** 3 - 2 * s ** 2 + s
        h01 = -2 * s ** 3 + 3 * s ** 2
        h11 = s ** 3 - s ** 2
        hh = np.where(same, 0.0, h)[:, None]
        pos[valid] = (h00 * self.pos[a] + h10 * hh * self.vel[a] + h01 * self.pos[b]
                      + h11 * hh * self.vel[b])
        vel[valid] = (1 - s) * self.vel[a] + s * self.vel[b]
        dyaw = wrap_angle(self.yaw[b] - self.yaw[a])
        yaw[valid] = wrap_angle(self.yaw[a] + s[:, 0] * dyaw)
        gps[valid] = np.minimum(self.gps_level[a], self.gps_level[b])
        return valid, pos, vel, yaw, gps


def log_to_track(log: FlightLog, frame, clock_offset_s: float, ref_s: float,
                 min_gps_level: int, north: np.ndarray, east: np.ndarray) -> PoseTrack:
    """Flight log (drone clock, WGS84, NED) -> :class:`PoseTrack` of the rows with
    ``gps_level >= min_gps_level`` on the sensor clock (seconds since ``ref_s``)."""
    keep = log.gps_level >= min_gps_level
    lg = log.select(keep)
    t = (lg.t - ref_s) - clock_offset_s
    pos = frame.to_platform(lg.lat, lg.lon, lg.alt).reshape(-1, 3)
    vn, ve, vd = lg.vel_ned[:, 0], lg.vel_ned[:, 1], lg.vel_ned[:, 2]
    vxy = vn[:, None] * north + ve[:, None] * east
    vel = np.concatenate([vxy, -vd[:, None]], axis=1)
    yaw = heading_to_yaw(lg.heading_deg, north, east)
    return PoseTrack(t=t, pos=pos, vel=vel, yaw=yaw, gps_level=lg.gps_level.astype(int))


__all__ = ['grid_axes', 'heading_to_yaw', 'PoseTrack', 'log_to_track']
