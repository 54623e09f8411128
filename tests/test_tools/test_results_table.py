"""tools/results_table.py: Table I / V from UAVMetric JSON reports, on fixed inputs."""
import json
import os
import time

import pytest

ERRORS = dict(ATE=0.317, ASE=0.298, AOE=1.09, AVE=1.03, AHE=0.212)


def _report(path, method, m_ap, nds, **over):
    overall = dict(mAP=m_ap, NDS=nds, num_samples=10, num_gt=10, num_pred=30, **ERRORS)
    overall.update(over)
    night = dict(overall, mAP=None, num_samples=0, num_gt=0, ATE=None, AVE=None, AHE=None)
    report = dict(config=dict(table_row=dict(method=method, modality='Img+Rad',
                                             backbone='R-18')),
                  overall=overall,
                  breakdown=dict(lighting=dict(sunny=dict(overall, num_samples=7, num_gt=7),
                                               night=night)))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report))
    return path


def test_table_rows_and_percent(tmp_path, load_tool, capsys):
    tool = load_tool('results_table')
    a = _report(tmp_path / 'a' / 'uav_metric.json', 'SRCF-UAV-cpu', 0.83204, 0.61234)
    _report(tmp_path / 'b' / 'uav_metric.json', 'SparseBEV-cpu', 0.0001, 0.039,
            ATE=1.419)
    md = tmp_path / 'tables.md'
    rows = tool.main([str(a), str(tmp_path / 'b'), '--breakdown', '--markdown', str(md)])
    assert [r['method'] for r in rows] == ['SRCF-UAV-cpu', 'SparseBEV-cpu']
    out = capsys.readouterr().out.splitlines()
    row_a = next(line for line in out if line.startswith('SRCF-UAV-cpu'))
    # mAP in percent with 2 decimals, errors with 3, NDS last
    assert row_a.split() == ['SRCF-UAV-cpu', 'Img+Rad', 'R-18', '83.20', '0.317', '0.298',
                             '1.090', '1.030', '0.212', '0.612']
    row_b = next(line for line in out if line.startswith('SparseBEV-cpu'))
    assert row_b.split()[3:5] == ['0.01', '1.419']
    sunny = next(line for line in out if line.strip().startswith('sunny'))
    assert sunny.split() == ['sunny', '7', '7', '83.20', '0.317', '1.030', '0.212']
    night = next(line for line in out if line.strip().startswith('night'))
    assert night.split()[:3] == ['night', '0', '0'] and '83.20' not in night
    text = md.read_text()
    assert text.startswith('```\nTable I') and 'SparseBEV-cpu' in text


def test_newest_report_in_a_work_dir(tmp_path, load_tool):
    tool = load_tool('results_table')
    old = _report(tmp_path / 'run' / '1' / 'uav_metric.json', 'old', 0.1, 0.1)
    new = _report(tmp_path / 'run' / '2' / 'uav_metric.json', 'new', 0.2, 0.2)
    t = time.time()
    os.utime(old, (t - 100, t - 100))
    os.utime(new, (t, t))
    assert tool.find_report(str(tmp_path / 'run')) == str(new)


def test_errors_name_the_file(tmp_path, load_tool):
    tool = load_tool('results_table')
    with pytest.raises(SystemExit, match='no uav_metric.json'):
        tool.find_report(str(tmp_path))
    bad = tmp_path / 'x.json'
    bad.write_text(json.dumps(dict(overall={})))
    with pytest.raises(SystemExit, match=r'x\.json: not a UAVMetric report'):
        tool.load_row(str(bad))
