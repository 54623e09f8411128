"""The recording -> info-file converter on synthetic recordings (no simulator)."""
import json
import math

import numpy as np
import pytest

pytest.importorskip('pyproj')
import mmengine  # noqa: E402

from srcf_uav.recording import wrap_angle  # noqa: E402
from srcf_uav_converters import uav_converter as uc  # noqa: E402
from srcf_uav_converters.conversion_summary import format_summary  # noqa: E402
from srcf_uav_converters.converter_config import SPLITS, load_config  # noqa: E402
from srcf_uav_converters.drones import get_drone  # noqa: E402
from srcf_uav_converters.key_frames import key_grid, select_history, select_radar  # noqa: E402
from srcf_uav_converters.pose_track import heading_to_yaw  # noqa: E402
from srcf_uav_converters.sample_geometry import (box_to_2d, points_in_box, project,  # noqa: E402
                                                 radar_rcs, radar_to_platform)

try:
    from . import _recording_factory as rf
except ImportError:  # rootdir-style test collection (no package)
    import _recording_factory as rf

QUIET = dict(show_progress=False)


def _cfg(**kw):
    return load_config(options={**QUIET, **kw})


def _convert(src, out, strict=False, **kw):
    return uc.convert(src, out, 'uav', _cfg(**kw), strict=strict, verbose=False)


def _all_samples(out, tag='uav'):
    res = {}
    for s in SPLITS:
        d = mmengine.load(str(out / f'{tag}_infos_{s}.pkl'))
        res[s] = d
    return res


def _by_token(out):
    return {smp['token']: smp for d in _all_samples(out).values() for smp in d['data_list']}


def _accounted(summary):
    for st in summary['recordings']:
        if st['error'] is None:
            assert st['kept'] + sum(st['skipped'].values()) == st['key_candidates'], st
    t = summary['totals']
    assert t['kept'] + sum(t['skipped'].values()) == t['key_candidates']


@pytest.fixture(scope='module')
def converted(tmp_path_factory):
    """One recording, one split block, converted once."""
    tmp = tmp_path_factory.mktemp('conv')
    truth = rf.make_recording(tmp / 'src', rf.FactorySpec(duration_s=3.0))
    out = tmp / 'out'
    summary = _convert(tmp / 'src', out, block_s=100.0, min_blocks_per_split=0)
    return truth, out, summary, _by_token(out)


def test_round_trip_box_pose_velocity(converted):
    truth, out, summary, samples = converted
    _accounted(summary)
    assert len(samples) == 13       # 15 grid points; the first two lack history / radar
    assert summary['recordings'][0]['skipped']['missing_history'] == 1
    assert summary['recordings'][0]['skipped']['missing_radar'] == 1
    l, w, h = get_drone('mavic3e').size_lwh
    for smp in samples.values():
        key_ns = int(smp['token'].rsplit('_', 1)[1])
        pos, vel, yaw = truth.pose([key_ns])
        inst, = smp['instances']
        x, y, z, bl, bw, bh, byaw = inst['bbox_3d']
        assert np.allclose([x, y, z + bh / 2], pos[0], atol=0.01), (inst['bbox_3d'], pos)
        assert (bl, bw, bh) == pytest.approx((l, w, h))
        assert abs(wrap_angle(byaw - yaw[0])) < 1e-3
        assert -math.pi <= byaw < math.pi
        assert np.allclose(inst['velocity'], vel[:2], atol=2e-3)
        assert inst['velocity_z'] == pytest.approx(vel[2], abs=2e-3)
        assert inst['gps_level'] == 5 and inst['bbox_3d_isvalid']
        assert inst['range'] == pytest.approx(np.linalg.norm(pos[0]), abs=0.01)
        assert smp['timestamp'] == pytest.approx(key_ns / 1e9)


