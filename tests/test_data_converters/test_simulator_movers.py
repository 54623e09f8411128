"""Movers that are not drones (birds, people, vehicles): sampling, paths, API."""
from pathlib import Path

import numpy as np
import pytest
from mmengine import Config

from srcf_uav_converters.simulator.movers import KINDS, Movers, MoverState
from srcf_uav_converters.simulator.scene import build_scene

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope='module')
def cfg():
    return Config.fromfile(str(ROOT / 'configs/simulator/uav_sim_small.py')).to_dict()


def many(cfg, scene='playground', **kinds):
    """Movers config with fixed counts (Poisson mean) per kind."""
    mc = dict(cfg['movers'])
    mc['kinds'] = {k: dict(v, count_mean=kinds.get(k, 0.0)) for k, v in mc['kinds'].items()}
    mc['scene_overrides'] = {}
    return mc


def test_api_and_determinism(cfg):
    scene = build_scene('playground', cfg['scenes'])
    a = Movers.sample(cfg['movers'], np.random.default_rng(3), 20.0, 100.0, scene)
    b = Movers.sample(cfg['movers'], np.random.default_rng(3), 20.0, 100.0, scene)
    sa, sb = a.states_at(110.0), b.states_at(110.0)
    assert len(sa) == len(a) and all(isinstance(s, MoverState) for s in sa)
    for x, y in zip(sa, sb):
        assert x.kind in KINDS and np.array_equal(x.position, y.position)
        assert x.position.shape == x.velocity.shape == x.size.shape == (3,)


def test_paths_stay_in_region_and_speed(cfg):
    scene = build_scene('playground', cfg['scenes'])
    mc = many(cfg, person=20.0, bird=20.0)
    mv = Movers.sample(mc, np.random.default_rng(0), 30.0, 0.0, scene)
    assert {'person', 'bird'} <= set(mv.kinds)
    dt = 0.01
    for t in np.linspace(0.5, 29.5, 15):
        for s, s2 in zip(mv.states_at(t), mv.states_at(t + dt)):
            kc = mc['kinds'][s.kind]
            lo, hi = np.asarray(kc['region'][0]), np.asarray(kc['region'][1])
            inside = (s.position[:2] >= lo[:2] - 1e-6) & (s.position[:2] <= hi[:2] + 1e-6)
            assert inside.all()
            if kc['on_ground']:
                assert s.position[2] == pytest.approx(scene.ground_z + s.size[2] / 2)
            speed = np.linalg.norm(s.velocity)
            assert speed == 0.0 or kc['speed_mps'][0] - 1e-6 <= speed <= kc['speed_mps'][1] + 1e-6
            # velocity is the path's derivative (a knot may fall inside dt)
            fd = (s2.position - s.position) / dt
            assert np.linalg.norm(fd - s.velocity) <= 2 * kc['speed_mps'][1] + 1e-6


def test_people_pause_birds_do_not(cfg):
    scene = build_scene('playground', cfg['scenes'])
    mv = Movers.sample(many(cfg, person=10.0, bird=10.0), np.random.default_rng(1), 60.0, 0.0,
                       scene)
    still = {'person': 0, 'bird': 0}
    for t in np.arange(0.0, 60.0, 0.5):
        for s in mv.states_at(t):
            still[s.kind] += np.linalg.norm(s.velocity) == 0
    assert still['person'] > 0 and still['bird'] == 0


def test_scene_overrides_and_switch(cfg):
    scene = build_scene('rooftop', cfg['scenes'])
    mc = dict(cfg['movers'], scene_overrides=dict(rooftop=dict(person=dict(
        count_mean=30.0, region=((-1.0, 5.0, 0.0), (1.0, 6.0, 0.0))))))
    mv = Movers.sample(mc, np.random.default_rng(2), 10.0, 0.0, scene)
    people = [s for s in mv.states_at(5.0) if s.kind == 'person']
    assert len(people) > 10 and all(-1.0 <= s.position[0] <= 1.0 for s in people)
    off = Movers.sample(dict(cfg['movers'], enable=False), np.random.default_rng(2), 10.0, 0.0,
                        scene)
    assert len(off) == 0 and off.states_at(1.0) == []
    with pytest.raises(KeyError):
        Movers.sample(dict(kinds=dict(bird=dict(count_mean=1.0))), np.random.default_rng(0),
                      1.0, 0.0, scene)
