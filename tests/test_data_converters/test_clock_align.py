"""Clock alignment (data_converters/clock_align.py): the drone log's offset recovered from
the radar range against the RTK range, its refusals, and the converter's use of it."""
from pathlib import Path

import mmengine
import numpy as np
import pytest

from srcf_uav.recording import Recording, RecordingError, list_recordings
from srcf_uav_converters import simulate
from srcf_uav_converters import uav_converter as uc
from srcf_uav_converters.clock_align import REFUSALS, WARNINGS, estimate_recording_offset
from srcf_uav_converters.conversion_summary import format_summary
from srcf_uav_converters.converter_config import SPLITS, load_config

try:
    from . import _recording_factory as rf
except ImportError:  # rootdir-style test collection (no package)
    import _recording_factory as rf

ROOT = Path(__file__).resolve().parents[2]
SIM_CONFIG = str(ROOT / 'configs/simulator/uav_sim_small.py')


def _sim_latency():
    """The simulator's driver latencies, as the converter's ``sensor_latency_s``."""
    from mmengine.config import Config
    sim = Config.fromfile(SIM_CONFIG)
    return dict(camera=sim.camera_latency_s, radar=sim.radar_latency_s)


def _cfg(**kw):
    return load_config(options=dict(show_progress=False, **kw))


def _simulate(out, offset, seed=0, duration=20.0, extra=()):
    """One small simulated recording (tiny, slow camera: the radar and the log matter) with
    ``offset`` injected and hidden from meta.json (truth in meta extra)."""
    simulate.main(['--config', SIM_CONFIG, '--out-dir', str(out), '--seed', str(seed),
                   '--num-recordings', '1', '--duration-s', str(duration), '--cfg-options',
                   'image_size=(96,54)', 'camera_fps=5.0', 'hide_clock_offset=True',
                   f'log.clock_offset_s={offset}', *extra])
    return list_recordings(out)[0]


@pytest.mark.parametrize('offset,seed,layout', [
    (-2.0, 0, 'airdata'), (-1.1, 1, 'airdata'), (-0.5, 2, 'dji-log-parser'),
    (0.0, 0, 'airdata'), (0.45, 1, 'flightreader'), (1.3, 2, 'airdata'),
    (2.0, 1, 'flightreader;')])
def test_recovers_injected_offset_within_one_radar_frame(tmp_path, offset, seed, layout):
    # the simulator writes the log in several CSV layouts (`;`: decimal commas)
    opts = [f'log.csv_layout={layout.rstrip(";")}'] + (
        ['log.csv_sep=;', 'log.units=metric'] if layout.endswith(';') else [])
    path = _simulate(tmp_path, offset, seed, extra=opts)
    assert Recording(path).meta.clock_offset_s is None
    head = (Path(path) / 'flight_log.csv').read_text().splitlines()[:2]
    assert (head[0] == 'sep=;') == layout.endswith(';')
    res = estimate_recording_offset(path, _cfg(sensor_latency_s=_sim_latency()))
    radar_period = 1.0 / Recording(path).meta.radar_hz
    assert res.metrics['motion_s'] >= 10.0           # the claim is for >= 10 s of motion
    assert res.ok, (res.status, res.reason)
    assert res.warnings == []
    assert abs(res.offset_s - offset) < radar_period
    assert res.offset_std_s < radar_period
    assert 0.5 < res.confidence <= 1.0
    m = res.metrics
    assert m['doppler_agreement'] > 0.8 and m['peak_ratio'] < 0.5
    assert m['n_associated'] > 0.3 * m['n_sweeps']


def _factory(tmp_path, **kw):
    spec = dict(duration_s=12.0, camera_fps=10.0, clock_offset_s=None, true_offset_s=1.0)
    spec.update(kw)
    return rf.make_recording(tmp_path / 'src', rf.FactorySpec(**spec))


