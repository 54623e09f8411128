"""Camera model of the simulator: the Azure Kinect DK colour camera.

Renders one distorted colour frame of the drone in its scene (``CameraModel.render``) by
composing its parts, each in its own module:

- ``lens.py`` (``Lens``): per-pixel view rays of the calib's rational-polynomial lens,
  projection with the distortion, the optics PSF and the bloom of point emitters.
- ``exposure.py`` (``Exposure``): auto exposure t_exp * gain = t_ref / light_level (capped
  at the frame period, then at ``max_gain``), diffuse lighting, the motion-blur sub-frame
  instants over [t_mid - t_exp/2, t_mid + t_exp/2].
- ``background.py`` (``Background``, static per recording, computed once): sky, clouds,
  sun glow, textured ground, buildings, night stars / far lights.
- ``drone_render.py`` (``DroneRenderer``): the drone's body, arms, motors, rotor discs,
  landing gear and LEDs (red front, green rear, blinking) on a supersampled patch, over
  the sub-frames.
- ``mover_render.py`` (``MoverRenderer``): birds (beating wings), people and vehicles of
  ``movers.py`` at the frame's mid-exposure instant.
- ``sensor.py`` (``Sensor``): sensor noise in linear space, ADC quantisation, sRGB tone
  curve (``colour.py``) by LUT.

Here: the movers drawn over the background, the drone's layers composited over them,
hidden where the background (buildings) or a mover is nearer, then the sensor. All numbers
come from the ``camera`` dict of ``configs/simulator/_base_/camera.py``. Work is in linear
"signal" units: 1 = sensor saturation.
"""
from typing import Callable, Optional, Sequence, Tuple

import numpy as np

from srcf_uav.recording import CameraCalib

from ..drones import DroneSpec
from .background import Background
from .drone_render import DroneRenderer
from .exposure import Exposure
from .lens import Lens
from .mover_render import MoverRenderer
from .scene import Scene
from .sensor import Sensor
from .state import DroneState


class CameraModel:
    """The colour camera of one recording.

    ``calib``: intrinsics + rational-polynomial distortion at the output size;
    ``cam2platform`` (4, 4) camera (OpenCV) -> platform; ``scene``; ``lighting`` one of the
    config's ``lighting`` keys; ``drone``; ``cfg`` the ``camera`` dict of the config.
    ``seed`` (optional) overrides ``cfg['background']['seed']`` (procedural textures).

    Parts: ``lens``, ``exposure``, ``background``, ``drone_renderer``, ``mover_renderer``,
    ``sensor``; their figures callers read are also attributes here (``W``, ``H``, ``K``,
    ``D``, ``rays``, ``r_valid``, ``exposure_s``, ``gain``, ``bg``, ``bg_depth``).
    """

    def __init__(self, calib: CameraCalib, cam2platform: np.ndarray, scene: Scene,
                 lighting: str, drone: DroneSpec, cfg: dict, seed: Optional[int] = None):
        if lighting not in cfg['lighting']:
            raise ValueError(f'camera config: unknown lighting {lighting!r}; '
                             f'configured: {sorted(cfg["lighting"])}')
        self.calib, self.scene, self.drone, self.cfg = calib, scene, drone, cfg
        self.lighting = lighting
        self.light = cfg['lighting'][lighting]
        self.exposure = Exposure(self.light, cfg)
        self.lens = Lens(calib, cam2platform, cfg)
        bg_seed = cfg['background']['seed'] if seed is None else seed
        self.background = Background(self.lens, self.exposure, scene, cfg,
                                     np.random.default_rng(bg_seed))
        # the blinking LEDs' phase: per recording, its own stream (no other draw moves)
        blink_phase = float(np.random.default_rng([bg_seed, 2]).random())
        self.drone_renderer = DroneRenderer(drone, cfg, self.lens, self.exposure, blink_phase)
        self.mover_renderer = MoverRenderer(cfg, self.lens, self.exposure)
        # noise bank: fixed per model
        self.sensor = Sensor(cfg['noise'], self.exposure.gain,
                             np.random.default_rng([bg_seed, 1]))
        self.W, self.H = self.lens.W, self.lens.H
        self.K, self.D = self.lens.K, self.lens.D
        self.rays, self.r_valid = self.lens.rays, self.lens.r_valid
        self.exposure_s, self.gain = self.exposure.exposure_s, self.exposure.gain
        self.bg, self.bg_depth = self.background.signal, self.background.depth

    def project(self, pts: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Platform points (N, 3) -> distorted pixels (N, 2), camera depth z (N,), and a
        validity flag (N,) (``Lens.project``)."""
        return self.lens.project(pts)

    def render(self, state_fn: Callable[[float], DroneState], t_mid: float,
               rng: np.random.Generator, return_mask: bool = False,
               movers: Optional[Sequence] = None):
        """Render one frame.

        ``state_fn(t)`` -> DroneState (truth at sensor time t); ``t_mid`` mid-exposure time
        (s); ``rng`` draws the sensor noise (nothing else: the same seed gives the same
        image). Returns (H, W, 3) uint8 RGB at calib.width x calib.height, and with
        ``return_mask`` also an (H, W) bool mask of the drone pixels (opaque parts covering
        at least ``mask_threshold`` of a pixel at some instant of the exposure, not hidden
        by the background or a nearer mover). ``movers``: the ``MoverState`` list at
        ``t_mid`` (``Movers.states_at``), drawn at that instant (``mover_render.py``)."""
        lin = self.bg.copy()
        depth = self.bg_depth
        if movers:
            depth = depth.copy()
            self.mover_renderer.draw(lin, depth, movers, t_mid)
        mask = np.zeros((self.H, self.W), bool) if return_mask else None
        times = self.exposure.sub_frame_times(state_fn, t_mid, self.lens.project)
        states = [state_fn(float(t)) for t in times]
        layers = self.drone_renderer.layers(states, return_mask)
        if layers is not None:
            x0, y0, col, alpha, opq, leds = layers
            h, w = alpha.shape
            # the background (buildings) and nearer movers hide the drone
            dist = np.linalg.norm(states[len(states) // 2].position - self.lens.t_cp)
            vis = (depth[y0:y0 + h, x0:x0 + w] >= dist).astype(np.float32)
            alpha *= vis
            sub = lin[y0:y0 + h, x0:x0 + w]
            sub *= (1 - alpha)[..., None]
            sub += (col + leds) * vis[..., None]
            if return_mask:
                mask[y0:y0 + h, x0:x0 + w] = (opq * vis) > self.cfg['drone']['mask_threshold']
        img = self.sensor.capture(lin, rng)
        return (img, mask) if return_mask else img
