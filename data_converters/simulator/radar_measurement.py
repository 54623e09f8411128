"""What the IWR6843AOP measures of a detected return: chirp limits, FFT-bin quantisation,
angle-FFT grid, SNR-dependent noise with a floor, the antenna gain pattern, Doppler wrap.

Figures: shared/reference/sensors.md; numbers: the simulator config's ``radar`` dict.

* Chirp: the slope follows from the range resolution, ``S = c / (2 dR) / (N_s / f_s)``,
  and the IF filter passes ``if_bandwidth_fraction`` of ``f_s``, so
  ``R_max = 0.8 f_s c / (2 S)`` (= 0.8 N_s dR, 36.9 m for 256 samples and 0.18 m).
* The out-of-box demo reports range as ``rangeIdx * dR`` and radial velocity as
  ``dopplerIdx * dv`` without interpolation (``*_interp_factor = 1``; a factor k > 1 models
  a sub-bin interpolation onto a ``step / k`` grid). Doppler wraps modulo ``2 v_max``.
* Angles: the azimuth / elevation FFTs give direction cosines ``u = cos(el) sin(az)`` and
  ``w = sin(el)`` on a ``2 / N_fft`` grid (the demo takes the peak bin); before the grid the
  angle carries noise ``sigma = max(floor, res / (1.6 sqrt(2 SNR)))``.
* Gain pattern: a Gaussian beam per axis, one-way loss ``3 (2 theta / BW_3dB)^2`` dB,
  doubled for the two-way path (Tx and Rx); 0 dB at boresight (the boresight gain is in
  the link budget).
"""
import math

import numpy as np

SPEED_OF_LIGHT = 299_792_458.0
# the half-power point of a Gaussian beam: loss_dB = 3 (theta / (BW / 2))^2 (definition)
HALF_POWER_DB = 3.0


def v_max_mps(cfg: dict) -> float:
    """Unambiguous radial velocity: ``lambda / (4 Tc N_tx)`` unless ``v_max_mps`` is set."""
    if cfg.get('v_max_mps') is not None:
        return float(cfg['v_max_mps'])
    return float(cfg['wavelength_m'] / (4 * cfg['chirp_period_s'] * cfg['num_tx']))


def doppler_res_mps(cfg: dict) -> float:
    """Velocity resolution ``2 v_max / N_doppler`` (one Doppler bin per loop)."""
    return 2 * v_max_mps(cfg) / cfg['num_loops']


def wrap_doppler(v, vmax: float):
    """Alias radial velocities into [-v_max, v_max)."""
    return np.mod(np.asarray(v, np.float64) + vmax, 2 * vmax) - vmax


def chirp_slope_hz_per_s(cfg: dict) -> float:
    """Frequency slope giving ``range_res_m`` over the sampled ramp (``N_s / f_s``)."""
    bandwidth = SPEED_OF_LIGHT / (2 * cfg['range_res_m'])
    return bandwidth / (cfg['num_adc_samples'] / cfg['adc_rate_sps'])


def chirp_max_range_m(cfg: dict) -> float:
    """``R_max = if_bandwidth_fraction * f_s * c / (2 S)`` (sensors.md)."""
    return float(cfg['if_bandwidth_fraction'] * cfg['adc_rate_sps'] * SPEED_OF_LIGHT
                 / (2 * chirp_slope_hz_per_s(cfg)))


def max_range_m(cfg: dict, source: str = 'config radar') -> float:
    """The range limit: ``R_max`` of the chirp; an explicit ``max_range_m`` may only lower
    it (a larger one raises ``ValueError``)."""
    r_chirp = chirp_max_range_m(cfg)
    want = cfg.get('max_range_m')
    if want is None:
        return r_chirp
    if want > r_chirp * (1 + 1e-9):
        raise ValueError(f'{source}: max_range_m={want} exceeds the chirp R_max={r_chirp:.2f} m '
                         f'(0.8 fs c / (2 slope)); drop it or lower it')
    return float(want)


