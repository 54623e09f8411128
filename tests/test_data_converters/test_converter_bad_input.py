"""Each kind of bad input gives its counted skip naming the file / field, or, with strict,
the RecordingError naming file, sample and field."""
import json
import os

import numpy as np
import pytest

pytest.importorskip('pyproj')
import mmengine  # noqa: E402

from srcf_uav.recording import RecordingError  # noqa: E402
from srcf_uav_converters import uav_converter as uc  # noqa: E402
from srcf_uav_converters.conversion_summary import format_summary  # noqa: E402
from srcf_uav_converters.converter_config import SPLITS, load_config  # noqa: E402

try:
    from . import _recording_factory as rf
except ImportError:  # rootdir-style test collection (no package)
    import _recording_factory as rf

N_KEYS, N_KEPT = 15, 13     # a 3 s recording: 15 grid points, the first two lack history/radar
K = 5                       # the key frame we break (t = 1.0 s)


def _cfg(**kw):
    # one block (one split) per recording, so that each bad input is the only skip
    return load_config(options=dict(show_progress=False, block_s=100.0, min_blocks_per_split=0,
                                    **kw))


def _make(tmp_path, **spec):
    return rf.make_recording(tmp_path / 'src', rf.FactorySpec(**spec))


def _run(tmp_path, strict=False, out='out', **kw):
    summary = uc.convert(tmp_path / 'src', tmp_path / out, 'uav', _cfg(**kw), strict=strict,
                         verbose=False)
    for st in summary['recordings']:
        if st['error'] is None:
            assert st['kept'] + sum(st['skipped'].values()) == st['key_candidates']
    return summary


def _samples(tmp_path, out='out'):
    res = {}
    for s in SPLITS:
        for smp in mmengine.load(str(tmp_path / out / f'uav_infos_{s}.pkl'))['data_list']:
            res[smp['token']] = smp
    return res


def _token(truth, stamp):
    return f'{truth.spec.name}_{int(stamp)}'


def _rec(summary):
    return summary['recordings'][0]


def _only(summary, reason, n):
    st = _rec(summary)
    assert st['skipped'][reason] == n, st['skipped']
    others = {r: c for r, c in st['skipped'].items()
              if r not in (reason, 'missing_history', 'missing_radar')}
    assert not any(others.values()), others
    return st['examples'][reason]


def _assert_gt(truth, samples, atol=0.01):
    for smp in samples.values():
        ns = int(smp['token'].rsplit('_', 1)[1])
        pos, _, _ = truth.pose([ns])
        b = smp['instances'][0]['bbox_3d']
        assert np.allclose(np.array(b[:3]) + [0, 0, b[5] / 2], pos[0], atol=atol)