@pytest.mark.parametrize('grid_correction', [False, True])
def test_geodesic_log_needs_grid_correction(tmp_path, grid_correction):
    """A real-style log (true-north NED and headings) off the zone's central meridian: the
    grid correction recovers yaw / velocity exactly, the literal contract is ~1 deg off."""
    truth = rf.make_recording(tmp_path / 'src', rf.FactorySpec(log_convention='geodesic'))
    _convert(tmp_path / 'src', tmp_path / 'out', block_s=100.0, min_blocks_per_split=0,
             grid_correction=grid_correction)
    samples = _by_token(tmp_path / 'out')
    assert len(samples) == 13
    yaw_err, vel_err, pos_err = [], [], []
    for smp in samples.values():
        pos, vel, yaw = truth.pose([int(smp['token'].rsplit('_', 1)[1])])
        b = smp['instances'][0]['bbox_3d']
        yaw_err.append(abs(wrap_angle(b[6] - yaw[0])))
        vel_err.append(np.abs(np.array(smp['instances'][0]['velocity']) - vel[:2]).max())
        pos_err.append(np.abs(np.array(b[:3]) + [0, 0, b[5] / 2] - pos[0]).max())
    assert max(pos_err) < 0.01
    if grid_correction:
        assert max(yaw_err) < 1e-3 and max(vel_err) < 2e-3
    else:
        assert 0.005 < min(yaw_err) and max(yaw_err) < 0.05


def test_yaw_crosses_wrap(converted):
    """The factory's yaw turns through +-pi in the recording; the converter follows it."""
    truth, _, _, samples = converted
    yaws = [s['instances'][0]['bbox_3d'][6] for s in samples.values()]
    assert max(yaws) > 3.0 and min(yaws) < -3.0


def test_info_structure(converted):
    truth, out, _, samples = converted
    d = _all_samples(out)
    for s in SPLITS:
        meta = d[s]['metainfo']
        assert meta['dataset'] == 'srcf-uav' and meta['classes'] == ('uav',)
        assert meta['categories'] == {'uav': 0} and meta['info_version'] == '1.0'
        assert meta['converter_cfg']['key_hz'] == 5.0
        assert meta['converter_cfg']['grid_correction'] is True
    smp = next(iter(samples.values()))
    for k in ('sample_idx', 'token', 'recording', 'timestamp', 'scene', 'lighting',
              'drone_model', 'camera_pitch_deg', 'ego2global', 'lidar2ego', 'images',
              'img_sweeps', 'radar', 'instances'):
        assert k in smp, k
    cam = smp['images']['CAM_FRONT']
    assert cam['img_path'].startswith('../src/rec0/camera/')
    assert (out / cam['img_path']).is_file()
    assert (cam['width'], cam['height']) == (64, 48)
    K = np.array(cam['cam2img'])
    assert np.allclose(K, truth.calib.camera.K)
    l2c = np.array(cam['lidar2cam'])
    assert np.allclose(l2c, np.linalg.inv(truth.calib.cam2platform))
    K4 = np.eye(4)
    K4[:3, :3] = K
    assert np.allclose(cam['lidar2img'], K4 @ l2c)
    assert cam['distortion_model'] == 'rational_polynomial' and len(cam['distortion']) == 8
    assert np.allclose(smp['ego2global'], np.eye(4)) and np.allclose(smp['lidar2ego'], np.eye(4))
    inst = smp['instances'][0]
    # centre_2d / depth: the body centre projected with the pinhole model
    c = np.array(inst['bbox_3d'][:3]) + [0, 0, inst['bbox_3d'][5] / 2]
    pc = l2c[:3, :3] @ c + l2c[:3, 3]
    assert inst['depth'] == pytest.approx(pc[2])
    assert np.allclose(inst['center_2d'], (K @ pc)[:2] / pc[2])
    x1, y1, x2, y2 = inst['bbox']
    assert x1 <= inst['center_2d'][0] <= x2 and y1 <= inst['center_2d'][1] <= y2
    assert smp['radar']['num_pts_feats'] == 6
    assert np.allclose(smp['radar']['radar2lidar'], truth.calib.radar2platform)
    idx = [s['sample_idx'] for dd in d.values() for s in dd['data_list']]
    assert sorted(idx) == list(range(len(idx)))
    summ = json.loads((out / 'uav_summary.json').read_text())
    assert summ['totals']['kept'] == len(samples)


