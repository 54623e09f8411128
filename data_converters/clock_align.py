"""Estimate the drone log's clock offset from the recording itself (radar against RTK).

Convention (meta.json, ``RecordingMeta``): log clock = sensor clock + ``clock_offset_s``, so
at sensor time ``t`` the drone is where the log says at log time ``t + offset``.

Signal: the drone's range from the radar. The RTK range ``r(t) = ||p_drone(t) - p_radar||``
comes from the log converted to the platform frame by the converter's own geo code
(:func:`~srcf_uav_converters.pose_track.log_to_track` with offset 0); the measured range
from the radar points near the drone. Steps (numbers: the converter config's
``clock_align`` dict):

1. **Checks on the RTK track alone**: a log row overlapping the radar span
   (``no_log_overlap``), range spread ``>= min_range_std_m`` (else ``hovering``), at least
   ``min_motion_s`` seconds with ``|dr/dt| >= min_range_rate_mps`` (``too_little_motion``;
   motion across the line of sight carries no range information); radar points at all
   (``no_radar_returns``).
2. **Coarse correlation over the search window** (no association needed): for every
   candidate offset ``tau`` on a ``coarse_step_s`` grid in ``[-search_s, search_s]`` the RTK
   track shifted by ``tau`` predicts the drone in each sweep; a sweep scores the best
   Gaussian range agreement ``exp(-(rho - r)^2 / (2 range_sigma_m^2))`` among its points
   inside a generous position gate (``gate_m`` or ``gate_angle_deg`` times the range). The
   mean over sweeps is the correlation of the radar's range-time image with the shifted
   RTK range curve; its peak is the coarse offset. Peak sharpness: the best score farther
   than ``peak_exclusion_s`` from the peak over the peak (``peak_ratio``; above
   ``max_peak_ratio`` -> ``ambiguous_peak``); a peak on the window's edge ->
   ``at_search_edge``; no point near the track -> ``no_returns_near_track``.
3. **Association and refinement**: points within ``assoc_range_gate_m`` of the predicted
   range (and the gate) give one measured range per sweep (median) and one radial
   velocity (median ``v_r``); fewer than ``min_associated_s`` seconds of associated sweeps
   -> ``too_few_associated``. The measured range series is compared with the RTK range
   shifted by ``tau`` on a ``fine_step_s`` grid within ``refine_halfwidth_s`` of the coarse
   offset: both are detrended by a common constant (a radar range bias, limited to
   ``max_range_bias_m``: the scattering centre is not the body centre) and the Huber cost
   (``huber_m``) of the difference is minimised, the minimum refined by a parabola through
   its neighbours (sub-frame resolution). Association and refinement repeat
   ``refine_iterations`` times.
4. **Doppler cross-check**: the associated ``v_r`` against ``dr/dt`` of the RTK track at
   the estimate (the log's velocity projected on the line of sight), wrapped to the
   radar's unambiguous interval ``[-doppler_v_max_mps, doppler_v_max_mps)`` when that is
   set (every sweep is then checked), else only sweeps with
   ``|dr/dt| <= doppler_check_max_mps`` (faster ones may alias); the fraction agreeing
   within ``doppler_tol_mps`` below ``min_doppler_agreement`` -> ``doppler_mismatch``.
   Fewer than ``min_doppler_checked`` checked sweeps: the offset is not cross-checked.
   With ``require_doppler_check`` that is the refusal ``doppler_unchecked``; otherwise the
   result stays ``ok`` with the warning ``doppler_unchecked`` (``ClockAlignResult.warnings``;
   the converter reports and counts it) and its confidence times
   ``doppler_unchecked_confidence_factor``.

The result (:class:`ClockAlignResult`) carries the status, a reason, the offset, a
standard error ``offset_std_s`` (range residual over the root sum of squared range rates)
and a confidence in [0, 1]: ``(1 - peak_ratio) * doppler_agreement`` (Doppler checked) or
``(1 - peak_ratio) * doppler_unchecked_confidence_factor`` (not checked).
"""
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np