def test_factory_offset_and_refusals(tmp_path):
    truth = _factory(tmp_path / 'moving')
    res = estimate_recording_offset(truth.root, _cfg())
    assert res.ok and abs(res.offset_s - 1.0) < 0.01
    # hovering only: the range does not change
    res = estimate_recording_offset(_factory(tmp_path / 'hover', v=(0.0, 0.0, 0.0),
                                             yaw_rate=0.0).root, _cfg())
    assert res.status == 'hovering' and res.offset_s is None
    assert 'hovers' in res.reason
    # no radar returns at all
    res = estimate_recording_offset(
        _factory(tmp_path / 'empty', empty_sweeps=range(200)).root, _cfg())
    assert res.status == 'no_radar_returns' and '0 point(s)' in res.reason
    # too little motion: 3 s flying straight away from the radar
    res = estimate_recording_offset(_factory(tmp_path / 'short', duration_s=3.0,
                                             v=(0.0, 2.0, 0.0)).root, _cfg())
    assert res.status == 'too_little_motion' and res.metrics['range_std_m'] > 1.0
    # the offset outside the search window
    res = estimate_recording_offset(truth.root, _cfg(**{'clock_align.search_s': 0.5}))
    assert res.status in ('at_search_edge', 'ambiguous_peak')
    assert res.status in REFUSALS


def test_refusals_without_overlap_returns_or_association(tmp_path):
    # every log row below min_gps_level: no pose overlaps the radar span
    res = estimate_recording_offset(_factory(tmp_path / 'nofix', gps_drops=[(-100.0, 100.0)],
                                             drop_level=3).root, _cfg())
    assert res.status == 'no_log_overlap' and res.offset_s is None
    assert '0 valid log row(s)' in res.reason
    # every radar point far from the drone's range band
    far = _factory(tmp_path / 'far')
    for s in far.radar_ns:
        p = far.radar_path(s)
        pts = np.fromfile(p, '<f4').reshape(-1, 6)
        pts[:, :3] = (0.0, 200.0, 0.0)                # 200 m down the boresight
        pts.tofile(p)
    res = estimate_recording_offset(far.root, _cfg())
    assert res.status == 'no_returns_near_track' and 'range band' in res.reason
    # associated sweeps cover less time than min_associated_s (longer than the recording)
    res = estimate_recording_offset(_factory(tmp_path / 'assoc').root,
                                    _cfg(**{'clock_align.min_associated_s': 100.0}))
    assert res.status == 'too_few_associated' and '< 100.0 s' in res.reason
    assert res.metrics['n_associated'] > 0


def test_doppler_unchecked_is_a_warning_or_a_refusal(tmp_path):
    """No sweep slow enough to check (doppler_check_max_mps = 0, no doppler_v_max_mps): ok
    with the warning and a reduced confidence by default, refused when required."""
    truth = _factory(tmp_path)
    base = estimate_recording_offset(truth.root, _cfg())
    assert base.ok and base.warnings == [] and base.metrics['doppler_checked'] > 0
    unchecked = {'clock_align.doppler_check_max_mps': 0.0}
    res = estimate_recording_offset(truth.root, _cfg(**unchecked))
    factor = _cfg()['clock_align']['doppler_unchecked_confidence_factor']
    assert res.ok and res.offset_s == pytest.approx(base.offset_s)
    assert res.metrics['doppler_checked'] == 0
    assert res.metrics['doppler_agreement'] != res.metrics['doppler_agreement']   # NaN
    assert len(res.warnings) == 1 and res.warnings[0].startswith('doppler_unchecked:')
    assert res.warnings[0].split(':')[0] in WARNINGS
    assert res.confidence == pytest.approx((1.0 - res.metrics['peak_ratio']) * factor)
    assert res.confidence < base.confidence
    res = estimate_recording_offset(truth.root, _cfg(**unchecked, **{
        'clock_align.require_doppler_check': True}))
    assert res.status == 'doppler_unchecked' and res.offset_s is None
    assert 'require_doppler_check' in res.reason
    assert abs(res.metrics['rejected_offset_s'] - 1.0) < 0.01
    # the converter reports and counts the warning
    summary = uc.convert(tmp_path / 'src', tmp_path / 'out', 'uav',
                         _cfg(block_s=100.0, min_blocks_per_split=0, **unchecked),
                         verbose=False)
    clock = summary['recordings'][0]['clock']
    assert clock['source'] == 'estimated' and len(clock['warnings']) == 1
    assert clock['warnings'][0].startswith('doppler_unchecked:')
    assert summary['totals']['clock_offset']['warnings'] == {'doppler_unchecked': 1}
    assert any('doppler_unchecked' in w for w in summary['warnings'])
    assert 'estimates with warnings: doppler_unchecked=1' in format_summary(summary)