def test_history_and_sweeps_newest_first(converted):
    truth, out, _, samples = converted
    for smp in samples.values():
        key_t = smp['images']['CAM_FRONT']['timestamp']
        ts = [key_t] + [f['CAM_FRONT']['timestamp'] for f in smp['img_sweeps']]
        assert len(ts) == 4 and all(a > b for a, b in zip(ts, ts[1:]))
        assert np.allclose(np.diff(ts), -1 / 30, atol=1e-3)
        sw = smp['radar']['sweeps']
        st = [s['timestamp'] for s in sw]
        assert len(sw) == 4 and all(a > b for a, b in zip(st, st[1:])) and st[0] <= key_t
        pts = np.fromfile(out / smp['radar']['points_path'], '<f4').reshape(-1, 6)
        assert len(pts) == sum(s['num_points'] for s in sw)
        assert (pts[:, 5] <= 0).all()
        # stacked newest first: dt blocks in sweep order
        dts = np.concatenate([np.full(s['num_points'], s['timestamp'] - key_t) for s in sw])
        assert np.allclose(pts[:, 5], dts, atol=1e-6)
        for s in sw:
            assert (out / s['data_path']).is_file()


def test_radar_point_on_drone_inside_box(converted):
    truth, out, _, samples = converted
    sp = truth.spec
    for smp in samples.values():
        inst = smp['instances'][0]
        pts = np.fromfile(out / smp['radar']['points_path'], '<f4').reshape(-1, 6)
        newest = pts[pts[:, 5] == 0]
        drone = newest[np.abs(newest[:, 3] - sp.drone_rcs_db) < 1e-3]
        assert len(drone) == 1
        assert points_in_box(drone[:, :3], inst['bbox_3d'], 0.0).all()
        clutter = newest[np.abs(newest[:, 3] - sp.clutter_rcs_db) < 1e-3]
        assert np.allclose(clutter[0, :3], np.array(sp.clutter) + sp.radar_offset, atol=1e-4)
        assert not points_in_box(clutter[:, :3], inst['bbox_3d'], 0.3).any()
        assert 1 <= inst['num_radar_pts'] <= 4


def test_rcs_hand_case():
    pts = np.array([[0, 10, 0, 1.5, 20.0, 5.0],   # range 10: rcs = 20 - 86 + 40
                    [3, 4, 0, -2.0, 10.0, 5.0],   # range 5
                    [0, 0, 0, 0.0, 7.0, 5.0]])    # range 0 -> floor 0.01 m
    rcs = radar_rcs(pts, 86.0, 0.01)
    assert rcs[0] == pytest.approx(-26.0)
    assert rcs[1] == pytest.approx(10 - 86 + 40 * math.log10(5))
    assert rcs[2] == pytest.approx(7 - 86 - 80)
    T = np.eye(4)
    T[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]   # radar turned 90 deg left
    T[:3, 3] = [1, 2, 3]
    out = radar_to_platform(pts, T, -0.1, 86.0, 0.01)
    assert out.shape == (3, 6) and out.dtype == np.float32
    assert np.allclose(out[0, :3], [-10 + 1, 0 + 2, 3])
    assert np.allclose(out[:, 4], pts[:, 3]) and np.allclose(out[:, 5], -0.1)
    assert out[0, 3] == pytest.approx(-26.0)


def test_bbox_2d_hand_case():
    K = np.array([[100.0, 0, 50], [0, 100, 40], [0, 0, 1]])
    c2p = rf.cam2platform(0.0, (0, 0, 0))
    l2c = np.linalg.inv(c2p)
    box = [0.0, 10.0, -0.5, 1.0, 1.0, 1.0, 0.0]    # corners x +-0.5, y 9.5..10.5, z +-0.5
    b = box_to_2d(box, K, l2c, 100, 80, 0.1)
    e = 100 * 0.5 / 9.5
    assert np.allclose(b, [50 - e, 40 - e, 50 + e, 40 + e])
    # rotated by 90 deg: same corners (square footprint)
    assert np.allclose(box_to_2d(box[:6] + [math.pi / 2], K, l2c, 100, 80, 0.1), b)
    # clipped on the right: centre at x = 4.5 -> right edge u = 50 + 100 * 5 / 9.5 > 100
    b2 = box_to_2d([4.5] + box[1:], K, l2c, 100, 80, 0.1)
    assert b2[2] == 100 and b2[0] == pytest.approx(50 + 100 * 4.0 / 10.5)
    uv, depth = project(K, l2c, np.array([[0.0, 10.0, 0.0]]))
    assert np.allclose(uv, [[50, 40]]) and depth[0] == pytest.approx(10)


