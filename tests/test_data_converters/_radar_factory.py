"""Radar-model builders shared by the radar simulator tests."""
from srcf_uav_converters.drones import get_drone
from srcf_uav_converters.simulator import rig
from srcf_uav_converters.simulator.radar import RadarModel
from srcf_uav_converters.simulator.scene import build_scene


def only_drone(rc: dict, **kw) -> dict:
    """Radar config with the drone body alone (no scene, extras or sidelobes); noise and bin
    quantisation stay as in ``rc`` unless ``kw`` changes them."""
    out = dict(rc, false_alarm_prob=0.0, body_points_max=1, body_rcs_spread_db=0.0,
               micro_doppler=dict(rc['micro_doppler'], enable=False),
               multipath=dict(ground=False, walls=False),
               clutter=dict(rc['clutter'], enable=False),
               ground=dict(rc['ground'], enable=False),
               building=dict(rc['building'], enable=False),
               vegetation=dict(rc['vegetation'], enable=False),
               sidelobes=dict(rc['sidelobes'], enable=False),
               leakage=dict(rc['leakage'], prob=0.0))
    out.update(kw)
    return out


def radar_model(cfg: dict, rc: dict, scene: str, drone: str) -> RadarModel:
    return RadarModel(rc, rig.radar2platform(cfg['rig']), build_scene(scene, cfg['scenes']),
                      get_drone(drone))
