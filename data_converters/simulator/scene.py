"""Scene geometry in the platform frame: a ground plane and axis-aligned buildings.

Both the radar model (ground and wall multipath, static clutter) and the camera renderer
(backgrounds) read the same ``Scene``; the numbers come from the simulator config
(``configs/simulator/_base_/scenes.py``).
"""
from dataclasses import dataclass, field
from typing import List, Optional, Tuple

import numpy as np


@dataclass
class Building:
    """An axis-aligned box [xmin, ymin, zmin, xmax, ymax, zmax] (platform frame, metres)
    with its wall colour (RGB 0-255), radar wall reflection coefficient (amplitude 0-1) and
    optionally its own wall backscatter ``sigma0_db`` (None: the radar config's)."""
    box: Tuple[float, float, float, float, float, float]
    color: Tuple[int, int, int] = (150, 140, 130)
    reflectivity: float = 0.5
    sigma0_db: Optional[float] = None

    def radar_sigma0_db(self, default: float) -> float:
        return float(default if self.sigma0_db is None else self.sigma0_db)

    @property
    def lo(self) -> np.ndarray:
        return np.asarray(self.box[:3], np.float64)

    @property
    def hi(self) -> np.ndarray:
        return np.asarray(self.box[3:], np.float64)


@dataclass
class Scene:
    """``ground_z``: height of the surface the platform stands on (platform frame, < 0);
    ``ground_reflectivity``: radar ground-bounce amplitude coefficient; ``ground_color``
    RGB; ``buildings``; ``clutter_points``: static scatterers (x, y, z, rcs_dbsm);
    radar clutter geometry: ``ground_gamma_db`` (constant-gamma ground backscatter, None: the
    radar config's) and ``vegetation`` (dicts of centre (x, y, height above ground), radius_m,
    num_points, rcs_dbsm per point)."""
    name: str
    ground_z: float
    ground_reflectivity: float
    ground_color: Tuple[int, int, int]
    buildings: List[Building] = field(default_factory=list)
    clutter_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    ground_gamma_db: Optional[float] = None
    vegetation: List[dict] = field(default_factory=list)

    def walls(self) -> List[Tuple[np.ndarray, np.ndarray, Building]]:
        """Vertical wall planes of all buildings as (point, outward normal, building)."""
        out = []
        for b in self.buildings:
            lo, hi = b.lo, b.hi
            mid = (lo + hi) / 2
            for axis in (0, 1):
                for sign, val in ((-1.0, lo[axis]), (1.0, hi[axis])):
                    p = mid.copy()
                    p[axis] = val
                    n = np.zeros(3)
                    n[axis] = sign
                    out.append((p, n, b))
        return out


def build_scene(name: str, cfg: dict) -> Scene:
    """Build a ``Scene`` from its config entry (``scenes[name]`` of the simulator config)."""
    if name not in cfg:
        raise ValueError(f'unknown scene {name!r}; configured: {sorted(cfg)}')
    c = cfg[name]
    buildings = []
    for i, b in enumerate(c.get('buildings', [])):
        missing = [k for k in ('box', 'color', 'reflectivity') if k not in b]
        if missing:
            raise KeyError(f'config scenes.{name}.buildings[{i}]: missing fields {missing}')
        buildings.append(Building(tuple(b['box']), tuple(b['color']), float(b['reflectivity']),
                                  b.get('radar_sigma0_db')))
    clutter = np.asarray(c.get('clutter_points', []), np.float64).reshape(-1, 4)
    veg = [dict(v) for v in c.get('vegetation', [])]
    for i, v in enumerate(veg):
        missing = [k for k in ('centre', 'radius_m', 'num_points', 'rcs_dbsm') if k not in v]
        if missing:
            raise KeyError(f'config scenes.{name}.vegetation[{i}]: missing fields {missing}')
    return Scene(name=name, ground_z=float(c['ground_z']),
                 ground_reflectivity=float(c['ground_reflectivity']),
                 ground_color=tuple(c['ground_color']), buildings=buildings,
                 clutter_points=clutter, ground_gamma_db=c.get('ground_gamma_db'),
                 vegetation=veg)


def ray_box_intersect(origin: np.ndarray, dirs: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """Slab test. ``dirs`` (N, 3) -> (N,) entry distance (inf where missed)."""
    with np.errstate(divide='ignore', invalid='ignore'):
        inv = 1.0 / dirs
        t1 = (lo - origin) * inv
        t2 = (hi - origin) * inv
    tmin = np.nanmax(np.minimum(t1, t2), axis=1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=1)
    hit = (tmax >= np.maximum(tmin, 0))
    return np.where(hit, np.maximum(tmin, 0), np.inf)
