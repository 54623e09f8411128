"""Colour conversions of the camera simulator: the sRGB transfer curve (IEC 61966-2-1).

Colours in the ``camera`` config (sky, ground, walls, drone bodies, LEDs) are sRGB 0-255 and
become linear albedo / radiance with ``srgb_to_linear``; the sensor's tone curve
(``sensor.py``) is ``linear_to_srgb``.
"""
import numpy as np


def srgb_to_linear(c) -> np.ndarray:
    """sRGB 0-255 (any shape, last axis RGB) -> linear 0-1 (IEC 61966-2-1)."""
    c = np.asarray(c, np.float64) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(x) -> np.ndarray:
    """Linear 0-1 -> sRGB 0-1 (the inverse of ``srgb_to_linear`` up to the /255)."""
    x = np.clip(np.asarray(x, np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