# ----------------------------------------------------------------------------- images
def test_corrupt_key_jpeg(tmp_path):
    truth = _make(tmp_path)
    key = rf.key_stamps(truth)[K]
    p = truth.camera_path(key)
    p.write_bytes(p.read_bytes()[:len(p.read_bytes()) // 2])
    ex = _only(_run(tmp_path), 'bad_image', 1)
    assert ex[0]['path'] == str(p) and ex[0]['token'] == _token(truth, key)
    assert 'corrupt JPEG' in ex[0]['message']
    assert _rec(_run(tmp_path))['kept'] == N_KEPT - 1
    with pytest.raises(RecordingError) as e:
        _run(tmp_path, strict=True)
    assert e.value.path == str(p) and e.value.sample == _token(truth, key)
    assert e.value.field == '<file>'


def test_corrupt_history_jpeg(tmp_path):
    truth = _make(tmp_path)
    key = rf.key_stamps(truth)[K]
    i = int(np.searchsorted(truth.camera_ns, key)) - 2
    p = truth.camera_path(truth.camera_ns[i])
    p.write_bytes(b'\xff\xd8garbage\xff\xd9')
    ex = _only(_run(tmp_path), 'bad_image', 1)
    assert ex[0]['path'] == str(p) and ex[0]['token'] == _token(truth, key)


def test_history_jpeg_of_wrong_size(tmp_path):
    """A frame whose size is not the calibration's would be undistorted / projected with
    the wrong intrinsics: a named bad_image."""
    truth = _make(tmp_path)
    key = rf.key_stamps(truth)[K]
    p = truth.camera_path(truth.camera_ns[int(np.searchsorted(truth.camera_ns, key)) - 1])
    p.write_bytes(rf._jpeg_bytes(truth.spec.width // 2, truth.spec.height // 2))
    ex = _only(_run(tmp_path), 'bad_image', 1)
    assert ex[0]['path'] == str(p) and ex[0]['token'] == _token(truth, key)
    assert 'calibration' in ex[0]['message']
    with pytest.raises(RecordingError, match='image is') as e:
        _run(tmp_path, strict=True)
    assert e.value.path == str(p) and e.value.sample == _token(truth, key)


def test_missing_key_jpeg(tmp_path):
    truth = _make(tmp_path)
    key = rf.key_stamps(truth)[K]
    truth.camera_path(key).unlink()
    summary = _run(tmp_path)
    ex = _only(summary, 'missing_image', 1)
    assert ex[0]['path'] == str(truth.root / 'camera') and ex[0]['field'] == 'camera'
    assert str(int(key)) in ex[0]['message']
    assert _rec(summary)['kept'] == N_KEPT - 1


def test_missing_jpeg_file_behind_listing(tmp_path):
    """A listed image that is not a readable file (dangling link) -> bad_image, named."""
    truth = _make(tmp_path)
    key = rf.key_stamps(truth)[K]
    p = truth.camera_path(key)
    p.unlink()
    os.symlink(tmp_path / 'nowhere.jpg', p)
    ex = _only(_run(tmp_path), 'bad_image', 1)
    assert ex[0]['path'] == str(p) and 'image missing' in ex[0]['message']
    with pytest.raises(RecordingError, match='image missing') as e:
        _run(tmp_path, strict=True)
    assert e.value.sample == _token(truth, key)


def test_missing_history_frame(tmp_path):
    truth = _make(tmp_path)
    key = rf.key_stamps(truth)[K]
    i = int(np.searchsorted(truth.camera_ns, key))
    truth.camera_path(truth.camera_ns[i - 1]).unlink()
    summary = _run(tmp_path)
    st = _rec(summary)
    assert st['skipped']['missing_history'] == 2    # the first key + the broken one
    assert st['kept'] == N_KEPT - 1
    ex = [x for x in st['examples']['missing_history'] if x['token'] == _token(truth, key)][0]
    assert ex['path'] == str(truth.camera_path(key)) and ex['field'] == 'img_sweeps'
    assert 'missing' in ex['message']
    # strict with missing_history among the strict reasons: the first offender is raised
    with pytest.raises(RecordingError) as e:
        _run(tmp_path, strict=True, strict_reasons=['missing_history'])
    assert e.value.field == 'img_sweeps' and e.value.sample is not None
    # default strict ignores it (it is a counted skip, not a data error)
    assert _rec(_run(tmp_path, strict=True, out='o2'))['kept'] == N_KEPT - 1


# ----------------------------------------------------------------------------- radar
def _sweep_at(truth, stamp):
    return int(np.searchsorted(truth.radar_ns, stamp))


def test_truncated_radar(tmp_path):
    truth = _make(tmp_path)
    key = rf.key_stamps(truth)[K]
    p = truth.radar_path(truth.radar_ns[_sweep_at(truth, key)])
    p.write_bytes(p.read_bytes()[:-5])
    ex = _only(_run(tmp_path), 'bad_radar', 2)      # the sweep is stacked into two samples
    assert ex[0]['path'] == str(p) and 'truncated' in ex[0]['message']
    with pytest.raises(RecordingError, match='truncated') as e:
        _run(tmp_path, strict=True)
    assert e.value.path == str(p) and e.value.sample == _token(truth, key)


def test_nan_radar(tmp_path):
    truth = _make(tmp_path)
    key = rf.key_stamps(truth)[K]
    p = truth.radar_path(truth.radar_ns[_sweep_at(truth, key)])
    pts = np.fromfile(p, '<f4').reshape(-1, 6)
    pts[0, 1] = np.nan
    p.write_bytes(pts.tobytes())
    ex = _only(_run(tmp_path), 'bad_radar', 2)
    assert ex[0]['path'] == str(p) and ex[0]['field'] == 'y'
    with pytest.raises(RecordingError, match='non-finite') as e:
        _run(tmp_path, strict=True)
    assert e.value.field == 'y' and e.value.sample == _token(truth, key)


def test_empty_radar_sweep_is_kept(tmp_path):
    truth = _make(tmp_path, empty_sweeps=[2 * K])
    key = rf.key_stamps(truth)[K]
    summary = _run(tmp_path)
    assert _rec(summary)['kept'] == N_KEPT
    smp = _samples(tmp_path)[_token(truth, key)]
    sw = smp['radar']['sweeps']
    assert sw[0]['num_points'] == 0 and all(s['num_points'] == 2 for s in sw[1:])
    pts = np.fromfile(tmp_path / 'out' / smp['radar']['points_path'], '<f4').reshape(-1, 6)
    assert len(pts) == 6 and (pts[:, 5] < 0).all()


def test_missing_radar_sweeps(tmp_path):
    truth = _make(tmp_path)
    key = rf.key_stamps(truth)[K]
    j = _sweep_at(truth, key)
    for i in (j - 2, j - 1, j):
        truth.radar_path(truth.radar_ns[i]).unlink()
    ex = _only(_run(tmp_path), 'missing_radar', 3)   # the early key + two with old sweeps
    assert any(x['token'] == _token(truth, key) and 'old' in x['message'] for x in ex)
    assert ex[0]['path'] == str(truth.root / 'radar')


# ----------------------------------------------------------------------------- recording
def _bad_recording(tmp_path, field_part, strict_match):
    summary = _run(tmp_path)
    assert summary['totals']['bad_recording'] == 1
    st = _rec(summary)
    assert st['error'] is not None and field_part in st['error']
    assert st['key_candidates'] == 0 and st['kept'] == 0
    assert any('bad_recording' in w for w in summary['warnings'])
    with pytest.raises(RecordingError, match=strict_match):
        _run(tmp_path, strict=True)
    return st


def test_missing_calib(tmp_path):
    truth = _make(tmp_path)
    (truth.root / 'calib.json').unlink()
    st = _bad_recording(tmp_path, 'calib.json', 'calib.json')
    assert st['error_field'] == '<file>'


def test_malformed_calib_non_rigid(tmp_path):
    truth = _make(tmp_path)
    p = truth.root / 'calib.json'
    d = json.loads(p.read_text())
    d['cam2platform'][0][0] = 2.0
    p.write_text(json.dumps(d))
    st = _bad_recording(tmp_path, 'not a rigid transform', 'cam2platform')
    assert st['error_field'] == 'cam2platform' and st['error_path'] == str(p)


def test_malformed_calib_missing_field(tmp_path):
    truth = _make(tmp_path)
    p = truth.root / 'calib.json'
    d = json.loads(p.read_text())
    del d['camera']['fx']
    p.write_text(json.dumps(d))
    st = _bad_recording(tmp_path, 'camera.fx', 'camera.fx')
    assert st['error_field'] == 'camera.fx'


def test_malformed_meta(tmp_path):
    truth = _make(tmp_path)
    (truth.root / 'meta.json').write_text('{"scene": "playground",')
    _bad_recording(tmp_path, 'malformed JSON', 'meta.json')


def test_missing_flight_log(tmp_path):
    truth = _make(tmp_path)
    (truth.root / 'flight_log.csv').unlink()
    _bad_recording(tmp_path, 'flight log missing', 'flight_log.csv')


def test_one_bad_log_row_keeps_the_recording(tmp_path):
    """An unparseable datetime(utc) cell in one Airdata row: that row is dropped and
    counted as a log issue; the recording and its samples are kept. --strict raises."""
    truth = _make(tmp_path)
    rf.set_csv_cell(truth.root / 'flight_log.csv', 10, 'datetime(utc)', 'not a time')
    summary = _run(tmp_path)
    st = _rec(summary)
    assert st['error'] is None and summary['totals']['bad_recording'] == 0
    assert st['log_issues']['bad_row'] == 1 and st['kept'] == N_KEPT
    assert summary['log_issues']['bad_row'] == 1
    with pytest.raises(RecordingError, match=r'datetime\(utc\): row 11: cannot parse'):
        _run(tmp_path, strict=True)


def test_bad_recording_does_not_stop_others(tmp_path):
    rf.make_recording(tmp_path / 'src', rf.FactorySpec(name='good'))
    bad = rf.make_recording(tmp_path / 'src', rf.FactorySpec(name='bad'))
    (bad.root / 'calib.json').write_text('not json')
    summary = _run(tmp_path)
    assert summary['totals']['bad_recording'] == 1 and summary['totals']['kept'] == N_KEPT


# ----------------------------------------------------------------------------- flight log
def _key_times(truth):
    return truth.rel(rf.key_stamps(truth))


@pytest.mark.parametrize('kind', ['gps_gaps', 'gps_drops'])
def test_gps_gap_or_level_drop(tmp_path, kind):
    truth = _make(tmp_path, **{kind: [(1.0, 2.0)]})
    summary = _run(tmp_path)
    st = _rec(summary)
    t = _key_times(truth)
    lost = (t > 1.0 - 1e-6) & (t < 2.0 + 1e-6)      # no valid row within 0.25 s both sides
    ex = _only(summary, 'no_valid_pose', int(lost.sum()))
    assert ex[0]['path'] == str(truth.root / 'flight_log.csv') and ex[0]['field'] == 'gpslevel'
    kept = set(_samples(tmp_path))
    for tt, ns in zip(t, rf.key_stamps(truth)):
        assert (_token(truth, ns) in kept) == (tt > 0.3 and not (1.0 - 1e-6 < tt < 2.0 + 1e-6))
    if kind == 'gps_drops':
        assert st['valid_log_rows'] == st['log_rows'] - 6     # rows at 1.0 .. 2.0 s
    else:
        assert st['valid_log_rows'] == st['log_rows']
    _assert_gt(truth, _samples(tmp_path))


def test_clock_offset_shifts_gt(tmp_path):
    off = 0.37
    truth = _make(tmp_path, clock_offset_s=off)
    assert _rec(_run(tmp_path))['kept'] == N_KEPT
    right = _samples(tmp_path)
    _assert_gt(truth, right)
    # the same log with a wrong (zero) offset: GT(t) = truth(t - off)
    meta = truth.root / 'meta.json'
    d = json.loads(meta.read_text())
    d['clock_offset_s'] = 0.0
    meta.write_text(json.dumps(d))
    _run(tmp_path, out='o0')
    wrong = _samples(tmp_path, 'o0')
    assert set(wrong) == set(right)
    v = np.array(truth.spec.v)
    for tok, smp in wrong.items():
        shift = np.array(smp['instances'][0]['bbox_3d'][:3]) - right[tok]['instances'][0][
            'bbox_3d'][:3]
        assert np.allclose(shift, -v * off, atol=0.01)


def test_clock_offset_without_overlap(tmp_path):
    _make(tmp_path, clock_offset_s=1000.0, true_offset_s=0.0)
    summary = _run(tmp_path)
    ex = _only(summary, 'no_valid_pose', N_KEPT)
    assert 'clock offset 1000.0' in ex[0]['message']
    assert summary['totals']['kept'] == 0


def test_duplicate_and_unordered_log_rows(tmp_path):
    truth = _make(tmp_path)
    p = truth.root / 'flight_log.csv'
    lines = p.read_text().splitlines()
    lines.insert(11, lines[10])                      # a duplicate stamp
    lines[20], lines[21] = lines[21], lines[20]      # an unordered pair
    p.write_text('\n'.join(lines) + '\n')
    summary = _run(tmp_path)
    st = _rec(summary)
    assert st['log_issues'].get('duplicate_time') == 1
    assert st['log_issues'].get('unordered_time', 0) >= 1
    assert summary['log_issues']['duplicate_time'] == 1
    assert 'duplicate_time=1' in format_summary(summary)
    assert st['kept'] == N_KEPT
    _assert_gt(truth, _samples(tmp_path))


def test_metric_log_units(tmp_path):
    truth = _make(tmp_path, units='metric')
    assert _rec(_run(tmp_path))['kept'] == N_KEPT
    _assert_gt(truth, _samples(tmp_path))