def test_points_in_box_margin_and_yaw():
    box = [0.0, 0.0, 0.0, 2.0, 1.0, 1.0, math.pi / 2]   # long axis along y
    pts = np.array([[0, 0.9, 0.5], [0.9, 0, 0.5], [0, 0, -0.1], [0, 0, 1.05]])
    assert points_in_box(pts, box, 0.0).tolist() == [True, False, False, False]
    assert points_in_box(pts, box, 0.45).tolist() == [True, True, True, True]


def test_heading_to_yaw_literal_and_grid():
    assert heading_to_yaw([0.0, 90.0, 180.0, 270.0]) == pytest.approx(
        [math.pi / 2, 0.0, -math.pi / 2, -math.pi])
    from srcf_uav_converters.geo import PlatformFrame
    fr = PlatformFrame(22.3, 114.17, 10.0)
    n, e = fr.true_axes_in_grid(1.0)
    assert abs(np.linalg.norm(n) - 1) < 1e-3 and abs(np.dot(n, e)) < 1e-6
    conv = math.atan2(n[1], n[0]) - math.pi / 2
    assert 0.005 < abs(conv) < 0.05        # ~1 deg meridian convergence off the central meridian


def test_assign_blocks():
    r = dict(train=0.7, val=0.15, test=0.15)
    assert sorted(uc.assign_blocks(3, r, 0, 'a')) == ['test', 'train', 'val']
    ten = uc.assign_blocks(10, r, 0, 'a')
    assert (ten.count('train'), ten.count('val'), ten.count('test')) == (7, 2, 1)
    assert uc.assign_blocks(10, r, 0, 'a') == ten          # seeded
    assert len(uc.assign_blocks(2, r, 0, 'a')) == 2
    assert set(uc.assign_blocks(5, dict(train=1.0, val=0.0, test=0.0), 0, 'a')) == {'train'}


def test_key_grid_and_selection():
    cam = 10 ** 9 * 100 + np.round(np.arange(60) * 1e9 / 30).astype(np.int64)
    grid, idx = key_grid(cam, 5.0, 30.0, 0.5)
    assert idx.tolist() == list(range(0, 60, 6))
    hist, msg, _ = select_history(cam, 12, 3, 2, 30.0, 0.5)
    assert hist == [10, 8, 6] and msg is None
    hist, msg, _ = select_history(cam, 4, 3, 2, 30.0, 0.5)
    assert hist is None and 'only 2' in msg
    # one dropped frame at stride 2 (and 3) makes a gap of stride + 1 periods: caught
    for stride in (2, 3):
        dropped = np.delete(cam, 20)
        hist, msg, bad = select_history(dropped, 24, 3, stride, 30.0, 0.5)
        assert hist is None and 'history frame is missing' in msg
    radar = 10 ** 9 * 100 + np.arange(20) * 10 ** 8
    sel, msg = select_radar(radar, int(cam[12]), 4, 0.0, 0.5)
    assert sel == [4, 3, 2, 1]
    sel, msg = select_radar(radar[[0, 1, 2, 4]], int(radar[4]) + 1, 4, 0.0, 0.35)
    assert sel is None and 'old' in msg


@pytest.fixture(scope='module')
def multi(tmp_path_factory):
    """Four recordings (2 scenes x 2 drones x 2 lightings), three blocks each (block mode,
    guard gap ``GUARD_S``)."""
    tmp = tmp_path_factory.mktemp('multi')
    conds = [('playground', 'sunny', 'mavic3e'), ('playground', 'night', 'm350rtk'),
             ('rooftop', 'dusk', 'mavic3e'), ('rooftop', 'cloudy', 'm350rtk')]
    truths = []
    for i, (sc, li, dr) in enumerate(conds):
        truths.append(rf.make_recording(tmp / 'src', rf.FactorySpec(
            name=f'rec{i}', scene=sc, lighting=li, drone_model=dr, duration_s=6.0)))
    out = tmp / 'out'
    summary = _convert(tmp / 'src', out, split_mode='block', block_s=2.0, split_guard_s=GUARD_S)
    return truths, out, summary, _all_samples(out)


