"""TI IWR6843AOP point-cloud model: one sweep of (x, y, z, v_r, snr_db, noise_db) rows.

The model follows the out-of-box demo's processing chain in closed form (figures:
shared/reference/sensors.md; numbers: the simulator config's ``radar`` dict):

* mean SNR from the radar equation, ``SNR = C + RCS_dBsm - 40 log10 R`` with ``C`` from the
  link budget (:func:`radar_constant_db`; 86.0 dB by default, which the converter inverts),
  less the two-way antenna gain pattern off boresight;
* candidates: the drone body, propeller micro-Doppler, specular multipath ghosts, the scene
  (ground cells, building walls, point scatterers, swaying vegetation; ``radar_clutter``),
  movers that are not drones (people, birds, vehicles) and sidelobes of strong returns;
* Swerling-1 detection: the cell power (noise-normalised) is exponential with mean
  ``1 + SNR``, detected above the CFAR threshold ``T`` -> ``Pd = exp(-T / (1 + SNR))``;
* measurement (``radar_measurement``): noise, range / Doppler FFT bins, the angle-FFT grid,
  angle noise floor, Doppler wrap modulo ``2 v_max``, the chirp's ``R_max``;
* static clutter removal drops the zero-Doppler bin (a hovering drone's body too); static
  returns leak into the neighbouring bins ``static_leak_db`` below their power;
* a near-range Tx-Rx leakage peak, Poisson false alarms, the 500-point cap (strongest kept).

Radar frame (TI): x lateral (right), y boresight, z up. ``v_r`` positive = moving away.
"""
import math
from typing import Dict, List, Optional, Tuple

import numpy as np

from ..drones import DroneSpec
from . import radar_clutter as rcl
from .movers import MoverState
from .radar_measurement import (Measurement, doppler_res_mps, gain_pattern_db, max_range_m,
                                num_range_bins, v_max_mps, wrap_doppler)
from .scene import Scene, ray_box_intersect
from .state import DroneState

SPEED_OF_LIGHT = 299_792_458.0
BOLTZMANN = 1.380649e-23

# append only: the ids are stored in sim_truth.npz (radar_label_counts)
LABELS = ('body', 'micro_doppler', 'ghost', 'clutter', 'false_alarm', 'leakage', 'ground',
          'building', 'vegetation', 'person', 'bird', 'vehicle', 'sidelobe')
LABEL_IDS: Dict[str, int] = {name: i for i, name in enumerate(LABELS)}
DRONE_LABELS = ('body', 'micro_doppler')
STATIC_LABELS = ('clutter', 'ground', 'building')
POINT_DIM = 6

_REQUIRED = ('tx_power_dbm', 'tx_gain_dbi', 'rx_gain_dbi', 'wavelength_m', 'noise_figure_db',
             'temperature_k', 'num_tx', 'num_rx', 'num_loops', 'num_adc_samples',
             'adc_rate_sps', 'chirp_period_s', 'system_loss_db', 'range_res_m',
             'if_bandwidth_fraction', 'min_range_m', 'angle_res_deg', 'angle_noise_factor',
             'angle_noise_floor_deg', 'angle_fft_size', 'range_interp_factor',
             'doppler_interp_factor', 'gain_pattern', 'fov_deg', 'max_points',
             'cfar_threshold_db', 'false_alarm_prob', 'static_clutter_removal',
             'clutter_removal_halfwidth_bins', 'static_leak_db', 'body_points_max',
             'body_cell_spread_db', 'micro_doppler', 'multipath', 'clutter', 'ground',
             'building', 'vegetation', 'mover_returns', 'sidelobes', 'leakage',
             'noise_floor_db', 'noise_floor_jitter_db', 'near_range_noise_db')


def _check(cfg: dict, source: str = 'config radar'):
    missing = [k for k in _REQUIRED if k not in cfg]
    if missing:
        raise KeyError(f'{source}: missing fields {missing}')
    max_range_m(cfg, source)


def db(x):
    return 10.0 * np.log10(x)