from .key_frames import NS, reference_ns
from .pose_track import grid_axes, log_to_track

STATUS_OK = 'ok'
REFUSALS = ('no_radar_returns', 'no_log_overlap', 'hovering', 'too_little_motion',
            'no_returns_near_track', 'at_search_edge', 'ambiguous_peak', 'too_few_associated',
            'doppler_mismatch', 'doppler_unchecked')
# warnings of an ``ok`` result (ClockAlignResult.warnings start with one of these)
WARNINGS = ('doppler_unchecked',)
CONFIG_KEYS = ('enabled', 'search_s', 'coarse_step_s', 'fine_step_s', 'refine_halfwidth_s',
               'refine_iterations', 'range_sigma_m', 'gate_m', 'gate_angle_deg',
               'assoc_range_gate_m', 'min_point_range_m', 'max_range_bias_m', 'huber_m',
               'min_overlap', 'min_range_std_m', 'min_range_rate_mps', 'min_motion_s',
               'min_associated_s', 'peak_exclusion_s', 'max_peak_ratio', 'doppler_v_max_mps',
               'doppler_check_max_mps', 'doppler_tol_mps', 'min_doppler_agreement',
               'min_doppler_checked', 'require_doppler_check',
               'doppler_unchecked_confidence_factor', 'max_chunk_elements')
MAD_TO_SIGMA = 1.4826          # Gaussian sigma per median absolute deviation (a constant)
KERNEL_SUPPORT_SIGMAS = 3.0    # the range kernel is negligible (< 1.2 %) beyond this


