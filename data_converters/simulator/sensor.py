"""Sensor of the simulated colour camera: linear signal -> the 8-bit sRGB image.

Saturation, then the "unprocessing" heteroscedastic noise model (Brooks et al. 2019) in
linear space, scaled by the analog gain, ADC quantisation, and the sRGB tone curve by LUT:
the output is ready for JPEG encoding.

Numbers: the ``noise`` dict of the ``camera`` dict of ``configs/simulator/_base_/camera.py``.
Signal units: 1 = sensor saturation.
"""
import math

import numpy as np

from .colour import linear_to_srgb


class Sensor:
    """The image sensor of one recording.

    ``noise`` the config's ``noise`` dict; ``gain`` the analog gain of the exposure;
    ``rng_bank`` draws the fixed bank of normals (``normal_bank_extra`` > 0) once, when the
    first frame needs it.
    """

    def __init__(self, noise: dict, gain: float, rng_bank: np.random.Generator):
        self.noise, self.gain = noise, gain
        self._rng_bank = rng_bank  # noise bank: fixed per model
        self._bank = None
        bits = noise['adc_bits']
        self._qmax = (1 << bits) - 1
        self._lut = np.round(linear_to_srgb(np.arange(self._qmax + 1) / self._qmax)
                             * 255).astype(np.uint8)

    def capture(self, lin: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Linear signal (H, W, 3) float32 (modified in place) -> sRGB uint8 (H, W, 3):
        saturation, heteroscedastic noise (unprocessing model, scaled by gain), ADC
        quantisation, sRGB tone LUT."""
        nc = self.noise
        np.clip(lin, 0, 1, out=lin)
        if nc['enabled']:
            shot = math.exp(rng.uniform(math.log(nc['shot_min']), math.log(nc['shot_max'])))
            read = math.exp(nc['read_slope'] * math.log(shot) + nc['read_intercept']
                            + rng.normal(0, nc['read_sigma']))
            # shot noise grows with the analog gain, read noise (after the amp) with gain^2
            shot, read = shot * self.gain, read * self.gain ** 2
            sd = lin * np.float32(shot)
            sd += np.float32(read)
            np.sqrt(sd, out=sd)
            sd *= self._normals(rng, lin.shape)
            lin += sd
            np.clip(lin, 0, 1, out=lin)
        lin *= np.float32(self._qmax)
        lin += np.float32(0.5)
        return self._lut[lin.astype(np.uint16)]

    def _normals(self, rng: np.random.Generator, shape) -> np.ndarray:
        """Standard normals of ``shape`` (float32). With ``normal_bank_extra`` > 0, a random
        window (and sign) of a fixed bank of (1 + extra) * size normals: drawing millions
        of normals per frame would dominate the frame time at 1080p."""
        n = int(np.prod(shape))
        extra = self.noise['normal_bank_extra']
        if extra <= 0:
            return rng.standard_normal(shape, dtype=np.float32)
        if self._bank is None or len(self._bank) < n:
            self._bank = self._rng_bank.standard_normal(n + max(int(n * extra), 1),
                                                        dtype=np.float32)
        off = int(rng.integers(0, len(self._bank) - n + 1))
        out = self._bank[off:off + n].reshape(shape)
        return -out if rng.random() < 0.5 else out
