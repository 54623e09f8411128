"""The recording split (whole recordings per split: tagged or dealt per condition) and radar
sweeps missing from the stamps (a driver that publishes no empty cloud)."""
import json

import pytest

pytest.importorskip('pyproj')
import mmengine  # noqa: E402

from srcf_uav_converters import uav_converter as uc  # noqa: E402
from srcf_uav_converters.conversion_summary import format_summary  # noqa: E402
from srcf_uav_converters.converter_config import SPLITS, load_config  # noqa: E402
from srcf_uav_converters.key_frames import missing_sweeps  # noqa: E402

try:
    from . import _recording_factory as rf
except ImportError:  # rootdir-style test collection (no package)
    import _recording_factory as rf

RATIOS = dict(train=0.7, val=0.15, test=0.15)


def _convert(src, out, **kw):
    cfg = load_config(options=dict(show_progress=False, **kw))
    summary = uc.convert(src, out, 'uav', cfg, verbose=False)
    data = {s: mmengine.load(str(out / f'uav_infos_{s}.pkl'))['data_list'] for s in SPLITS}
    return summary, data


def _tag(root, split):
    p = root / 'meta.json'
    meta = json.loads(p.read_text())
    meta['extra']['split'] = split
    p.write_text(json.dumps(meta))


def _recordings_by_split(data):
    return {s: {x['recording'] for x in d} for s, d in data.items()}


def test_assign_recordings_deals_every_condition_to_every_split():
    conds = [('playground', 'sunny', 'mavic3e'), ('rooftop', 'night', 'm350rtk')]
    recs = [(f'r{c}{i}', cond, None) for c, cond in enumerate(conds) for i in range(5)]
    recs.append(('tagged', conds[0], 'test'))
    a = uc.assign_recordings(recs, RATIOS, 0)
    assert a == uc.assign_recordings(list(reversed(recs)), RATIOS, 0)     # order-free, seeded
    assert a['tagged'] == ('test', 'tag')
    for c, cond in enumerate(conds):
        got = [a[f'r{c}{i}'] for i in range(5)]
        assert {s for s, _ in got} == set(SPLITS)
        assert all(src == 'dealt' for _, src in got)
        assert sum(s == 'train' for s, _ in got) == 3       # 5 x 0.7 -> 3, then 1 + 1
    # without tags the tagged one is dealt too
    assert uc.assign_recordings(recs, RATIOS, 0, use_tags=False)['tagged'][1] == 'dealt'


@pytest.fixture(scope='module')
def split_run(tmp_path_factory):
    """Five recordings: three of condition A (untagged, dealt), one of condition B tagged
    val and one of condition B tagged with an unknown split (dealt alone: one split)."""
    tmp = tmp_path_factory.mktemp('recsplit')
    a = ('playground', 'sunny', 'mavic3e')
    b = ('rooftop', 'dusk', 'm350rtk')
    for i in range(3):
        rf.make_recording(tmp / 'src', rf.FactorySpec(
            name=f'a{i}', scene=a[0], lighting=a[1], drone_model=a[2], duration_s=2.0))
    for name, tag in (('b0', 'val'), ('b1', 'holdout')):
        t = rf.make_recording(tmp / 'src', rf.FactorySpec(
            name=name, scene=b[0], lighting=b[1], drone_model=b[2], duration_s=2.0))
        _tag(t.root, tag)
    summary, data = _convert(tmp / 'src', tmp / 'out')
    return summary, data


def test_recording_split_no_recording_in_two_splits(split_run):
    summary, data = split_run
    by = _recordings_by_split(data)
    for s in SPLITS:
        for o in SPLITS:
            if s != o:
                assert not by[s] & by[o], (s, o)
    assert {'a0', 'a1', 'a2'} <= set().union(*by.values())
    assert 'b0' in by['val']
    assert {r for s in SPLITS for r in by[s] if r.startswith('a')} == {'a0', 'a1', 'a2'}
    assert {s for s in SPLITS if by[s] & {'a0', 'a1', 'a2'}} == set(SPLITS)
    rs = summary['splits']['recording_splits']
    assert rs['b0'] == ['val', 'tag'] and rs['a0'][1] == 'dealt' and rs['b1'][1] == 'dealt'
    assert summary['totals']['skipped']['split_guard'] == 0
    for st in summary['recordings']:
        assert st['kept_per_split'][st['split']] == st['kept']
    assert any("extra.split 'holdout'" in w for w in summary['warnings'])


def test_summary_says_whether_every_condition_reaches_every_split(split_run):
    summary, data = split_run
    sp = summary['splits']
    assert sp['mode'] == 'recording' and sp['conditions'] == 2
    # condition B has two recordings (val + one more): it cannot reach all three splits
    assert not sp['all_conditions_in_every_split']
    assert any('not every condition' in w for w in summary['warnings'])
    text = format_summary(summary)
    assert 'every condition (2) in every split: NO' in text
    assert 'whole recordings (dealt=4, tag=1)' in text
    for s in SPLITS:
        assert summary['per_split'][s]['recordings'] == len({x['recording'] for x in data[s]})


def test_all_conditions_covered_says_yes(tmp_path):
    for i, split in enumerate(SPLITS):
        t = rf.make_recording(tmp_path / 'src', rf.FactorySpec(name=f'r{i}', duration_s=1.5))
        _tag(t.root, split)
    summary, data = _convert(tmp_path / 'src', tmp_path / 'out')
    assert summary['splits']['all_conditions_in_every_split']
    assert 'in every split: yes' in format_summary(summary)
    assert _recordings_by_split(data) == {'train': {'r0'}, 'val': {'r1'}, 'test': {'r2'}}


