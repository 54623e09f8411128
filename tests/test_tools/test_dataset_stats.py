"""tools/dataset_stats.py radar report on a hand-made info file: points per sweep, the
non-drone share above the velocity threshold, drone points and angle error by band."""
import mmengine
import numpy as np
import pytest


def _infos(tmp_path, scene='rooftop'):
    """One sample: newest sweep with 2 drone points and 4 others (1 fast), older sweep 3."""
    box = [0.0, 10.0, 0.0, 0.8, 0.8, 0.4, 0.0]           # bottom centre at 10 m
    centre = np.array([0.0, 10.0, 0.2])
    newest = np.zeros((6, 6), np.float32)
    newest[0, :3] = centre
    newest[1, :3] = [np.tan(np.radians(2.0)) * 10.0, 10.0, 0.2]   # 2 deg off the centre
    newest[2:, :3] = [[5.0, 20.0, -1.5], [-5.0, 20.0, -1.5], [8.0, 15.0, -1.5],
                      [-8.0, 25.0, -1.5]]
    newest[:, 4] = [3.0, 3.0, 0.0, 0.43, -0.43, 1.2]               # v_r
    older = np.zeros((3, 6), np.float32)
    older[:, :3] = [30.0, 30.0, 0.0]
    older[:, 4] = 5.0
    pts = np.concatenate([newest, older])
    (tmp_path / 'pts').mkdir()
    pts.astype('<f4').tofile(tmp_path / 'pts' / 's0.bin')
    sample = dict(scene=scene, timestamp=100.0, instances=[dict(
        bbox_3d=box, velocity=[0.0, 0.0], velocity_z=0.0, range=10.0, drone_model='m350rtk',
        bbox=[0, 0, 10, 10])],
        radar=dict(points_path='pts/s0.bin', num_pts_feats=6, radar2lidar=np.eye(4).tolist(),
                   sweeps=[dict(num_points=6, timestamp=100.0),
                           dict(num_points=3, timestamp=99.95)]))
    f = tmp_path / 'uav_infos_train.pkl'
    mmengine.dump(dict(metainfo=dict(converter_cfg=dict(box_margin_m=0.1)),
                       data_list=[sample]), f)
    return str(f)


def test_radar_report_by_scene_and_band(load_tool, tmp_path):
    tool = load_tool('dataset_stats')
    rep = tool.radar_report([_infos(tmp_path)], [0, 10, 20, 30, 40], vel_thr=0.5)
    st = rep['rooftop']
    assert st['points'] == [6]                          # the newest sweep only
    assert st['other'] == 4 and st['moving_other'] == 1
    assert st['drone_pts'] == {'10-20 m': [2]}
    err = sorted(st['angle_err_deg']['10-20 m'])
    assert err[0] == pytest.approx(0.0, abs=1e-3) and err[1] == pytest.approx(2.0, abs=0.05)
    rows = tool.print_radar_report(rep, [0, 10, 20, 30, 40], 0.5, 'test')
    assert rows[0]['moving_non_drone_share'] == pytest.approx(0.25)
    assert rows[0]['pts_median'] == 6.0


def test_velocity_threshold_falls_back(load_tool, tmp_path):
    tool = load_tool('dataset_stats')
    cfg = tmp_path / 'm.py'
    cfg.write_text('model = dict(q=dict(radar_velocity_range=(0.0, 20.0)))\n')
    thr, why = tool.velocity_threshold(str(cfg))
    assert thr == tool.DEFAULT_VEL_THR and 'no positive lower bound' in why
    cfg.write_text('model = dict(q=dict(radar_velocity_range=(0.8, 20.0)))\n')
    assert tool.velocity_threshold(str(cfg))[0] == 0.8