def test_doppler_wrap_to_the_unambiguous_interval(tmp_path):
    """A radar whose |v_r| aliases beyond doppler_v_max_mps: without the wrap the Doppler
    check fails, with it every sweep is checked and agrees."""
    vmax = 0.8                                   # the factory's range rate reaches ~1.8 m/s
    truth = _factory(tmp_path)
    for s in truth.radar_ns:
        p = truth.radar_path(s)
        pts = np.fromfile(p, '<f4').reshape(-1, 6)
        pts[:, 3] = (pts[:, 3] + vmax) % (2 * vmax) - vmax
        pts.tofile(p)
    tight = {'clock_align.doppler_tol_mps': 0.2}
    res = estimate_recording_offset(truth.root, _cfg(**tight))
    assert res.status == 'doppler_mismatch', (res.status, res.reason)
    res = estimate_recording_offset(truth.root, _cfg(**tight, **{
        'clock_align.doppler_v_max_mps': vmax}))
    assert res.ok and abs(res.offset_s - 1.0) < 0.01 and res.warnings == []
    m = res.metrics
    assert m['doppler_wrapped'] and m['doppler_checked'] > 0.9 * m['n_associated']
    assert m['doppler_agreement'] > 0.95


def test_doppler_cross_check_catches_a_wrong_sign(tmp_path):
    """Radial velocities of the wrong sign disagree with d(range)/dt: refused."""
    truth = _factory(tmp_path)
    for s in truth.radar_ns:
        p = truth.radar_path(s)
        pts = np.fromfile(p, '<f4').reshape(-1, 6)
        pts[:, 3] *= -1
        pts.tofile(p)
    res = estimate_recording_offset(truth.root, _cfg())
    assert res.status == 'doppler_mismatch', (res.status, res.reason)
    assert abs(res.metrics['rejected_offset_s'] - 1.0) < 0.01   # the range still aligned


def _centres(out):
    smp = []
    for s in SPLITS:
        smp += mmengine.load(str(out / f'uav_infos_{s}.pkl'))['data_list']
    return smp


def test_converter_meta_override_wins_and_null_is_estimated(tmp_path):
    # meta says 0 (explicit) while the log really runs 1 s ahead: the user's value is used
    t_meta = _factory(tmp_path / 'a', clock_offset_s=0.0, name='meta')
    t_null = _factory(tmp_path / 'a', clock_offset_s=None, name='null')
    out = tmp_path / 'out'
    summary = uc.convert(tmp_path / 'a' / 'src', out, 'uav', _cfg(block_s=100.0,
                         min_blocks_per_split=0), verbose=False)
    clocks = {st['recording']: st['clock'] for st in summary['recordings']}
    assert clocks['meta'] == {'source': 'meta', 'offset_s': 0.0}
    assert clocks['null']['source'] == 'estimated'
    assert abs(clocks['null']['offset_s'] - 1.0) < 0.01
    assert summary['totals']['clock_offset'] == {'meta': 1, 'estimated': 1, 'drone_median': 0,
                                                 'assumed_zero': 0, 'skipped': 0, 'refused': {},
                                                 'warnings': {}}
    assert 'clock null: estimated +1.00' in format_summary(summary)
    errs = {'meta': [], 'null': []}
    infos = mmengine.load(str(out / 'uav_infos_train.pkl'))
    assert infos['metainfo']['clock_offsets']['null']['source'] == 'estimated'
    for smp in _centres(out):
        t = {'meta': t_meta, 'null': t_null}[smp['recording']]
        pos, _, _ = t.pose([smp['timestamp_ns']])
        box = smp['instances'][0]['bbox_3d']
        c = np.array(box[:3]) + [0, 0, box[5] / 2]
        errs[smp['recording']].append(np.linalg.norm(c - pos[0]))
        assert smp['clock_offset_s'] == pytest.approx(clocks[smp['recording']]['offset_s'])
    assert len(errs['null']) > 10 and max(errs['null']) < 0.03       # boxes match the truth
    assert len(errs['meta']) > 10 and min(errs['meta']) > 1.5        # 1 s x ~2 m/s off