@dataclass
class ClockAlignResult:
    """``status`` is ``'ok'`` or one of ``REFUSALS``; ``reason`` says why in words.
    ``offset_s`` (log clock - sensor clock) is None unless ``ok``; ``metrics`` holds the
    evidence (sweeps, points, motion, peak, residual, Doppler); ``warnings`` (of an ``ok``
    result) each start with one of ``WARNINGS`` and a colon."""
    status: str
    reason: str
    offset_s: Optional[float] = None
    offset_std_s: Optional[float] = None
    confidence: float = 0.0
    metrics: Dict = field(default_factory=dict)
    warnings: List[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.status == STATUS_OK

    def as_dict(self) -> dict:
        return _jsonable(asdict(self))


def _jsonable(o):
    if isinstance(o, dict):
        return {k: _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.generic):
        o = o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def check_config(cfg: dict, source: str = 'config clock_align'):
    missing = [k for k in CONFIG_KEYS if k not in cfg]
    if missing:
        raise KeyError(f'{source}: missing fields {missing}')
    for k in ('search_s', 'coarse_step_s', 'fine_step_s', 'refine_halfwidth_s',
              'range_sigma_m', 'huber_m', 'min_doppler_checked'):
        if not cfg[k] > 0:
            raise ValueError(f'{source}: field {k}: must be positive, got {cfg[k]}')
    f = cfg['doppler_unchecked_confidence_factor']
    if not 0.0 <= f <= 1.0:
        raise ValueError(f'{source}: field doppler_unchecked_confidence_factor: must be in '
                         f'[0, 1], got {f}')


def _huber(x, delta):
    a = np.abs(x)
    return np.where(a <= delta, 0.5 * x * x, delta * (a - 0.5 * delta))


def _range_and_rate(pos, vel, origin):
    """Range (K,) and range rate (K,) of positions (K, 3) moving at (K, 3) from
    ``origin`` (3,)."""
    d = pos - origin
    r = np.linalg.norm(d, axis=-1)
    rdot = np.einsum('...i,...i->...', d, vel) / np.maximum(r, np.finfo(float).tiny)
    return r, rdot


class _Points:
    """Flattened radar points of the sweeps: ``sid`` (P,) sweep index (sorted), ``xyz``
    (P, 3) platform frame, ``rho`` (P,) range from the radar, ``vr`` (P,) m/s."""

    def __init__(self, sweeps: Sequence[np.ndarray], origin: np.ndarray, min_range: float):
        sid, rows = [], []
        for k, pts in enumerate(sweeps):
            pts = np.asarray(pts, np.float64)
            if pts.size:
                pts = pts.reshape(-1, pts.shape[-1])
                rows.append(pts[:, :4])
                sid.append(np.full(len(pts), k))
        self.total = int(sum(len(r) for r in rows))
        allp = np.concatenate(rows, 0) if rows else np.zeros((0, 4))
        sid = np.concatenate(sid) if sid else np.zeros(0, int)
        rho = np.linalg.norm(allp[:, :3] - origin, axis=1)
        keep = rho >= min_range
        self.near_dropped = int((~keep).sum())
        self.set(sid[keep], allp[keep, :3], rho[keep], allp[keep, 3])

    def set(self, sid, xyz, rho, vr):
        self.sid, self.xyz, self.rho, self.vr = sid, xyz, rho, vr

    def subset(self, m):
        self.set(self.sid[m], self.xyz[m], self.rho[m], self.vr[m])

    def __len__(self):
        return len(self.sid)


def _gate(r_pred, cfg):
    return np.maximum(cfg['gate_m'], r_pred * math.tan(math.radians(cfg['gate_angle_deg'])))


def estimate_clock_offset(sweep_t: np.ndarray, sweeps: Sequence[np.ndarray],
                          radar_xyz: np.ndarray, track, cfg: dict, max_gap_s: float,
                          eps_s: float = 0.0) -> ClockAlignResult:
    """Estimate ``clock_offset_s`` (log clock - sensor clock).

    Args:
        sweep_t: (K,) sensor-clock seconds of the radar sweeps (the track's reference).
        sweeps: K arrays (N_k, >= 4) of platform-frame ``x, y, z, v_r`` rows.
        radar_xyz: (3,) the radar's origin in the platform frame.
        track: :class:`~srcf_uav_converters.pose_track.PoseTrack` of the log with offset 0
            (times = log clock on the same reference).
        cfg: the ``clock_align`` dict (``CONFIG_KEYS``).
        max_gap_s, eps_s: the converter's ``max_log_gap_s`` / ``pose_time_eps_s``
            (a predicted position needs log rows within ``max_gap_s`` on both sides).
    """
    check_config(cfg)
    sweep_t = np.asarray(sweep_t, np.float64)
    origin = np.asarray(radar_xyz, np.float64).reshape(3)
    K = len(sweep_t)
    pts = _Points(sweeps, origin, cfg['min_point_range_m'])
    m = dict(n_sweeps=K, n_points=pts.total, n_points_too_near=pts.near_dropped,
             search_s=float(cfg['search_s']))

    def refuse(status, reason):
        return ClockAlignResult(status, reason, metrics=m)

    if K == 0 or len(pts) == 0:
        return refuse('no_radar_returns', f'{K} radar sweep(s) with {pts.total} point(s) '
                                          f'({pts.near_dropped} nearer than '
                                          f'{cfg["min_point_range_m"]} m): nothing to align')
    period = float(np.median(np.diff(sweep_t))) if K > 1 else float('nan')
    m['radar_period_s'] = period

    # ---------------------------------------------------------------- 1. RTK-only checks
    in_span = (track.t >= sweep_t[0]) & (track.t <= sweep_t[-1])
    if in_span.sum() < 2:
        return refuse('no_log_overlap', f'{int(in_span.sum())} valid log row(s) in the radar '
                                        f'span [{sweep_t[0]:.2f}, {sweep_t[-1]:.2f}] s')
    r_rows, rdot_rows = _range_and_rate(track.pos[in_span], track.vel[in_span], origin)
    dt_rows = np.minimum(np.diff(track.t[in_span], append=track.t[in_span][-1]), max_gap_s)
    m['range_std_m'] = float(np.std(r_rows))
    m['motion_s'] = float(dt_rows[np.abs(rdot_rows) >= cfg['min_range_rate_mps']].sum())
    if m['range_std_m'] < cfg['min_range_std_m']:
        return refuse('hovering', f'RTK range spread {m["range_std_m"]:.3f} m < '
                                  f'{cfg["min_range_std_m"]} m over the recording: the drone '
                                  f'hovers (or circles the radar), nothing to correlate')
    if m['motion_s'] < cfg['min_motion_s']:
        return refuse('too_little_motion', f'{m["motion_s"]:.1f} s with |range rate| >= '
                                           f'{cfg["min_range_rate_mps"]} m/s < '
                                           f'{cfg["min_motion_s"]} s')

    # ---------------------------------------------------------------- 2. coarse search
    step = float(cfg['coarse_step_s'])
    n_half = int(round(cfg['search_s'] / step))
    taus = np.arange(-n_half, n_half + 1) * step
    valid, pos, _, _, _ = track.interpolate((sweep_t[None] + taus[:, None]).ravel(),
                                            max_gap_s, eps_s)
    valid = valid.reshape(len(taus), K)
    pos = pos.reshape(len(taus), K, 3)
    r_pred = np.linalg.norm(pos - origin, axis=-1)           # (T, K), NaN where invalid
    # tau-independent pre-gate: keep points inside the sweep's predicted range band
    with np.errstate(invalid='ignore'):
        lo = np.nanmin(np.where(valid, r_pred, np.inf), axis=0)
        hi = np.nanmax(np.where(valid, r_pred, -np.inf), axis=0)
    pad = max(cfg['assoc_range_gate_m'], KERNEL_SUPPORT_SIGMAS * cfg['range_sigma_m'])
    pts.subset((pts.rho >= lo[pts.sid] - pad) & (pts.rho <= hi[pts.sid] + pad))
    m['n_points_in_band'] = len(pts)
    if len(pts) == 0:
        return refuse('no_returns_near_track', f'none of the {m["n_points"]} radar points '
                                               f'lies within the RTK range band of its sweep')
    starts = np.flatnonzero(np.r_[True, np.diff(pts.sid) != 0])
    swp = pts.sid[starts]
    score_k = np.zeros((len(taus), K))
    chunk = max(1, int(cfg['max_chunk_elements'] // max(len(pts), 1)))
    inv2s2 = 0.5 / cfg['range_sigma_m'] ** 2
    for a in range(0, len(taus), chunk):
        b = min(a + chunk, len(taus))
        rp = r_pred[a:b][:, pts.sid]                          # (c, P)
        dpos = np.linalg.norm(pts.xyz[None] - pos[a:b][:, pts.sid], axis=-1)
        with np.errstate(invalid='ignore'):
            k = np.exp(-inv2s2 * (pts.rho[None] - rp) ** 2) * (dpos <= _gate(rp, cfg))
        k = np.nan_to_num(k)
        score_k[a:b, swp] = np.maximum.reduceat(k, starts, axis=1)
    n_valid = valid.sum(1)
    ok_tau = n_valid >= cfg['min_overlap'] * K
    if not ok_tau.any():
        return refuse('no_log_overlap', f'no candidate offset in +-{cfg["search_s"]} s has '
                                        f'log rows for {cfg["min_overlap"]:.0%} of the sweeps')
    score = np.where(ok_tau, (score_k * valid).sum(1) / np.maximum(n_valid, 1), -np.inf)
    i_best = int(np.argmax(score))
    tau_c = float(taus[i_best])
    peak = float(score[i_best])
    far = ok_tau & (np.abs(taus - tau_c) > cfg['peak_exclusion_s'])
    second = float(score[far].max()) if far.any() else 0.0
    m.update(coarse_offset_s=tau_c, peak_score=peak,
             peak_ratio=second / peak if peak > 0 else 1.0)
    if peak <= 0:
        return refuse('no_returns_near_track', 'no radar point near the RTK track at any '
                                               'candidate offset')
    if i_best in (0, len(taus) - 1) or not ok_tau[i_best - 1] or not ok_tau[
            min(i_best + 1, len(taus) - 1)]:
        return refuse('at_search_edge', f'best coarse offset {tau_c:+.3f} s is on the edge '
                                        f'of the search window (+-{cfg["search_s"]} s or the '
                                        f'log overlap): the offset is probably outside')
    if m['peak_ratio'] > cfg['max_peak_ratio']:
        return refuse('ambiguous_peak', f'second-best offset scores {m["peak_ratio"]:.2f} of '
                                        f'the best ({tau_c:+.3f} s) > {cfg["max_peak_ratio"]}')

    # ---------------------------------------------------------------- 3. associate, refine
    tau = tau_c
    rate = 1.0 / period if period > 0 else float('nan')
    for _ in range(max(1, int(cfg['refine_iterations']))):
        assoc = _associate(pts, track, sweep_t, tau, origin, cfg, max_gap_s, eps_s)
        if assoc is None:
            break
        idx, r_meas, v_meas = assoc
        m['n_associated'] = int(len(idx))
        if len(idx) < cfg['min_associated_s'] * rate:
            return refuse('too_few_associated', f'{len(idx)} sweep(s) with a radar point '
                                                f'near the drone ({len(idx) / rate:.1f} s) < '
                                                f'{cfg["min_associated_s"]} s')
        tau, refine = _refine(track, sweep_t[idx], r_meas, tau, origin, cfg, max_gap_s, eps_s)
        if tau is None:
            return refuse('too_few_associated', refine)
    if assoc is None:
        return refuse('too_few_associated', 'no sweep has a radar point within '
                                            f'{cfg["assoc_range_gate_m"]} m of the predicted '
                                            'range')
    m.update(refine)

    # ---------------------------------------------------------------- 4. Doppler
    idx, r_meas, v_meas = assoc
    v, p, vel, _, _ = track.interpolate(sweep_t[idx] + tau, max_gap_s, eps_s)
    _, rdot = _range_and_rate(p[v], vel[v], origin)
    d = v_meas[v] - rdot
    vmax = cfg['doppler_v_max_mps']
    if vmax:
        d = (d + vmax) % (2 * vmax) - vmax       # to the unambiguous [-vmax, vmax)
        checked = np.ones(len(d), bool)
    else:
        checked = np.abs(rdot) <= cfg['doppler_check_max_mps']
    m['doppler_checked'] = int(checked.sum())
    m['doppler_wrapped'] = bool(vmax)
    offset_std = m.pop('offset_std_s')
    warnings = []
    if m['doppler_checked'] >= cfg['min_doppler_checked']:
        dc = d[checked]
        agree = float(np.mean(np.abs(dc) <= cfg['doppler_tol_mps']))
        m['doppler_agreement'] = agree
        m['doppler_mad_mps'] = float(MAD_TO_SIGMA * np.median(np.abs(dc)))
        confidence = (1.0 - m['peak_ratio']) * agree
        if agree < cfg['min_doppler_agreement']:
            res = refuse('doppler_mismatch', f'only {agree:.0%} of {m["doppler_checked"]} '
                                             f'checked sweeps have v_r within '
                                             f'{cfg["doppler_tol_mps"]} m/s of the RTK range '
                                             f'rate at offset {tau:+.4f} s')
            res.metrics['rejected_offset_s'] = float(tau)
            return res
    else:
        m['doppler_agreement'] = float('nan')
        m['doppler_mad_mps'] = float('nan')
        why = (f'{m["doppler_checked"]} of {len(d)} associated sweeps checkable (need '
               f'{cfg["min_doppler_checked"]}): ' + (
                   'doppler_v_max_mps is unknown and the others have |range rate| > '
                   f'doppler_check_max_mps = {cfg["doppler_check_max_mps"]} m/s'
                   if not vmax else 'too few associated sweeps with a log pose'))
        if cfg['require_doppler_check']:
            res = refuse('doppler_unchecked', f'the offset {tau:+.4f} s cannot be '
                                              f'cross-checked with Doppler: {why} '
                                              f'(require_doppler_check)')
            res.metrics['rejected_offset_s'] = float(tau)
            return res
        factor = float(cfg['doppler_unchecked_confidence_factor'])
        confidence = (1.0 - m['peak_ratio']) * factor
        warnings.append(f'doppler_unchecked: offset not cross-checked with Doppler: {why}; '
                        f'confidence x {factor}')
    return ClockAlignResult(STATUS_OK, f'offset {tau:+.4f} s from {m["n_associated"]} '
                                       f'associated sweeps', float(tau), float(offset_std),
                            float(confidence), m, warnings)


def _associate(pts: _Points, track, sweep_t, tau, origin, cfg, max_gap_s, eps_s):
    """Per sweep with points within ``assoc_range_gate_m`` of the predicted range (and
    the position gate) at offset ``tau``: sweep indices (A,), median range (A,), median
    ``v_r`` (A,); None when no sweep has one."""
    valid, pos, _, _, _ = track.interpolate(sweep_t + tau, max_gap_s, eps_s)
    r_pred = np.linalg.norm(pos - origin, axis=1)
    ok = valid[pts.sid]
    with np.errstate(invalid='ignore'):
        dpos = np.linalg.norm(pts.xyz - pos[pts.sid], axis=1)
        near = ok & (np.abs(pts.rho - r_pred[pts.sid]) <= cfg['assoc_range_gate_m']) & (
            dpos <= _gate(r_pred[pts.sid], cfg))
    if not near.any():
        return None
    sid, rho, vr = pts.sid[near], pts.rho[near], pts.vr[near]
    idx, start = np.unique(sid, return_index=True)
    bounds = np.r_[start, len(sid)]
    r_meas = np.array([np.median(rho[a:b]) for a, b in zip(bounds[:-1], bounds[1:])])
    v_meas = np.array([np.median(vr[a:b]) for a, b in zip(bounds[:-1], bounds[1:])])
    return idx, r_meas, v_meas


def _refine(track, t, r_meas, tau_c, origin, cfg, max_gap_s, eps_s):
    """Minimise the Huber cost of the bias-detrended range difference over offsets within
    ``refine_halfwidth_s`` of ``tau_c``; parabolic sub-step refinement. Returns
    ``(tau, metrics)`` or ``(None, reason)``."""
    fs = float(cfg['fine_step_s'])
    n = int(round(cfg['refine_halfwidth_s'] / fs))
    taus = tau_c + np.arange(-n, n + 1) * fs
    valid, pos, _, _, _ = track.interpolate((t[None] + taus[:, None]).ravel(), max_gap_s, eps_s)
    valid = valid.reshape(len(taus), len(t)).all(0)
    if valid.sum() < 3:
        return None, f'{int(valid.sum())} associated sweep(s) have log rows at every offset ' \
                     f'within +-{cfg["refine_halfwidth_s"]} s'
    r_pred = np.linalg.norm(pos.reshape(len(taus), len(t), 3)[:, valid] - origin, axis=-1)
    e = r_meas[valid][None] - r_pred                                   # (T, A)
    bias = np.clip(np.median(e, axis=1), -cfg['max_range_bias_m'], cfg['max_range_bias_m'])
    cost = _huber(e - bias[:, None], cfg['huber_m']).mean(1)
    i = int(np.argmin(cost))
    tau = float(taus[i])
    if 0 < i < len(taus) - 1:
        c0, c1, c2 = cost[i - 1], cost[i], cost[i + 1]
        den = c0 - 2 * c1 + c2
        if den > 0:
            tau += 0.5 * fs * (c0 - c2) / den
    # residual and standard error at the estimate
    v, p, vel, _, _ = track.interpolate(t[valid] + tau, max_gap_s, eps_s)
    r, rdot = _range_and_rate(p[v], vel[v], origin)
    res = r_meas[valid][v] - r
    b = float(np.clip(np.median(res), -cfg['max_range_bias_m'], cfg['max_range_bias_m']))
    res = res - b
    sigma = float(MAD_TO_SIGMA * np.median(np.abs(res - np.median(res))))
    info = np.sqrt(np.sum(rdot ** 2))
    x, y = r_meas[valid][v] - r_meas[valid][v].mean(), r - r.mean()
    ncc = float(np.dot(x, y) / max(np.linalg.norm(x) * np.linalg.norm(y), np.finfo(float).tiny))
    return tau, dict(n_refined=int(v.sum()), range_bias_m=b, residual_m=sigma,
                     ncc=ncc, offset_std_s=sigma / info if info > 0 else float('inf'),
                     at_refine_edge=bool(i in (0, len(taus) - 1)))


# ============================================================================ recordings
def align_recording(rec, log, frame, conv_cfg, north: np.ndarray, east: np.ndarray,
                    ref_ns: int, radar_stamps: Optional[np.ndarray] = None
                    ) -> ClockAlignResult:
    """Estimate one recording's offset. ``rec`` a :class:`Recording`, ``log`` its
    :class:`FlightLog`, ``frame`` its :class:`PlatformFrame`; ``conv_cfg`` the converter
    config (``clock_align``, ``min_gps_level``, ``max_log_gap_s``, ``pose_time_eps_s``);
    ``north``/``east`` (2,) the grid axes of true north / east; ``ref_ns`` the recording's
    reference second (ns). Sweep times are the stamps less ``sensor_latency_s.radar``
    (capture times), so the offset is that of the capture clock. Unreadable sweeps are
    skipped and counted (``metrics['unreadable_sweeps']``, first error in
    ``metrics['unreadable_example']``)."""
    from srcf_uav.recording import RecordingError, read_radar_file, transform_points
    ca = dict(conv_cfg['clock_align'])
    stamps = rec.radar_stamps() if radar_stamps is None else radar_stamps
    r2p = np.asarray(rec.calib.radar2platform, np.float64)
    # capture time = stamp - the radar driver's latency (converter config sensor_latency_s)
    lat_ns = int(round(float(dict(conv_cfg.get('sensor_latency_s') or {}).get('radar', 0.0))
                       * NS))
    sweeps: List[np.ndarray] = []
    t: List[float] = []
    bad, example = 0, None
    for s in stamps:
        try:
            p = read_radar_file(rec.radar_path(int(s)))
        except RecordingError as e:
            bad += 1
            example = example or str(e)
            continue
        q = np.empty((len(p), 4))
        q[:, :3] = transform_points(r2p, p[:, :3])
        q[:, 3] = p[:, 3]
        sweeps.append(q)
        t.append((int(s) - lat_ns - ref_ns) / NS)
    track = log_to_track(log, frame, 0.0, ref_ns / NS, conv_cfg['min_gps_level'], north, east)
    res = estimate_clock_offset(np.asarray(t), sweeps, r2p[:3, 3], track, ca,
                                conv_cfg['max_log_gap_s'], conv_cfg['pose_time_eps_s'])
    res.metrics['unreadable_sweeps'] = bad
    if example:
        res.metrics['unreadable_example'] = example
    return res


def estimate_recording_offset(path, conv_cfg=None) -> ClockAlignResult:
    """Read the recording at ``path`` and estimate its offset with the converter config
    (default: ``configs/converters/uav_default.py``), ignoring meta.json's value."""
    from srcf_uav.recording import Recording

    from .converter_config import load_config
    from .dji_log_reader import read_flight_log
    from .geo import PlatformFrame
    cfg = conv_cfg if conv_cfg is not None else load_config()
    rec = Recording(Path(path))
    log = read_flight_log(rec.flight_log_path)
    c = rec.calib
    frame = PlatformFrame(c.origin_lat, c.origin_lon, c.origin_alt)
    north, east = grid_axes(frame, cfg)
    stamps = rec.radar_stamps()
    ref_ns = reference_ns(rec.camera_stamps(), stamps)
    return align_recording(rec, log, frame, cfg, north, east, ref_ns, stamps)


__all__ = ['STATUS_OK', 'REFUSALS', 'WARNINGS', 'CONFIG_KEYS', 'ClockAlignResult', 'check_config',
           'estimate_clock_offset', 'align_recording', 'estimate_recording_offset']
