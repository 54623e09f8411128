"""Moving objects that are not the drone: birds, walking people, vehicles.

Shared by the radar model (their returns carry Doppler and survive static clutter removal)
and the camera renderer (which draws them). Numbers come from the simulator config's
``movers`` dict (``configs/simulator/_base_/movers.py``).

Each mover walks (or flies) a piecewise-straight path through random waypoints of its
kind's region at a speed drawn per leg, pausing at a waypoint with ``pause_prob`` for
``pause_s`` seconds (a standing person has zero Doppler and vanishes with static clutter
removal). Positions are the geometric centre in the platform frame (x east, y north, z up);
ground movers keep their centre ``h / 2`` above the scene's ground.
"""
from dataclasses import dataclass
from typing import List

import numpy as np

KINDS = ('bird', 'person', 'vehicle')
_KIND_REQUIRED = ('count_mean', 'speed_mps', 'size_m', 'size_jitter', 'rcs_dbsm', 'region',
                  'on_ground', 'pause_prob', 'pause_s')


@dataclass
class MoverState:
    """One mover at one instant. ``position`` (3,) geometric centre and ``velocity`` (3,) m/s
    in the platform frame; ``size`` (3,) (length, width, height) metres; ``rcs_dbsm`` the
    mover's mean radar cross-section; ``yaw`` rad counter-clockwise from +x (heading of
    travel; kept through pauses)."""
    kind: str
    position: np.ndarray
    velocity: np.ndarray
    size: np.ndarray
    rcs_dbsm: float
    yaw: float
    ident: int = 0


def check_movers_config(cfg: dict, source: str = 'config movers'):
    if 'kinds' not in cfg:
        raise KeyError(f'{source}: missing field kinds')
    for kind, kc in cfg['kinds'].items():
        if kind not in KINDS:
            raise ValueError(f'{source}.kinds: {kind!r} not in {KINDS}')
        missing = [k for k in _KIND_REQUIRED if k not in kc]
        if missing:
            raise KeyError(f'{source}.kinds.{kind}: missing fields {missing}')


class _Track:
    """One mover's path: knot times ``t`` (K,) and positions ``p`` (K, 3), linear between."""

    def __init__(self, kind, t, p, size, rcs, ident):
        self.kind = kind
        self.t = t
        self.p = p
        self.size = size
        self.rcs = rcs
        self.ident = ident
        d = np.diff(p, axis=0)
        dt = np.maximum(np.diff(t), 1e-9)
        self.v = d / dt[:, None]                      # (K-1, 3) leg velocities
        heading = np.arctan2(d[:, 1], d[:, 0])
        moving = np.linalg.norm(d[:, :2], axis=1) > 0
        # pauses keep the previous heading
        for i in range(len(heading)):
            if not moving[i]:
                heading[i] = heading[i - 1] if i else 0.0
        self.heading = heading

    def state(self, t: float) -> MoverState:
        i = int(np.clip(np.searchsorted(self.t, t, side='right') - 1, 0, len(self.v) - 1))
        a = np.clip((t - self.t[i]) / max(self.t[i + 1] - self.t[i], 1e-9), 0.0, 1.0)
        pos = self.p[i] + a * (self.p[i + 1] - self.p[i])
        inside = self.t[0] <= t <= self.t[-1]
        vel = self.v[i].copy() if inside else np.zeros(3)
        return MoverState(self.kind, pos, vel, self.size.copy(), self.rcs,
                          float(self.heading[i]), self.ident)


class Movers:
    """The movers of one recording; ``states_at(t)`` gives their states at time ``t``
    (seconds on the recording's clock, the same as the flight's)."""

    def __init__(self, tracks: List[_Track]):
        self.tracks = tracks

    def __len__(self) -> int:
        return len(self.tracks)

    @property
    def kinds(self) -> List[str]:
        return [tr.kind for tr in self.tracks]

    @classmethod
    def sample(cls, cfg: dict, rng: np.random.Generator, duration_s: float, t0: float,
               scene) -> 'Movers':
        """Draw the movers of one recording. ``cfg``: the config's ``movers`` dict;
        ``scene``: the ``Scene`` (its name picks ``scene_overrides``, e.g. counts and
        regions; ``ground_z`` sets the ground). Covers ``[t0 - pad, t0 + duration_s + pad]``."""
        check_movers_config(cfg)
        if not cfg.get('enable', True):
            return cls([])
        pad = float(cfg.get('time_pad_s', 0.0))
        ta, tb = t0 - pad, t0 + duration_s + pad
        override = cfg.get('scene_overrides', {}).get(getattr(scene, 'name', ''), {})
        tracks = []
        for kind in KINDS:  # fixed order: the draws do not depend on dict order
            if kind not in cfg['kinds']:
                continue
            kc = dict(cfg['kinds'][kind], **override.get(kind, {}))
            n = rng.poisson(float(kc['count_mean']))
            for _ in range(n):
                tracks.append(cls._sample_track(kind, kc, rng, ta, tb, scene, len(tracks)))
        return cls(tracks)

    @staticmethod
    def _sample_track(kind, kc, rng, ta, tb, scene, ident) -> _Track:
        size = np.asarray(kc['size_m'], np.float64) * (
            1.0 + kc['size_jitter'] * rng.uniform(-1, 1, 3))
        rcs = float(kc['rcs_dbsm'][0] + kc['rcs_dbsm'][1] * rng.standard_normal())
        lo = np.asarray(kc['region'][0], np.float64)
        hi = np.asarray(kc['region'][1], np.float64)
        ground = float(getattr(scene, 'ground_z', 0.0))

        def waypoint():
            w = rng.uniform(lo, hi)
            w[2] = ground + (size[2] / 2 if kc['on_ground'] else w[2])
            return w

        t = [ta]
        p = [waypoint()]
        while t[-1] < tb:
            if rng.random() < kc['pause_prob']:
                t.append(t[-1] + rng.uniform(*kc['pause_s']))
                p.append(p[-1].copy())
                continue
            nxt = waypoint()
            dist = np.linalg.norm(nxt - p[-1])
            speed = rng.uniform(*kc['speed_mps'])
            t.append(t[-1] + max(dist / speed, 1e-3))
            p.append(nxt)
        return _Track(kind, np.asarray(t), np.stack(p), size, rcs, ident)

    def states_at(self, t: float) -> List[MoverState]:
        """States of all movers at time ``t`` (list, one per mover, in a fixed order)."""
        return [tr.state(float(t)) for tr in self.tracks]


def no_movers() -> Movers:
    return Movers([])


__all__ = ['KINDS', 'MoverState', 'Movers', 'check_movers_config', 'no_movers']