GUARD_S = 0.5


def _window(x):
    """A sample's data window (s): oldest history frame / radar sweep .. key / newest sweep."""
    times = [x['timestamp']] + [f['CAM_FRONT']['timestamp'] for f in x['img_sweeps']] \
        + [w['timestamp'] for w in x['radar']['sweeps']]
    return min(times), max(times)


def test_splits_disjoint_and_cover_conditions(multi):
    truths, out, summary, data = multi
    _accounted(summary)
    conds = {(t.spec.scene, t.spec.lighting, t.spec.drone_model) for t in truths}
    tokens = {}
    for s, d in data.items():
        have = {(x['scene'], x['lighting'], x['drone_model']) for x in d['data_list']}
        assert have == conds, s
        for x in d['data_list']:
            assert x['token'] not in tokens
            tokens[x['token']] = s
    assert all(not m for m in summary['missing_conditions'].values())
    assert not any('has no sample' in w for w in summary['warnings'])
    # every time block of a recording belongs to exactly one split, and no sample's window
    # (history + radar) reaches a block of another split
    cfg = _cfg(split_mode='block', block_s=2.0)
    for t in truths:
        span = (int(t.camera_ns[-1]) - int(t.camera_ns[0])) / 1e9
        n = max(1, round(span / cfg.block_s))
        blk = span / n
        owner = {}
        for s, d in data.items():
            for x in d['data_list']:
                if x['recording'] != t.spec.name:
                    continue
                times = [x['timestamp']] + [f['CAM_FRONT']['timestamp'] for f in x['img_sweeps']] \
                    + [w['timestamp'] for w in x['radar']['sweeps']]
                for tt in times:
                    b = min(int(max(tt - t.camera_ns[0] / 1e9, 0) // blk), n - 1)
                    assert owner.setdefault(b, s) == s
        assert len(set(owner.values())) == 3
        st = next(r for r in summary['recordings'] if r['recording'] == t.spec.name)
        assert st['blocks'] == {'train': 1, 'val': 1, 'test': 1}
    assert summary['totals']['skipped']['split_guard'] > 0
    assert summary['splits']['mode'] == 'block' and summary['splits']['guard_s'] == GUARD_S
    assert summary['splits']['all_conditions_in_every_split']
    # the guard gap: no sample's data lies within GUARD_S of a sample of another split
    for t in truths:
        wins = [(s, _window(x)) for s, d in data.items() for x in d['data_list']
                if x['recording'] == t.spec.name]
        for sa, (a0, a1) in wins:
            for sb, (b0, b1) in wins:
                if sa != sb:
                    assert max(b0 - a1, a0 - b1) >= GUARD_S - 1e-6, (sa, sb, a0, a1, b0, b1)
    # summary per split/condition consistent with the infos
    for s, d in data.items():
        assert summary['per_split'][s]['samples'] == len(d['data_list'])


def test_missing_condition_warns(tmp_path):
    rf.make_recording(tmp_path / 'src', rf.FactorySpec(duration_s=3.0))
    summary = _convert(tmp_path / 'src', tmp_path / 'out', block_s=100.0, min_blocks_per_split=0)
    empty = [s for s in SPLITS if summary['per_split'][s]['samples'] == 0]
    assert len(empty) == 2
    assert sum('has no sample' in w for w in summary['warnings']) == 2


def test_cli_and_summary(tmp_path, capsys):
    from srcf_uav_converters import create_data
    rf.make_recording(tmp_path / 'src', rf.FactorySpec(duration_s=3.0))
    out = tmp_path / 'out'
    create_data.main(['uav', '--root-path', str(tmp_path / 'src'), '--out-dir', str(out),
                      '--extra-tag', 'tiny', '--cfg-options', 'block_s=100.0',
                      'min_blocks_per_split=0', 'key_hz=2.5'])
    text = capsys.readouterr().out
    for s in SPLITS:
        assert (out / f'tiny_infos_{s}.pkl').is_file()
    summ = json.loads((out / 'tiny_summary.json').read_text())
    assert summ['recordings'][0]['key_candidates'] == 8     # 2.5 Hz over 3 s
    assert 'samples/s' in text and 'rec0' in text and 'no_hist' in text
    d = mmengine.load(str(out / 'tiny_infos_train.pkl'))
    assert d['metainfo']['converter_cfg']['key_hz'] == 2.5


def test_clock_offset_null_warns(tmp_path):
    rf.make_recording(tmp_path / 'src', rf.FactorySpec(duration_s=3.0, clock_offset_s=None))
    summary = _convert(tmp_path / 'src', tmp_path / 'out', block_s=100.0, min_blocks_per_split=0)
    assert any('clock_offset_s is null' in w for w in summary['warnings'])
    assert summary['totals']['kept'] == 13
    assert 'clock_offset_s is null' in format_summary(summary)


def test_outside_fov_configurable(tmp_path):
    rf.make_recording(tmp_path / 'src', rf.FactorySpec(duration_s=3.0, p0=(0.0, -10.0, 2.0)))
    s1 = _convert(tmp_path / 'src', tmp_path / 'o1', block_s=100.0, min_blocks_per_split=0)
    assert s1['totals']['kept'] == 0 and s1['totals']['skipped']['drone_outside_fov'] == 13
    ex = s1['recordings'][0]['examples']['drone_outside_fov'][0]
    assert 'behind' in ex['message'] and ex['path'].endswith('calib.json')
    s2 = _convert(tmp_path / 'src', tmp_path / 'o2', block_s=100.0, min_blocks_per_split=0,
                  skip_outside_fov=False)
    assert s2['totals']['kept'] == 13


def test_short_recording_still_reaches_every_split(tmp_path):
    """A recording shorter than one block is cut into one block per split by default."""
    rf.make_recording(tmp_path / 'src', rf.FactorySpec(duration_s=6.0))
    _convert(tmp_path / 'src', tmp_path / 'out', split_mode='block', block_s=100.0,
             split_guard_s=0.0)
    d = _all_samples(tmp_path / 'out')
    assert all(len(d[s]['data_list']) > 0 for s in SPLITS)


def test_dataset_stats_tool_counts_what_the_converter_counts(converted, load_tool):
    """tools/dataset_stats.py: per-sweep drone points add up to the instances'
    ``num_radar_pts`` (same box test, the converter's margin by default)."""
    stats = load_tool('dataset_stats')
    truth, out, _, samples = converted
    files = [str(out / f'uav_infos_{s}.pkl') for s in SPLITS]
    pts, pix = stats.collect(files, [0.0, 10.0, 20.0, 40.0])
    insts = [smp['instances'][0] for smp in samples.values()]
    assert sum(len(v) for v in pix.values()) == len(insts)
    assert sum(len(v) for v in pts.values()) == 4 * len(insts)         # one count per sweep
    assert sum(sum(v) for v in pts.values()) == sum(i['num_radar_pts'] for i in insts)
    # a zero margin cannot count more
    tight, _ = stats.collect(files, [0.0, 10.0, 20.0, 40.0], margin=0.0)
    assert sum(sum(v) for v in tight.values()) <= sum(sum(v) for v in pts.values())


def test_rerun_leaves_no_stale_radar_files_and_stamps_are_exact(tmp_path):
    rf.make_recording(tmp_path / 'src', rf.FactorySpec(duration_s=3.0))
    out = tmp_path / 'out'
    _convert(tmp_path / 'src', out, block_s=100.0, min_blocks_per_split=0)
    stale = out / 'uav_radar_points' / 'gone_123.bin'
    stale.write_bytes(b'')
    _convert(tmp_path / 'src', out, block_s=100.0, min_blocks_per_split=0)
    assert not stale.exists()
    samples = _by_token(out)
    files = {p.name for p in (out / 'uav_radar_points').iterdir()}
    assert files == {f'{t}.bin' for t in samples}
    for smp in samples.values():
        # integer ns stamps equal the file names (float seconds cannot hold ns at 1.7e9 s)
        assert smp['timestamp_ns'] == int(smp['token'].rsplit('_', 1)[1])
        cam = smp['images']['CAM_FRONT']
        assert cam['img_path'].endswith(f"/{cam['timestamp_ns']}.jpg")
        for sw in smp['radar']['sweeps']:
            assert sw['data_path'].endswith(f"/{sw['timestamp_ns']}.bin")