def test_missing_sweeps_counts_gaps():
    ns = 1_000_000_000
    st = [0, ns // 10, 3 * ns // 10, 4 * ns // 10, 8 * ns // 10]     # 10 Hz: 1 + 3 missing
    assert missing_sweeps(st, 10.0, 1.5) == 4
    assert missing_sweeps(st[:2], 10.0, 1.5) == 0
    assert missing_sweeps([], 10.0, 1.5) == 0


def test_unpublished_sweeps_are_counted_not_lost(tmp_path):
    """Sweeps removed from the recording (the driver published no empty cloud) are counted
    per recording and per sample; samples around one gap are kept, with real dts."""
    truth = rf.make_recording(tmp_path / 'src', rf.FactorySpec(duration_s=3.0))
    gone = [int(truth.radar_ns[k]) for k in (12, 20, 21, 22)]
    for s in gone:
        truth.radar_path(s).unlink()
    summary, data = _convert(tmp_path / 'src', tmp_path / 'out')
    st = summary['recordings'][0]
    assert st['radar_missing_sweeps'] == 4 == summary['totals']['radar_missing_sweeps']
    assert st['radar_sweeps'] == len(truth.radar_ns) - 4
    assert any('4 radar sweep(s) missing' in w for w in summary['warnings'])
    assert 'radar sweeps missing (stamp gaps): 4' in format_summary(summary)
    samples = [x for d in data.values() for x in d]
    assert samples
    used = {int(w['timestamp_ns']) for x in samples for w in x['radar']['sweeps']}
    assert not used & set(gone)
    gap1 = [x for x in samples if x['radar']['missing_sweeps'] == 1]
    assert gap1, 'the single gap is stacked around'
    for x in samples:
        sw = x['radar']['sweeps']
        assert x['radar']['missing_sweeps'] == missing_sweeps(
            [w['timestamp_ns'] for w in reversed(sw)], 10.0, 1.5)
    # the three-sweep gap is too old for the oldest-sweep check: counted as missing_radar
    assert st['skipped']['missing_radar'] > 1
    assert st['kept'] + sum(st['skipped'].values()) == st['key_candidates']


def test_main_job_simulate_settings_reach_every_condition_in_every_split():
    """tools/main_job.sh simulates each split with the small config's split_sizes: every
    (scene, lighting, drone) is simulated in every split (the converter then sends each
    tagged recording to its split, so every condition reaches every split)."""
    import itertools
    from pathlib import Path

    from mmengine.config import Config

    from srcf_uav_converters import simulate
    root = Path(__file__).resolve().parents[2]
    sim = Config.fromfile(str(root / 'configs/simulator/uav_sim_small.py')).to_dict()
    conv = load_config(root / 'configs/converters/uav_small.py')
    job = (root / 'tools/main_job.sh').read_text()
    assert 'for split in train val test' in job and '--split "$split"' in job
    assert conv.split_mode == 'recording' and conv.use_split_tags
    every = set(itertools.product(sim['scene_list'], sim['lighting_list'], sim['drone_list']))
    for split in SPLITS:
        cfg = dict(sim, **sim['split_sizes'][split])
        got = {(c['scene'], c['lighting'], c['drone'])
               for c in (simulate.combination(cfg, i) for i in range(cfg['num_recordings']))}
        assert got == every, split
        # long enough for the clock alignment (its motion and association minimums)
        assert cfg['duration_s'] > conv.clock_align.min_motion_s
    # the offset is hidden (estimated by the converter) and not zero
    assert sim['hide_clock_offset'] and sim['log']['clock_offset_s'] != 0
    # the converter compensates the simulator's driver latencies
    assert conv.sensor_latency_s == dict(camera=sim['camera_latency_s'],
                                         radar=sim['radar_latency_s'])


@pytest.mark.parametrize('name,factor', [('uav_sim_small_x4.py', 4),
                                         ('uav_sim_small_x8.py', 8)])
def test_xn_simulator_config_adds_training_recordings_only(name, factor):
    """uav_sim_small_x4 / _x8.py (the long CPU schedules' data): four / eight times the
    training recordings, the first 16 being uav_sim_small's (same seed, same index), every
    condition four / eight times; val and test exactly uav_sim_small's."""
    import collections
    from pathlib import Path

    from mmengine.config import Config

    from srcf_uav_converters import simulate
    root = Path(__file__).resolve().parents[2]
    small = Config.fromfile(str(root / 'configs/simulator/uav_sim_small.py')).to_dict()
    xn = Config.fromfile(str(root / 'configs/simulator' / name)).to_dict()
    assert xn['split_sizes']['train'] == dict(
        small['split_sizes']['train'], num_recordings=factor * small['split_sizes']['train'][
            'num_recordings'])
    for split in ('val', 'test'):
        assert xn['split_sizes'][split] == small['split_sizes'][split]
    assert {k: v for k, v in xn.items() if k != 'split_sizes'} == \
        {k: v for k, v in small.items() if k != 'split_sizes'}
    cfg = dict(xn, **xn['split_sizes']['train'])
    combos = collections.Counter(
        (c['scene'], c['lighting'], c['drone'])
        for c in (simulate.combination(cfg, i) for i in range(cfg['num_recordings'])))
    assert len(combos) == len(small['scene_list']) * len(small['lighting_list']) * len(
        small['drone_list'])
    assert set(combos.values()) == {factor}     # each (scene, lighting, drone) factor times
