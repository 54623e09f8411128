"""tools/learning_curve.py: training minutes and validation points from hand-made mmengine
JSON log lines, test-report points, and the PNG written."""
import json

import pytest

# 3 training lines (logger interval 10, then a last short window of 5 iterations), a
# validation after epoch 1, 2 more training lines, a validation after epoch 2
LINES = [
    json.dumps(dict(lr=1e-4, loss=3.0, time=1.2, data_time=0.1, epoch=1, iter=10, step=10)),
    json.dumps(dict(lr=1e-4, loss=2.0, time=0.6, data_time=0.1, epoch=1, iter=20, step=20)),
    json.dumps(dict(lr=1e-4, loss=1.5, time=2.4, data_time=0.1, epoch=1, iter=25, step=25)),
    json.dumps({'UAV/mAP': 0.05, 'UAV/NDS': 0.1, 'data_time': 0.2, 'time': 9.0, 'step': 1}),
    '',
    json.dumps(dict(lr=1e-4, loss=1.0, time=3.0, data_time=0.1, epoch=2, iter=35, step=35)),
    json.dumps(dict(lr=1e-4, loss=0.9, time=2.0, data_time=0.1, epoch=2, iter=50, step=50)),
    json.dumps({'UAV/mAP': 0.125, 'UAV/NDS': 0.2, 'data_time': 0.2, 'time': 9.0, 'step': 2}),
]
# seconds: 10*1.2 + 10*0.6 + 5*2.4 = 30 (0.5 min) by the first validation, then
# + 10*3.0 + 15*2.0 = 60 -> 90 s (1.5 min); validation lines' time does not count
EPOCH1_MIN, TOTAL_MIN = 0.5, 1.5


def test_train_minutes_and_val_points(load_tool):
    tool = load_tool('learning_curve')
    assert tool.train_minutes(LINES) == pytest.approx(TOTAL_MIN)
    assert tool.train_minutes(LINES[:3]) == pytest.approx(EPOCH1_MIN)
    points = tool.val_points(LINES)
    assert [p[0] for p in points] == pytest.approx([EPOCH1_MIN, TOTAL_MIN])
    assert [p[1] for p in points] == pytest.approx([5.0, 12.5])
    assert tool.val_points(LINES, metric='UAV/NDS')[1][1] == pytest.approx(20.0)
    assert tool.val_points(LINES[:3]) == []
    # already parsed dicts work the same
    assert tool.train_minutes([json.loads(s) for s in LINES if s]) == pytest.approx(TOTAL_MIN)


def _work_dir(root, lines):
    vis = root / '20260101_000000' / 'vis_data'
    vis.mkdir(parents=True)
    (vis / 'scalars.json').write_text('\n'.join(lines) + '\n')
    (vis / '20260101_000000.json').write_text('\n'.join(lines) + '\n')
    return root


def _report(path, m_ap):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(dict(
        config=dict(table_row=dict(method='SparseBEV-cpu', modality='Img', backbone='R-18')),
        overall=dict(mAP=m_ap, NDS=0.1, ATE=1.0, ASE=0.5, AOE=1.5, AVE=2.0, AHE=0.4))))
    return path


def test_figure_from_runs_and_points(tmp_path, load_tool, capsys):
    tool = load_tool('learning_curve')
    run = _work_dir(tmp_path / 'srcf' / 'train', LINES)
    _report(tmp_path / 'base' / 'test' / '20260101_000000' / 'uav_metric.json', 0.031)
    out = tmp_path / 'fig' / 'curve.png'
    curves = tool.main(['--run', f'SRCF-UAV={run}', '--point',
                        f'SparseBEV=12.5:{tmp_path / "base" / "test"}', '--out', str(out),
                        '--title', 'learning curve'])
    assert list(curves) == ['SRCF-UAV', 'SparseBEV']
    assert [v for p in curves['SRCF-UAV'] for v in p] == pytest.approx(
        [EPOCH1_MIN, 5.0, TOTAL_MIN, 12.5])
    assert list(curves['SparseBEV'][0]) == pytest.approx([12.5, 3.1])
    assert out.is_file() and out.stat().st_size > 0
    printed = capsys.readouterr().out.splitlines()
    table = [line.split() for line in printed]
    assert ['SRCF-UAV', '0.5', '5.00'] in table and ['SRCF-UAV', '1.5', '12.50'] in table
    assert ['SparseBEV', '12.5', '3.10'] in table


def test_a_resumed_run_continues_its_first_log(tmp_path, load_tool):
    """--run LABEL twice: the second log (a resume from iteration 25) starts at the first
    log's minutes and counts its first window from iteration 25, not from 0."""
    tool = load_tool('learning_curve')
    first = _work_dir(tmp_path / 'a', LINES[:4])
    second = _work_dir(tmp_path / 'b', LINES[5:])
    curves = tool.collect(runs=[f'run={first}', f'run={second}'])
    assert [p[0] for p in curves['run']] == pytest.approx([EPOCH1_MIN, TOTAL_MIN])
    assert [p[1] for p in curves['run']] == pytest.approx([5.0, 12.5])
    # alone, the second log counts its first window from iteration 0 (35 x 3 s)
    alone = tool.collect(runs=[f'other={second}'])['other']
    assert alone[0][0] == pytest.approx((35 * 3.0 + 15 * 2.0) / 60)


def test_point_at_a_work_dirs_training_minutes(tmp_path, load_tool):
    tool = load_tool('learning_curve')
    run = _work_dir(tmp_path / 'srcf' / 'train', LINES)
    report = _report(tmp_path / 'srcf' / 'test' / 'uav_metric.json', 0.25)
    label, minutes, m_ap = tool.report_point(f'refined={run}:{report}')
    assert (label, minutes, m_ap) == ('refined', pytest.approx(TOTAL_MIN), pytest.approx(25.0))


def test_bad_specs(tmp_path, load_tool):
    tool = load_tool('learning_curve')
    with pytest.raises(SystemExit, match='no vis_data/scalars.json'):
        tool.find_log(str(tmp_path))
    with pytest.raises(SystemExit, match='expected LABEL=MINUTES'):
        tool.report_point('A=notaminute:x.json')
    with pytest.raises(SystemExit, match='expected LABEL='):
        tool.collect(runs=['no-label'])
