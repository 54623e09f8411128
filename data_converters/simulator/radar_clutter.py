"""Returns of the scene and of the movers for the radar model: ground cells, building
walls, point scatterers, swaying vegetation, walking people / birds / vehicles, and the
range / angle sidelobes of strong returns.

Geometry: the ``Scene`` (``configs/simulator/_base_/scenes.py``); scattering strengths: the
``radar`` config's ``ground``, ``building``, ``vegetation``, ``mover_returns`` and
``sidelobes`` dicts (all (estimate): shared/reference/sensors.md names these returns but gives
no figures).

* Ground: constant-gamma cells, ``sigma0 = gamma + 10 log10(sin psi)`` (psi the grazing
  angle), area ``rho * d_rho * d_az`` on a polar grid around the radar out to ``R_max``.
* Building walls facing the radar: square patches, ``sigma0 + 20 log10(cos theta_inc)``.
* Vegetation: fixed scatterers in each scene's ``vegetation`` spheres; their radial
  velocity sways ``N(0, sway_sigma)`` per sweep (most fall in the zero-Doppler bin).
"""
from typing import List, Tuple

import numpy as np

from .movers import MoverState
from .scene import Scene

Static = Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # pos, rcs, label, sway


def _db(x):
    return 10.0 * np.log10(x)


def ground_cells(scene: Scene, origin: np.ndarray, heading: float, half_fov_az: float,
                 r_max: float, cfg: dict, rng: np.random.Generator):
    """(M, 3) ground cell centres and (M,) RCS dBsm. ``heading``: the boresight's azimuth in
    the platform frame (rad from +x); cells within ``+-half_fov_az`` of it."""
    height = origin[2] - scene.ground_z
    if not cfg.get('enable', True) or height <= 0:
        return np.zeros((0, 3)), np.zeros(0)
    step = float(cfg['range_step_m'])
    daz = np.radians(cfg['azimuth_step_deg'])
    rho = np.arange(cfg['min_range_m'], np.sqrt(max(r_max ** 2 - height ** 2, 0)), step)
    az = np.arange(-half_fov_az + daz / 2, half_fov_az, daz) + heading
    rr, aa = np.meshgrid(rho, az, indexing='ij')
    rr, aa = rr.ravel(), aa.ravel()
    pos = np.stack([origin[0] + rr * np.cos(aa), origin[1] + rr * np.sin(aa),
                    np.full_like(rr, scene.ground_z)], 1)
    gamma = scene.ground_gamma_db if scene.ground_gamma_db is not None else cfg['gamma_db']
    sin_psi = height / np.hypot(rr, height)
    rcs = gamma + _db(sin_psi) + _db(rr * step * daz) + cfg['texture_db'] * \
        rng.standard_normal(len(rr))
    return pos, rcs


def wall_patches(scene: Scene, origin: np.ndarray, r_max: float, cfg: dict):
    """(M, 3) centres of wall patches facing the radar within ``r_max`` and (M,) RCS."""
    if not cfg.get('enable', True):
        return np.zeros((0, 3)), np.zeros(0)
    a = float(cfg['patch_m'])
    out_p, out_rcs = [], []
    for q, n, b in scene.walls():
        if (origin - q) @ n <= 0:  # the wall faces away
            continue
        axis = 1 if abs(n[0]) > 0.5 else 0  # the wall's horizontal extent
        h = np.arange(b.lo[axis] + a / 2, b.hi[axis], a)
        z = np.arange(max(b.lo[2], scene.ground_z) + a / 2, b.hi[2], a)
        hh, zz = np.meshgrid(h, z, indexing='ij')
        p = np.repeat(q[None], hh.size, 0)
        p[:, axis] = hh.ravel()
        p[:, 2] = zz.ravel()
        p += n * cfg['offset_m']  # just outside the box (no self-occlusion)
        d = p - origin
        r = np.linalg.norm(d, axis=1)
        keep = r <= r_max
        cos_inc = np.abs(d[keep] @ n) / r[keep]
        out_p.append(p[keep])
        out_rcs.append(b.radar_sigma0_db(cfg['sigma0_db']) + _db(a * a)
                       + cfg['incidence_exp'] * _db(np.maximum(cos_inc, 1e-3)))
    if not out_p:
        return np.zeros((0, 3)), np.zeros(0)
    return np.concatenate(out_p), np.concatenate(out_rcs)


def vegetation_points(scene: Scene, cfg: dict, rng: np.random.Generator):
    """(M, 3) scatterers of the scene's vegetation spheres and (M,) RCS dBsm."""
    if not cfg.get('enable', True) or not scene.vegetation:
        return np.zeros((0, 3)), np.zeros(0)
    out_p, out_rcs = [], []
    for v in scene.vegetation:
        n = int(v['num_points'])
        d = rng.standard_normal((n, 3))
        d *= (v['radius_m'] * rng.random(n) ** (1 / 3) / np.linalg.norm(d, axis=1))[:, None]
        c = np.asarray(v['centre'], np.float64) + np.array([0.0, 0.0, scene.ground_z])
        out_p.append(c + d)
        out_rcs.append(np.full(n, float(v['rcs_dbsm'])))
    return np.concatenate(out_p), np.concatenate(out_rcs)


def mover_scatterers(movers: List[MoverState], cfg: dict, rng: np.random.Generator):
    """Scattering centres of the movers: (K, 3) positions, (K, 3) velocities (with the
    kind's micro-motion: limbs, wing beats), (K,) RCS dBsm and (K,) kind names."""
    P, V, S, K = [], [], [], []
    for m in movers or []:
        mc = cfg[m.kind]
        n = int(mc['points'])
        c, s = np.cos(m.yaw), np.sin(m.yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        offs = rng.uniform(-0.5, 0.5, (n, 3)) * np.asarray(m.size) @ rot.T
        P.append(np.asarray(m.position) + offs)
        V.append(np.asarray(m.velocity)[None] + mc['micro_sigma_mps']
                 * rng.standard_normal((n, 3)))
        S.append(m.rcs_dbsm - _db(n) + np.zeros(n))
        K.extend([m.kind] * n)
    if not P:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), []
    return np.concatenate(P), np.concatenate(V), np.concatenate(S), K


def sidelobes(r, az, el, v, snr, cfg: dict, threshold_db: float, dr: float,
              angle_res: np.ndarray):
    """Sidelobe candidates of strong returns: for each row whose sidelobe could reach the
    CFAR threshold (``snr + level >= threshold - margin``), two range sidelobes at
    ``+- range_offset_bins`` and two azimuth sidelobes at ``+- angle_offset_cells`` cells,
    with the parent's Doppler. Returns (r, az, el, v, snr, parent index) arrays."""
    empty = (np.zeros(0),) * 5 + (np.zeros(0, np.int64),)
    if not cfg.get('enable', True) or not len(r):
        return empty
    out = []
    for level, dr_, daz in ((cfg['range_level_db'], cfg['range_offset_bins'] * dr, 0.0),
                            (cfg['angle_level_db'], 0.0,
                             cfg['angle_offset_cells'] * angle_res[0])):
        idx = np.flatnonzero(snr + level >= threshold_db - cfg['margin_db'])
        for sign in (-1.0, 1.0):
            out.append((r[idx] + sign * dr_, az[idx] + sign * daz, el[idx], v[idx],
                        snr[idx] + level, idx))
    if not out:
        return empty
    return tuple(np.concatenate([o[k] for o in out]) for k in range(6))


__all__ = ['ground_cells', 'wall_patches', 'vegetation_points', 'mover_scatterers',
           'sidelobes']