def test_converter_refusal_falls_back_to_zero_and_is_counted(tmp_path):
    _factory(tmp_path, v=(0.0, 0.0, 0.0), yaw_rate=0.0, true_offset_s=None)
    summary = uc.convert(tmp_path / 'src', tmp_path / 'out', 'uav',
                         _cfg(block_s=100.0, min_blocks_per_split=0), verbose=False)
    st = summary['recordings'][0]
    assert st['clock']['source'] == 'assumed_zero' and st['clock']['status'] == 'hovering'
    assert summary['totals']['clock_offset']['refused'] == {'hovering': 1}
    assert any('clock alignment refused (hovering' in w for w in summary['warnings'])
    assert 'assumed_zero=1, skipped=0 (hovering=1)' in format_summary(summary)
    # on_failure='skip_recording': the recording is counted as bad, no sample kept
    skip = _cfg(block_s=100.0, min_blocks_per_split=0,
                **{'clock_align.on_failure': 'skip_recording'})
    summary = uc.convert(tmp_path / 'src', tmp_path / 'out3', 'uav', skip, verbose=False)
    st = summary['recordings'][0]
    assert summary['totals']['bad_recording'] == 1 and st['kept'] == 0
    assert 'field clock_offset_s' in st['error'] and 'hovering' in st['error']
    assert summary['totals']['clock_offset']['skipped'] == 1
    with pytest.raises(RecordingError, match='clock alignment refused'):
        uc.convert(tmp_path / 'src', tmp_path / 'out4', 'uav', skip, strict=True,
                   verbose=False)
    # disabled: no estimate, the old warning
    summary = uc.convert(tmp_path / 'src', tmp_path / 'out2', 'uav',
                         _cfg(block_s=100.0, min_blocks_per_split=0,
                              **{'clock_align.enabled': False}), verbose=False)
    assert summary['recordings'][0]['clock']['status'] == 'disabled'
    assert any('clock alignment is disabled' in w for w in summary['warnings'])


def test_converter_refusal_takes_the_drone_median(tmp_path):
    """on_failure='drone_median': a hovering recording (refused) takes the median of the
    same drone's accepted estimates (three flights, true offset 1 s) and its boxes follow
    the truth; with too few estimates, or another drone model, it is skipped and says why."""
    for i in range(3):
        _factory(tmp_path, name=f'fly{i}', v=(0.5 * i - 0.5, 2.0, 0.0))
    hover = _factory(tmp_path, name='hover', v=(0.0, 0.0, 0.0), yaw_rate=0.0)
    opts = dict(block_s=100.0, min_blocks_per_split=0,
                **{'clock_align.on_failure': 'drone_median'})
    out = tmp_path / 'out'
    summary = uc.convert(tmp_path / 'src', out, 'uav', _cfg(**opts), verbose=False)
    clocks = {st['recording']: st['clock'] for st in summary['recordings']}
    assert clocks['hover']['source'] == 'drone_median'
    assert clocks['hover']['status'] == 'hovering'
    estimates = [clocks[f'fly{i}']['offset_s'] for i in range(3)]
    assert clocks['hover']['offset_s'] == pytest.approx(float(np.median(estimates)))
    assert abs(clocks['hover']['offset_s'] - 1.0) < 0.01
    co = summary['totals']['clock_offset']
    assert (co['estimated'], co['drone_median'], co['skipped']) == (3, 1, 0)
    assert co['refused'] == {'hovering': 1}
    assert 'clock hover: drone median +1.00' in format_summary(summary)
    assert any('took the drone median' in w and 'median of 3 accepted estimates of mavic3e'
               in w for w in summary['warnings'])
    smp = [d for d in _centres(out) if d['recording'] == 'hover']
    assert len(smp) > 10
    for d in smp:
        pos, _, _ = hover.pose([d['timestamp_ns']])
        box = d['instances'][0]['bbox_3d']
        assert np.linalg.norm(np.array(box[:3]) + [0, 0, box[5] / 2] - pos[0]) < 0.03
    # four estimates needed: none formed, the hovering recording is skipped and counted
    summary = uc.convert(tmp_path / 'src', tmp_path / 'out2', 'uav', _cfg(
        **opts, **{'clock_align.median_min_estimates': 4}), verbose=False)
    st = {s['recording']: s for s in summary['recordings']}['hover']
    assert st['kept'] == 0 and summary['totals']['bad_recording'] == 1
    assert 'no drone median: 3 accepted estimate(s) of mavic3e < 4' in st['error']
    assert summary['totals']['clock_offset']['skipped'] == 1


