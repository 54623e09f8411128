"""Background of the simulated colour camera: the static scene behind the drone.

Computed once per recording, along the lens's per-pixel view rays (``lens.py``):

- **Sky**: elevation gradient + sun glow + procedural clouds on a plane (fading into the
  haze at the horizon).
- **Ground**: a textured plane with aerial haze.
- **Buildings**: ray-box hits, per-face diffuse shading, wall texture, windows (glass by
  day, some lit at night).
- **Lights**: night stars in the sky and far street lights on the ground (point emitters,
  through the lens's bloom).

Textures are periodic 1/f^beta noise tiles drawn from the background generator (the
procedural textures are static per recording). Numbers: the ``background`` dict and the
``lighting`` entry of the ``camera`` dict of ``configs/simulator/_base_/camera.py``.
"""
import cv2
import numpy as np

from .colour import srgb_to_linear
from .exposure import Exposure
from .lens import Lens, splat
from .scene import Scene, ray_box_intersect


def _smoothstep(e0, e1, x):
    t = np.clip((x - e0) / max(e1 - e0, 1e-9), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


# ----------------------------------------------------------------------------- textures
def fbm_tile(rng: np.random.Generator, n: int, beta: float) -> np.ndarray:
    """(n, n) float32 periodic 1/f^beta noise, rank-normalised to a uniform [0, 1]
    distribution (so thresholding at 1 - c covers a fraction c)."""
    white = rng.standard_normal((n, n))
    f = np.sqrt(np.fft.fftfreq(n)[:, None] ** 2 + np.fft.fftfreq(n)[None, :] ** 2)
    f[0, 0] = np.inf  # no DC term
    tile = np.real(np.fft.ifft2(np.fft.fft2(white) * f ** (-beta / 2)))
    ranks = np.empty(n * n)
    ranks[np.argsort(tile, axis=None)] = np.arange(n * n)
    return (ranks / (n * n - 1)).reshape(n, n).astype(np.float32)


def sample_tile(tile: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear lookup of a periodic tile at coordinates in tile periods. ``u``, ``v``
    (N,) -> (N,) float32."""
    n = tile.shape[0]
    mx = np.mod(np.asarray(u, np.float64) * n, n).astype(np.float32).reshape(1, -1)
    my = np.mod(np.asarray(v, np.float64) * n, n).astype(np.float32).reshape(1, -1)
    out = np.empty(mx.shape, np.float32)
    # cv2.remap maps are limited to SHRT_MAX per dimension: chunk the 1-row map
    step = 30000
    for s in range(0, mx.shape[1], step):
        out[:, s:s + step] = cv2.remap(tile, mx[:, s:s + step], my[:, s:s + step],
                                       cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    return out.reshape(-1)


def _hash01(*ints) -> np.ndarray:
    """Deterministic per-cell pseudo-random numbers in [0, 1) from integer arrays."""
    h = np.zeros(np.broadcast(*ints).shape, np.uint64)
    for i, a in enumerate(ints):
        h ^= (np.asarray(a).astype(np.int64).astype(np.uint64)
              * np.uint64((0x9E3779B1 + 0x85EBCA77 * (i + 1)) & 0xFFFFFFFF))
        h ^= h >> np.uint64(13)
        h *= np.uint64(0x5BD1E995)
        h ^= h >> np.uint64(15)
    return (h % np.uint64(1 << 20)).astype(np.float64) / float(1 << 20)


# ----------------------------------------------------------------------------- background
class Background:
    """The static background of one recording, seen through ``lens`` in ``scene``, under
    ``exposure``'s lighting; ``cfg`` the ``camera`` dict; ``rng`` draws the procedural
    textures and the point lights (nothing else).

    ``signal`` (H, W, 3) float32: the background signal (lens PSF and point lights
    included); ``depth`` (H, W) float32: ray depth (m, inf for sky).
    """

    def __init__(self, lens: Lens, exposure: Exposure, scene: Scene, cfg: dict,
                 rng: np.random.Generator):
        self.lens, self.exposure, self.scene, self.cfg = lens, exposure, scene, cfg
        self.light = exposure.light
        self._build(rng)

    def _build(self, rng: np.random.Generator):
        """Static background signal ``signal`` (H, W, 3) float32 and ray depth ``depth``
        (H, W) float32 (inf for sky)."""
        bc, lc = self.cfg['background'], self.light
        lens, refl_scale = self.lens, self.exposure.refl_scale
        tile_a = fbm_tile(rng, bc['texture_size'], bc['texture_beta'])
        tile_b = fbm_tile(rng, bc['texture_size'], bc['texture_beta'])
        tile_c = fbm_tile(rng, bc['texture_size'], bc['cloud_beta'])
        rays = lens.rays.reshape(-1, 3)
        o = lens.t_cp
        n = len(rays)
        dz = rays[:, 2]
        el = np.arcsin(np.clip(dz, -1, 1))
        zen, hor = srgb_to_linear(lc['sky_zenith']), srgb_to_linear(lc['sky_horizon'])

        # sky: elevation gradient + sun glow + clouds on a plane
        t = np.clip(el / np.radians(bc['sky_gradient_elev_deg']), 0, 1) ** bc['sky_gradient_power']
        rad = hor * (1 - t[:, None]) + zen * t[:, None]
        ang = np.arccos(np.clip(rays @ self.exposure.sun_dir, -1, 1))
        glow = lc['sun_glow_strength'] * np.exp(-ang / np.radians(lc['sun_glow_width_deg']))
        rad = rad + glow[:, None] * srgb_to_linear(lc['sun_glow'])
        up = dz > 1e-6
        if up.any() and lc['cloud_cover'] > 0:
            s = (bc['cloud_height_m'] - o[2]) / dz[up]
            cx, cy = o[0] + rays[up, 0] * s, o[1] + rays[up, 1] * s
            nz = sample_tile(tile_c, cx / bc['cloud_scale_m'], cy / bc['cloud_scale_m'])
            thr = 1 - lc['cloud_cover']
            cov = _smoothstep(thr - bc['cloud_softness'], thr + bc['cloud_softness'], nz)
            # far clouds shrink below a pixel: fade their detail to the mean cover (no
            # aliasing speckle), then into the haze at the horizon
            far = np.exp(-s / bc['cloud_detail_fade_m'])
            cov = cov * far + lc['cloud_cover'] * (1 - far)
            cov = cov * np.clip(el[up] / np.radians(bc['cloud_horizon_fade_deg']), 0, 1)
            thick = np.clip((nz - thr) / max(lc['cloud_cover'], 1e-6), 0, 1)[:, None]
            ccol = srgb_to_linear(lc['cloud_color']) * (1 - thick) + \
                srgb_to_linear(lc['cloud_shadow']) * thick
            rad[up] = rad[up] * (1 - cov[:, None]) + ccol * cov[:, None]
        rad *= refl_scale
        depth = np.full(n, np.inf)
        haze_col = hor * refl_scale

        # ground plane
        down = dz < -1e-6
        tg = np.full(n, np.inf)
        tg[down] = (self.scene.ground_z - o[2]) / dz[down]
        tg[tg <= 0] = np.inf

        # buildings: nearest entry
        tb = np.full(n, np.inf)
        bid = np.full(n, -1)
        for i, b in enumerate(self.scene.buildings):
            inside = np.all((o >= b.lo) & (o <= b.hi))
            if inside:  # the platform stands inside: not a visible wall
                continue
            ti = ray_box_intersect(o, rays, b.lo, b.hi)
            closer = ti < tb
            tb[closer], bid[closer] = ti[closer], i

        g = np.isfinite(tg) & (tg <= tb)
        if g.any():
            p = o + rays[g] * tg[g, None]
            fw = bc['ground_fine_weight']
            tex = (1 - fw) * sample_tile(tile_a, p[:, 0] / bc['ground_scale_m'],
                                         p[:, 1] / bc['ground_scale_m']) + \
                fw * sample_tile(tile_b, p[:, 0] / bc['ground_fine_scale_m'],
                                 p[:, 1] / bc['ground_fine_scale_m'])
            c = bc['ground_contrast'] * np.exp(-tg[g] / bc['ground_texture_fade_m'])
            alb = srgb_to_linear(self.scene.ground_color) * (1 + c * (2 * tex - 1))[:, None]
            irr = self.exposure.irradiance(np.array([[0.0, 0.0, 1.0]]))[0]
            col = alb * irr * refl_scale
            f = (1 - np.exp(-tg[g] / bc['haze_distance_m']))[:, None]
            rad[g] = col * (1 - f) + haze_col * f
            depth[g] = tg[g]

        hb = np.isfinite(tb) & (tb < tg)
        if hb.any():
            rad[hb], depth[hb] = self._shade_buildings(o, rays[hb], tb[hb], bid[hb],
                                                       tile_b, haze_col), tb[hb]

        bg = rad.reshape(lens.H, lens.W, 3).astype(np.float32)
        self.depth = depth.reshape(lens.H, lens.W).astype(np.float32)
        bg = lens.blur(bg)
        bg += self._lights(rng)
        self.signal = bg

    def _shade_buildings(self, o, rays, t, bid, tile, haze_col) -> np.ndarray:
        """Radiance signal (N, 3) of building hits: per-face diffuse shading, wall texture,
        windows (glass by day, some lit at night), haze with distance."""
        bc, lc = self.cfg['background'], self.light
        wc = bc['window']
        p = o + rays * t[:, None]
        lo = np.stack([self.scene.buildings[i].lo for i in range(len(self.scene.buildings))])
        hi = np.stack([self.scene.buildings[i].hi for i in range(len(self.scene.buildings))])
        colors = srgb_to_linear(np.array([b.color for b in self.scene.buildings]))
        blo, bhi = lo[bid], hi[bid]
        face = np.argmin(np.concatenate([np.abs(p - blo), np.abs(p - bhi)], 1), axis=1)
        axis, side = face % 3, face // 3
        normal = np.zeros_like(p)
        normal[np.arange(len(p)), axis] = np.where(side == 1, 1.0, -1.0)
        irr = self.exposure.irradiance(normal)
        # along-wall coordinate: the horizontal axis of the face's plane
        along = np.where(axis == 0, p[:, 1] - blo[:, 1], p[:, 0] - blo[:, 0])
        up = p[:, 2] - blo[:, 2]
        scene_contrast = bc['wall_texture_contrast']
        if isinstance(scene_contrast, dict):
            scene_contrast = scene_contrast.get(self.scene.name, scene_contrast['default'])
        tex = sample_tile(tile, along / bc['wall_texture_scale_m'],
                          up / bc['wall_texture_scale_m'])
        alb = colors[bid] * (1 + scene_contrast * (2 * tex - 1))[:, None]
        refl = alb * irr[:, None]
        emit = np.zeros_like(refl)
        if self.scene.name in wc['scenes']:
            col_i, row_i = np.floor(along / wc['spacing_m']), np.floor(up / wc['floor_height_m'])
            fu = along / wc['spacing_m'] - col_i
            fv = up / wc['floor_height_m'] - row_i
            win = (np.abs(fu - 0.5) < wc['width_frac'] / 2) & \
                (np.abs(fv - 0.5) < wc['height_frac'] / 2) & (axis != 2)
            refl[win] = srgb_to_linear(wc['glass_color']) * irr[win, None]
            lit = win & (_hash01(bid, face, col_i, row_i) < lc['window_lit_frac'])
            emit[lit] = srgb_to_linear(wc['lit_color']) * lc['window_radiance']
        sig = refl * self.exposure.refl_scale + emit * self.exposure.emit_scale
        f = (1 - np.exp(-t / bc['haze_distance_m']))[:, None]
        return sig * (1 - f) + haze_col * f

    def _lights(self, rng: np.random.Generator) -> np.ndarray:
        """(H, W, 3) float32 point emitters of the background: stars in the sky and far
        street lights on the ground (night / dusk as the lighting says)."""
        bc, lc, lens = self.cfg['background'], self.light, self.lens
        emit_scale = self.exposure.emit_scale
        W, H = lens.W, lens.H
        layer = np.zeros((H, W, 3), np.float32)
        area = lens.px_scale ** 2  # point energies are given at the reference resolution
        if lc['stars'] and bc['num_stars'] > 0:
            u = rng.uniform(-0.5, W - 0.5, bc['num_stars'])
            v = rng.uniform(-0.5, H - 0.5, bc['num_stars'])
            sky = ~np.isfinite(self.depth[np.clip(np.round(v).astype(int), 0, H - 1),
                                          np.clip(np.round(u).astype(int), 0, W - 1)])
            e = bc['star_radiance'] * rng.uniform(bc['star_min_frac'], 1.0,
                                                  (bc['num_stars'], 1)) * area
            splat(layer, u[sky], v[sky], np.repeat(e[sky], 3, 1) * emit_scale)
        if lc['far_lights'] and bc['num_far_lights'] > 0:
            d0, d1 = bc['far_light_distance_m']
            nfl = bc['num_far_lights']
            t_cp = lens.t_cp
            fwd = lens.R_cp[:, 2]
            az0 = np.arctan2(fwd[1], fwd[0])
            hfov = np.arctan(lens.r_valid)
            d = np.sqrt(rng.uniform(d0 ** 2, d1 ** 2, nfl))  # uniform in area
            az = az0 + rng.uniform(-hfov, hfov, nfl)
            p = np.c_[t_cp[0] + d * np.cos(az), t_cp[1] + d * np.sin(az),
                      np.full(nfl, self.scene.ground_z)]
            uv, z, ok = lens.project(p)
            ui, vi = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
            ok &= (ui >= 0) & (ui < W) & (vi >= 0) & (vi < H)
            rng_m = np.linalg.norm(p - t_cp, axis=1)
            vis = ok.copy()  # hidden only by buildings (the ground is where they stand)
            dirs = (p - t_cp) / rng_m[:, None]
            for bld in self.scene.buildings:
                vis &= ray_box_intersect(t_cp, dirs, bld.lo, bld.hi) >= rng_m
            e = (srgb_to_linear(bc['far_light_color'])[None] * bc['far_light_intensity']
                 * lens.fx * lens.fy / rng_m[:, None] ** 2 * emit_scale)
            splat(layer, uv[vis, 0], uv[vis, 1], e[vis])
        return lens.bloom(layer)
