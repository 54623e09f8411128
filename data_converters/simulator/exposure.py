"""Exposure and lighting of the simulated colour camera: how much signal a scene point makes.

- **Auto exposure**: t_exp * gain = t_ref / light_level, the exposure capped at the
  *sensor's* frame period (the Azure Kinect colour camera runs at 5, 15 or 30 fps: a 10 fps
  dataset keeps every third frame of the 30 fps stream, so its exposure cap is 1/30 s), then
  the gain at ``max_gain`` (what is left under-exposes). Reflected light scales
  with the light level, emitters (LEDs, lit windows, lights) do not.
- **Diffuse lighting**: irradiance = ambient + sun * cos(normal, sun direction).
- **Motion blur**: the sub-frame instants over [t_mid - t_exp/2, t_mid + t_exp/2], as many
  as the image motion needs (capped).

Numbers: ``sensor_fps``, ``sensor_fps_modes``, ``fps`` (the dataset's rate), ``exposure``,
``motion_blur`` and the ``lighting`` entry of the ``camera`` dict of
``configs/simulator/_base_/camera.py``. Signal units: 1 = sensor saturation.
"""
import math
from typing import Callable

import numpy as np

from .state import DroneState


def max_exposure_s(cfg: dict) -> float:
    """The exposure cap: the period of the sensor's frame rate ``sensor_fps`` (one of
    ``sensor_fps_modes``), or of the dataset's ``fps`` where that is faster."""
    sensor = float(cfg['sensor_fps'])
    if sensor not in [float(m) for m in cfg['sensor_fps_modes']]:
        raise ValueError(f'camera config: sensor_fps {sensor} is not one of the sensor\'s '
                         f'modes {tuple(cfg["sensor_fps_modes"])}')
    return 1.0 / max(sensor, float(cfg.get('fps', sensor)))


class Exposure:
    """Exposure of one recording under one lighting condition.

    ``light`` one entry of the config's ``lighting``; ``cfg`` the ``camera`` dict.
    ``exposure_s`` (s), ``gain``; ``emit_scale`` signal per unit emitted radiance,
    ``refl_scale`` signal per unit albedo * irradiance; ``sun_dir`` (3,) unit vector to the
    sun in the platform frame (x east, y north, z up).
    """

    def __init__(self, light: dict, cfg: dict):
        self.light, self.cfg = light, cfg
        # auto exposure (sensors.md: exposure capped by the frame period, then gain)
        ex = cfg['exposure']
        need = ex['reference_exposure_s'] / light['light_level']
        self.exposure_s = float(np.clip(need, ex['min_exposure_s'], max_exposure_s(cfg)))
        self.gain = float(np.clip(need / self.exposure_s, 1.0, ex['max_gain']))
        emit = self.exposure_s * self.gain / ex['reference_exposure_s'] * ex['exposure_scale']
        self.emit_scale = emit  # signal per unit emitted radiance
        self.refl_scale = emit * light['light_level']  # signal per unit albedo*irradiance
        sa, se = np.radians(light['sun_azimuth_deg']), np.radians(light['sun_elevation_deg'])
        self.sun_dir = np.array([np.sin(sa) * np.cos(se), np.cos(sa) * np.cos(se), np.sin(se)])

    def irradiance(self, normals: np.ndarray) -> np.ndarray:
        """Diffuse irradiance (N,) for unit normals (N, 3): ambient + sun * cos."""
        return self.light['ambient'] + self.light['sun'] * np.maximum(normals @ self.sun_dir, 0)

    def sub_frame_times(self, state_fn: Callable[[float], DroneState], t_mid: float,
                        project: Callable) -> np.ndarray:
        """Sub-frame times over the exposure: as many as the image motion of the drone
        centre needs (one per ``px_per_sample``), capped. ``project``: ``Lens.project``
        (platform points -> pixels, depth, validity)."""
        mb = self.cfg['motion_blur']
        if not mb['enabled']:
            return np.array([t_mid])
        half = self.exposure_s / 2
        ends = np.stack([state_fn(t_mid - half).position, state_fn(t_mid + half).position])
        uv, _, ok = project(ends)
        blur_px = float(np.linalg.norm(uv[1] - uv[0])) if ok.all() else 0.0
        n = int(np.clip(math.ceil(blur_px / mb['px_per_sample']), 1, mb['max_samples']))
        return t_mid + self.exposure_s * ((np.arange(n) + 0.5) / n - 0.5)