def test_drone_medians_refuses_spread_estimates():
    class _Conv:                   # the stats a RecordingConverter carries after its clock
        def __init__(self, drone, off, source='estimated'):
            self.stats = dict(drone_model=drone, clock=dict(source=source, offset_s=off))
    convs = [_Conv('a', 0.24), _Conv('a', 0.25), _Conv('a', 0.27), _Conv('a', None, 'refused'),
             _Conv('b', 0.1), _Conv('b', 0.5), _Conv('b', 0.9)]
    med = uc.drone_medians(convs, min_estimates=3, max_spread_s=0.02)
    assert med['a'][0] == pytest.approx(0.25) and 'deviation 0.0100 s' in med['a'][1]
    assert med['b'][0] is None and 'spread 0.4000 s' in med['b'][1]
    with pytest.raises(ValueError, match="on_failure: 'guess' not in"):
        uc.clock_on_failure(_cfg(**{'clock_align.on_failure': 'guess'}))


def test_converter_uses_the_estimate_on_a_simulated_recording(tmp_path):
    """Simulated flight, offset hidden: the converter's boxes match sim_truth.npz."""
    offset = 1.3
    path = _simulate(tmp_path / 'rec', offset, seed=2)
    out = tmp_path / 'out'
    summary = uc.convert(tmp_path / 'rec', out, 'uav',
                         _cfg(split_ratios=dict(train=1.0, val=0.0, test=0.0),
                              sensor_latency_s=_sim_latency()), verbose=False)
    clock = summary['recordings'][0]['clock']
    assert clock['source'] == 'estimated' and abs(clock['offset_s'] - offset) < 0.05
    truth = np.load(Path(path) / 'sim_truth.npz')
    errs = []
    for smp in _centres(out):
        i = int(np.flatnonzero(truth['camera_stamp_ns'] == smp['timestamp_ns'])[0])
        box = smp['instances'][0]['bbox_3d']
        c = np.array(box[:3]) + [0, 0, box[5] / 2]
        errs.append(np.linalg.norm(c - truth['position'][i]))
    assert len(errs) > 20
    assert np.median(errs) < 0.05 and max(errs) < 0.15   # truth: at the capture times


def test_unset_radar_latency_is_absorbed_by_the_estimate(tmp_path):
    """Stamps = capture + latency: with the latencies unset the estimate is the offset of
    the radar's stamps (offset - radar latency); set, the capture clock's offset."""
    offset = 0.45
    path = _simulate(tmp_path, offset, seed=1)
    lat = _sim_latency()
    assert lat['radar'] > 0.02
    raw = estimate_recording_offset(path, _cfg())
    comp = estimate_recording_offset(path, _cfg(sensor_latency_s=lat))
    assert raw.ok and comp.ok
    assert abs(comp.offset_s - offset) < 0.01
    assert abs(raw.offset_s - (offset - lat['radar'])) < 0.01