def radar_constant_db(cfg: dict) -> float:
    """The C of ``SNR_dB = C + RCS_dBsm - 40 log10(R / 1 m)`` from the link budget:
    Pt Gt Gr lambda^2 T_coh / ((4 pi)^3 k T0 NF L), with the coherent integration time
    ``T_coh = samples * loops * virtual channels / fs`` (noise bandwidth ``fs``)."""
    _check(cfg)
    t_coh = (cfg['num_adc_samples'] * cfg['num_loops'] * cfg['num_tx'] * cfg['num_rx']
             / cfg['adc_rate_sps'])
    return float(cfg['tx_power_dbm'] - 30.0 + cfg['tx_gain_dbi'] + cfg['rx_gain_dbi']
                 + 2 * db(cfg['wavelength_m']) - 3 * db(4 * math.pi)
                 - db(BOLTZMANN * cfg['temperature_k']) - cfg['noise_figure_db']
                 + db(t_coh) - cfg['system_loss_db'])


def mean_snr_db(cfg: dict, rcs_dbsm, range_m, c_db: Optional[float] = None):
    """Mean SNR (dB) of a target of ``rcs_dbsm`` at ``range_m`` (arrays broadcast), at
    boresight (the gain pattern is applied in the sweep)."""
    c = radar_constant_db(cfg) if c_db is None else c_db
    r = np.asarray(range_m, np.float64)
    return c + np.asarray(rcs_dbsm, np.float64) - 40.0 * np.log10(r)


def detection_prob(snr_db, threshold_db: float):
    """Swerling-1 single-pulse detection probability ``exp(-T / (1 + SNR))``."""
    return np.exp(-10 ** (threshold_db / 10) / (1 + 10 ** (np.asarray(snr_db) / 10)))