def gain_pattern_db(cfg: dict, az, el):
    """Two-way antenna gain (dB, <= 0) relative to boresight at (az, el) radians (N,)."""
    gp = cfg['gain_pattern']
    az = np.asarray(az, np.float64)
    if not gp.get('enable', True):
        return np.zeros_like(az)
    bw = np.radians(np.asarray(gp['beamwidth_3db_deg'], np.float64))
    one_way = HALF_POWER_DB * ((2 * az / bw[0]) ** 2 + (2 * np.asarray(el) / bw[1]) ** 2)
    return -gp['num_ways'] * one_way


def quantise(x, step: float):
    """Round onto the grid ``k * step``."""
    return np.round(np.asarray(x, np.float64) / step) * step


class Measurement:
    """Noise and quantisation of detected returns (see the module docstring)."""

    def __init__(self, cfg: dict):
        self.cfg = cfg
        self.dr = float(cfg['range_res_m'])
        self.vmax = v_max_mps(cfg)
        self.dv = doppler_res_mps(cfg)
        self.angle_res = np.radians(np.asarray(cfg['angle_res_deg'], np.float64))
        self.angle_floor = np.radians(np.asarray(cfg['angle_noise_floor_deg'], np.float64))
        self.fft = np.asarray(cfg['angle_fft_size'], np.float64)
        self.ideal = not cfg.get('noise', True)
        self.quantised = bool(cfg.get('quantise', True)) and not self.ideal

    def angle_sigma(self, power_lin) -> np.ndarray:
        """(2, N) azimuth / elevation noise sigma (rad) at linear cell power (N,)."""
        root = np.sqrt(2 * np.asarray(power_lin, np.float64))
        sig = self.angle_res[:, None] / (self.cfg['angle_noise_factor'] * root)
        return np.maximum(sig, self.angle_floor[:, None])

    def doppler_bin(self, v) -> np.ndarray:
        """(N,) signed Doppler bin index of measured velocities."""
        return np.round(np.asarray(v, np.float64) / self.dv).astype(np.int64)

    def __call__(self, r, az, el, v, power, rng: np.random.Generator):
        """Measured (r, az, el, v) (N,) each from the true values and cell power (N,).
        With ``noise=False`` the values pass unchanged (except the Doppler wrap)."""
        n = len(r)
        if not self.ideal and n:
            root = np.sqrt(2 * power)
            r = r + self.dr / root * rng.standard_normal(n)
            sig = self.angle_sigma(power)
            az = az + sig[0] * rng.standard_normal(n)
            el = el + sig[1] * rng.standard_normal(n)
            v = v + self.dv / root * rng.standard_normal(n)
        if self.quantised and n:
            r, az, el, v = self.quantise(r, az, el, v)
        return r, az, el, wrap_doppler(v, self.vmax)

    def quantise(self, r, az, el, v):
        """Range / Doppler onto their (interpolated) bins, angles onto the FFT grid."""
        cfg = self.cfg
        r = np.maximum(quantise(r, self.dr / cfg['range_interp_factor']), 0.0)
        v = wrap_doppler(quantise(wrap_doppler(v, self.vmax),
                                  self.dv / cfg['doppler_interp_factor']), self.vmax)
        u = np.clip(quantise(np.cos(el) * np.sin(az), 2 / self.fft[0]), -1, 1)
        w = np.clip(quantise(np.sin(el), 2 / self.fft[1]), -1, 1)
        el = np.arcsin(w)
        az = np.arcsin(np.clip(u / np.maximum(np.cos(el), 1e-9), -1, 1))
        return r, az, el, v


def num_range_bins(cfg: dict) -> int:
    return int(math.floor(max_range_m(cfg) / cfg['range_res_m']))


__all__ = ['SPEED_OF_LIGHT', 'Measurement', 'v_max_mps', 'doppler_res_mps', 'wrap_doppler',
           'chirp_slope_hz_per_s', 'chirp_max_range_m', 'max_range_m', 'gain_pattern_db',
           'quantise', 'num_range_bins']