class RadarModel:
    """One radar on the tripod looking at one drone in one scene.

    ``cfg``: the simulator config's ``radar`` dict; ``radar2platform`` (4, 4); ``scene``;
    ``drone``: the drone model (RCS, sizes, rotor diameter). The scene's static returns
    (ground, walls, point scatterers, vegetation) are laid out once, from ``ground.seed``."""

    def __init__(self, cfg: dict, radar2platform: np.ndarray, scene: Scene, drone: DroneSpec):
        _check(cfg)
        self.cfg = cfg
        self.T = np.asarray(radar2platform, np.float64)
        self.R = self.T[:3, :3]
        self.origin = self.T[:3, 3]
        self.scene = scene
        self.drone = drone
        self.c_db = radar_constant_db(cfg)
        self.vmax = v_max_mps(cfg)
        self.dv = doppler_res_mps(cfg)
        self.r_max = max_range_m(cfg)
        self.measure = Measurement(cfg)
        self.threshold_lin = 10 ** (cfg['cfar_threshold_db'] / 10)
        self.half_fov = np.radians(np.asarray(cfg['fov_deg'], np.float64)) / 2
        self.angle_res = np.radians(np.asarray(cfg['angle_res_deg'], np.float64))
        self.num_cells = num_range_bins(cfg) * int(cfg['num_loops'])
        spread = cfg.get('body_rcs_spread_db')
        self.rcs_spread = drone.rcs_dbsm_std if spread is None else float(spread)
        md = cfg['micro_doppler']
        rpm = md['rotor_rpm'].get(drone.key, md['default_rpm'])
        self.tip_speed = math.pi * drone.rotor_diameter * rpm / 60.0
        self.md_radial = (drone.rotor_diameter / 2 if md.get('radial_spread_m') is None
                          else float(md['radial_spread_m']))
        # scattering centres resolvable along the body
        self.n_body = int(np.clip(math.ceil(drone.diagonal / cfg['range_res_m']), 1,
                                  cfg['body_points_max']))
        self.half_size = np.array([drone.length, drone.width, drone.height]) / 2
        self.walls = scene.walls() if cfg['multipath'].get('walls', True) else []
        self._layout_static()

    def _layout_static(self):
        """The scene's static returns: positions (M, 3), boresight mean SNR (M,), labels (M,)
        and sway sigma (M,) (vegetation only), visible ones only."""
        cfg = self.cfg
        rng = np.random.default_rng(cfg['ground']['seed'])
        boresight = self.R[:, 1]
        heading = math.atan2(boresight[1], boresight[0])
        parts = [rcl.ground_cells(self.scene, self.origin, heading, self.half_fov[0],
                                  self.r_max, cfg['ground'], rng) + ('ground', 0.0),
                 rcl.wall_patches(self.scene, self.origin, self.r_max, cfg['building'])
                 + ('building', 0.0),
                 rcl.vegetation_points(self.scene, cfg['vegetation'], rng)
                 + ('vegetation', cfg['vegetation']['sway_sigma_mps'])]
        if cfg['clutter'].get('enable', True):
            cp = np.asarray(self.scene.clutter_points, np.float64).reshape(-1, 4)
            parts.append((cp[:, :3], cp[:, 3], 'clutter', 0.0))
        pos = np.concatenate([q[0] for q in parts])
        rcs = np.concatenate([q[1] for q in parts])
        lab = np.concatenate([np.full(len(q[0]), LABEL_IDS[q[2]], np.int8) for q in parts])
        sway = np.concatenate([np.full(len(q[0]), q[3]) for q in parts])
        r = np.linalg.norm(pos - self.origin, axis=1)
        keep = (r > cfg['min_range_m']) & ~self._occluded(pos)
        self.static_pos, self.static_lab, self.static_sway = pos[keep], lab[keep], sway[keep]
        self.static_snr = mean_snr_db(cfg, rcs[keep], r[keep], self.c_db)

    # ------------------------------------------------------------------ candidates
    def _ghosts(self, pos: np.ndarray,
                vel: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Mirror images of the body centre: (G, 3) positions, (G, 3) velocities and (G,)
        amplitude reflection coefficients."""
        mp = self.cfg['multipath']
        out_p, out_v, out_rho = [], [], []
        o = self.origin
        if mp.get('ground', True) and pos[2] > self.scene.ground_z and o[2] > \
                self.scene.ground_z:
            g = pos.copy()
            g[2] = 2 * self.scene.ground_z - pos[2]
            gv = vel.copy()
            gv[2] = -vel[2]
            out_p.append(g)
            out_v.append(gv)
            out_rho.append(self.scene.ground_reflectivity)
        for q, n, b in self.walls:
            so = (o - q) @ n
            sp = (pos - q) @ n
            if so <= 0 or sp <= 0:  # radar and drone must both face the wall
                continue
            img = pos - 2 * sp * n
            s = so / (so + sp)  # where the radar -> image ray meets the plane
            x = o + s * (img - o)
            free = np.abs(n) < 0.5
            if np.all((x[free] >= b.lo[free]) & (x[free] <= b.hi[free])):
                out_p.append(img)
                out_v.append(vel - 2 * (vel @ n) * n)
                out_rho.append(b.reflectivity)
        if not out_p:
            return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)
        return np.stack(out_p), np.stack(out_v), np.asarray(out_rho)

    def _occluded(self, pts: np.ndarray) -> np.ndarray:
        """(N,) bool: the straight path radar -> point crosses a building."""
        hit = np.zeros(len(pts), bool)
        if not len(pts):
            return hit
        d = pts - self.origin
        for b in self.scene.buildings:
            hit |= ray_box_intersect(self.origin, d, b.lo, b.hi) < 1.0
        return hit

    def _radial(self, pts: np.ndarray, vel: np.ndarray) -> np.ndarray:
        d = pts - self.origin
        u = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
        return np.sum(u * vel, axis=1)

    # ------------------------------------------------------------------ sweep
    def sweep(self, state: DroneState, rng: np.random.Generator, return_labels: bool = False,
              movers: Optional[List[MoverState]] = None):
        """Simulate one sweep with the drone at ``state`` and the ``movers`` (their states at
        this sweep's time; None: none).

        Returns (N, 6) float32 rows (x, y, z, v_r, snr_db, noise_db) in the radar frame,
        N <= ``max_points``; with ``return_labels`` also (N,) int8 indices into ``LABELS``.
        """
        cfg = self.cfg
        pos = np.asarray(state.position, np.float64)
        vel = np.asarray(state.velocity, np.float64)
        rng_body = np.linalg.norm(pos - self.origin)
        rcs = self.drone.rcs_dbsm_mean + self.rcs_spread * rng.standard_normal()

        P, V, S, L, static = [], [], [], [], []  # position, v_r, mean snr, label, static?

        def add(p, v_r, snr, label, stat=False):
            P.append(p)
            V.append(v_r)
            S.append(snr)
            L.append(np.broadcast_to(np.asarray(label, np.int8), (len(p),)))
            static.append(np.broadcast_to(stat, (len(p),)))

        # body scattering centres: split the body RCS over the resolvable cells
        nb = self.n_body
        if nb == 1:
            offs = np.zeros((1, 3))
        else:
            offs = rng.uniform(-1, 1, (nb, 3)) * self.half_size
        body = pos + offs @ state.body_to_platform().T
        cell_rcs = (rcs - db(nb)
                    + cfg['body_cell_spread_db'] * rng.standard_normal(nb) * (nb > 1))
        vis = ~self._occluded(body)
        add(body[vis], self._radial(body[vis], np.broadcast_to(vel, body.shape)[vis]),
            mean_snr_db(cfg, cell_rcs[vis], np.linalg.norm(body[vis] - self.origin, axis=1),
                        self.c_db), LABEL_IDS['body'])

        # propeller micro-Doppler: blade returns at the drone's range, scattered velocities
        md = cfg['micro_doppler']
        if md.get('enable', True) and md['candidates'] > 0 and vis.any():
            k = int(md['candidates'])
            u = (pos - self.origin) / max(rng_body, 1e-9)
            radial = rng.uniform(-1, 1, k) * self.md_radial
            lateral = rng.uniform(-1, 1, (k, 3)) * self.md_radial
            lateral -= (lateral @ u)[:, None] * u
            mp = pos + radial[:, None] * u + lateral
            blade = self.tip_speed * rng.uniform(0, 1, k) * np.cos(rng.uniform(0, 2 * np.pi, k))
            add(mp, vel @ u + blade, mean_snr_db(cfg, np.full(k, rcs + md['rel_rcs_db']),
                                                 np.linalg.norm(mp - self.origin, axis=1),
                                                 self.c_db), LABEL_IDS['micro_doppler'])

        # multipath ghosts at the mirror images (longer range, lower SNR)
        gp, gv, rho = self._ghosts(pos, vel)
        if len(gp):
            g_rcs = rcs + 20 * np.log10(np.maximum(rho, 1e-6)) - cfg['multipath']['extra_loss_db']
            add(gp, self._radial(gp, gv),
                mean_snr_db(cfg, g_rcs, np.linalg.norm(gp - self.origin, axis=1), self.c_db),
                LABEL_IDS['ghost'])

        # the scene: static returns (zero Doppler) and swaying vegetation
        if len(self.static_pos):
            sway = self.static_sway * rng.standard_normal(len(self.static_sway))
            add(self.static_pos, sway, self.static_snr, self.static_lab, self.static_sway == 0)

        # movers that are not drones
        mp_, mv_, ms_, mk_ = rcl.mover_scatterers(movers, cfg['mover_returns'], rng)
        if len(mp_):
            seen = ~self._occluded(mp_)
            add(mp_[seen], self._radial(mp_[seen], mv_[seen]),
                mean_snr_db(cfg, ms_[seen], np.linalg.norm(mp_[seen] - self.origin, axis=1),
                            self.c_db), np.asarray([LABEL_IDS[k] for k in mk_], np.int8)[seen])

        pts = np.concatenate(P) if P else np.zeros((0, 3))
        v_true = np.concatenate(V) if V else np.zeros(0)
        snr_mean = np.concatenate(S) if S else np.zeros(0)
        labels = np.concatenate(L) if L else np.zeros(0, np.int8)
        stat = np.concatenate(static) if static else np.zeros(0, bool)

        # static clutter removal: static returns only leak into the neighbouring bins
        if cfg['static_clutter_removal'] and stat.any():
            snr_mean = snr_mean + cfg['static_leak_db'] * stat
            v_true = v_true + stat * self.dv * rng.choice((-1.0, 1.0), len(v_true))

        # into the radar frame: range / azimuth / elevation; the antenna pattern
        loc = (pts - self.origin) @ self.R
        r = np.linalg.norm(loc, axis=1)
        az = np.arctan2(loc[:, 0], loc[:, 1])
        el = np.arcsin(np.clip(loc[:, 2] / np.maximum(r, 1e-9), -1, 1))
        snr_mean = snr_mean + gain_pattern_db(cfg, az, el)

        # sidelobes of strong returns
        sl = rcl.sidelobes(r, az, el, v_true, snr_mean, cfg['sidelobes'],
                           cfg['cfar_threshold_db'], cfg['range_res_m'], self.angle_res)
        if len(sl[0]):
            r, az, el, v_true, snr_mean = (np.concatenate([a, b]) for a, b in
                                           zip((r, az, el, v_true, snr_mean), sl[:5]))
            labels = np.concatenate([labels, np.full(len(sl[0]), LABEL_IDS['sidelobe'],
                                                     np.int8)])

        # Swerling-1: cell power / noise ~ Exp(mean 1 + SNR), detected above T
        power = (1 + 10 ** (snr_mean / 10)) * rng.standard_exponential(len(r))
        keep = (power > self.threshold_lin) & self._in_view(r, az, el)
        r, az, el, v_true, power, labels = (a[keep] for a in (r, az, el, v_true, power, labels))

        # measurement: noise, FFT bins, angle grid, Doppler wrap; the zero-Doppler bin goes
        r, az, el, v_meas = self.measure(r, az, el, v_true, power, rng)
        keep = self._in_view(r, az, el)
        if cfg['static_clutter_removal']:
            keep &= np.abs(v_meas) >= cfg['clutter_removal_halfwidth_bins'] * self.dv
        r, az, el, v_meas, power, labels = (a[keep] for a in (r, az, el, v_meas, power, labels))

        # near-range leakage peak and false alarms: measured directly
        extra = [self._leakage(rng), self._false_alarms(rng)]
        r = np.concatenate([r] + [e[0] for e in extra])
        az = np.concatenate([az] + [e[1] for e in extra])
        el = np.concatenate([el] + [e[2] for e in extra])
        v_meas = np.concatenate([v_meas] + [e[3] for e in extra])
        power = np.concatenate([power] + [e[4] for e in extra])
        labels = np.concatenate([labels] + [e[5] for e in extra])

        # the demo's point cap keeps the strongest, reported in range order
        if len(r) > cfg['max_points']:
            top = np.argsort(-power, kind='stable')[:cfg['max_points']]
            cols = (r, az, el, v_meas, power, labels)
            r, az, el, v_meas, power, labels = (a[top] for a in cols)
        order = np.argsort(r, kind='stable')
        r, az, el, v_meas, power, labels = (a[order] for a in (r, az, el, v_meas, power, labels))

        noise_db = (cfg['noise_floor_db'] + cfg['noise_floor_jitter_db']
                    * rng.standard_normal(len(r))
                    + cfg['near_range_noise_db'] * (r < cfg['leakage']['range_m'][1]))
        out = np.empty((len(r), POINT_DIM), np.float32)
        ce = np.cos(el)
        out[:, 0] = r * ce * np.sin(az)
        out[:, 1] = r * ce * np.cos(az)
        out[:, 2] = r * np.sin(el)
        out[:, 3] = v_meas
        out[:, 4] = db(power)
        out[:, 5] = noise_db
        if return_labels:
            return out, labels.astype(np.int8)
        return out

    def _in_view(self, r, az, el) -> np.ndarray:
        cfg = self.cfg
        return ((r >= cfg['min_range_m']) & (r <= self.r_max)
                & (np.abs(az) <= self.half_fov[0]) & (np.abs(el) <= self.half_fov[1]))

    def _leakage(self, rng):
        lk = self.cfg['leakage']
        n = int(rng.random() < lk['prob'])
        r = rng.uniform(*lk['range_m'], n)
        snr = rng.uniform(*lk['snr_db'], n)
        zeros = np.zeros(n)
        if self.measure.quantised:
            r = self.measure.quantise(r, zeros, zeros, zeros)[0]
        return r, zeros.copy(), zeros.copy(), zeros, 10 ** (snr / 10), \
            np.full(n, LABEL_IDS['leakage'], np.int8)

    def _false_alarms(self, rng):
        """Poisson(Pfa x cells) noise peaks; a noise cell above T has power T + Exp(1)."""
        cfg = self.cfg
        n = rng.poisson(cfg['false_alarm_prob'] * self.num_cells)
        r = rng.uniform(cfg['min_range_m'], self.r_max, n)
        az = rng.uniform(-self.half_fov[0], self.half_fov[0], n)
        el = rng.uniform(-self.half_fov[1], self.half_fov[1], n)
        v = rng.uniform(-self.vmax, self.vmax, n)
        power = self.threshold_lin + rng.standard_exponential(n)
        if self.measure.quantised:
            r, az, el, v = self.measure.quantise(r, az, el, v)
            ok = (r >= cfg['min_range_m']) & (r <= self.r_max)
            r, az, el, v, power = (a[ok] for a in (r, az, el, v, power))
        return r, az, el, v, power, np.full(len(r), LABEL_IDS['false_alarm'], np.int8)


__all__ = ['LABELS', 'LABEL_IDS', 'DRONE_LABELS', 'STATIC_LABELS', 'RadarModel',
           'radar_constant_db', 'mean_snr_db', 'v_max_mps', 'doppler_res_mps', 'wrap_doppler',
           'max_range_m', 'detection_prob']
