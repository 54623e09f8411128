"""tools/run_tables.py: seeds' mean ± std, the claim helper, the dry-run commands and the
``--skip-existing`` path on fake UAVMetric reports (nothing trains)."""
import json
import math
import shlex

import pytest

ERRORS = dict(ATE=0.3, ASE=0.2, AOE=1.0, AVE=1.5, AHE=0.25)


def _run(name, seed, m_ap, nds, train_s=60.0, method=None, **over):
    return dict(dict(ERRORS, **over), name=name, config=f'cfg/{name}.py', seed=seed,
                method=method or name, modality='Img+Rad', backbone='R-18', mAP=m_ap,
                NDS=nds, train_s=train_s)


def _report(path, method, m_ap, nds, breakdown=None, **over):
    """A fake uav_metric.json with the structure UAVMetric writes."""
    overall = dict(ERRORS, mAP=m_ap, NDS=nds, **{'AP@0.5m': 0.0, 'AP@1m': m_ap},
                   num_samples=10, num_gt=10, num_pred=30, per_class=dict(uav=dict(ap={})))
    overall.update(over)
    report = dict(config=dict(table_row=dict(method=method, modality='Img+Rad',
                                             backbone='R-18')),
                  overall=overall, breakdown=breakdown or dict(lighting={}))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report))
    return path


def test_aggregate_mean_and_sample_std(load_tool):
    tool = load_tool('run_tables')
    runs = [_run('a', 0, 0.10, 0.20, train_s=60.0), _run('a', 1, 0.20, 0.30, train_s=120.0),
            _run('a', 2, 0.30, 0.40, train_s=180.0, ATE=0.6), _run('b', 0, 0.05, 0.1)]
    a, b = tool.aggregate(runs)
    assert (a['name'], a['num_seeds'], a['seeds']) == ('a', 3, [0, 1, 2])
    # mean 0.2, sample std sqrt(((0.1)^2 + 0 + (0.1)^2) / 2) = 0.1
    assert a['mAP']['mean'] == pytest.approx(0.2)
    assert a['mAP']['std'] == pytest.approx(0.1)
    assert a['mAP']['values'] == [0.10, 0.20, 0.30]
    assert a['NDS']['mean'] == pytest.approx(0.3) and a['NDS']['std'] == pytest.approx(0.1)
    # ATE 0.3, 0.3, 0.6: mean 0.4, std sqrt((0.01 + 0.01 + 0.04) / 2)
    assert a['ATE']['mean'] == pytest.approx(0.4)
    assert a['ATE']['std'] == pytest.approx(math.sqrt(0.03))
    assert a['train_min']['mean'] == pytest.approx(2.0)
    assert a['train_min']['std'] == pytest.approx(1.0)
    # one seed: the value, no std
    assert b['num_seeds'] == 1 and b['mAP'] == dict(mean=0.05, std=None, values=[0.05])


def test_claim_holds_or_not(load_tool):
    tool = load_tool('run_tables')
    rows = tool.aggregate([
        _run('a', 0, 0.50, 0.5, method='A'), _run('a', 1, 0.60, 0.5, method='A'),
        _run('b', 0, 0.10, 0.2, method='B'), _run('b', 1, 0.20, 0.2, method='B'),
        _run('c', 0, 0.50, 0.4, method='C')])
    ab = tool.claim(rows, 'A', 'B')
    spread = 2 * math.sqrt(0.005)          # two stds of 0.0707
    assert ab['holds'] is True
    assert ab['diff'] == pytest.approx(0.4) and ab['spread'] == pytest.approx(spread)
    # 0.55 - 0.50 = 0.05 < 0.0707 + 0 (C has one seed): does not hold
    ac = tool.claim(rows, 'A', 'C')
    assert ac['holds'] is False and ac['spread'] == pytest.approx(math.sqrt(0.005))
    assert tool.claim(rows, 'B', 'A')['holds'] is False
    assert tool.claim(rows, 'A', 'B', metric='NDS')['holds'] is True
    with pytest.raises(SystemExit, match="no row named 'D'"):
        tool.claim(rows, 'A', 'D')


def test_markdown_mean_pm_std(load_tool):
    tool = load_tool('run_tables')
    rows = tool.aggregate([_run('a', 0, 0.10, 0.20), _run('a', 1, 0.20, 0.30),
                           _run('b', 3, 0.05, 0.1, ATE=1.4194)])
    claims = [tool.claim(rows, 'a', 'b')]
    md = tool.format_markdown(rows, 'python tools/run_tables.py --seeds 0 1', [0, 1], 'test',
                              claims)
    lines = md.splitlines()
    assert '| Method | Modality | Backbone | seeds | mAP(%) | NDS | ATE | ASE | AOE | AVE | ' \
           'AHE | train min |' in lines
    row_a = next(line for line in lines if line.startswith('| a |'))
    cells = [c.strip() for c in row_a.strip('|').split('|')]
    # mAP 15 ± 7.07 %, NDS 25 ± 7.07 %, errors equal over seeds: std 0
    assert cells == ['a', 'Img+Rad', 'R-18', '2', '15.00 ± 7.07', '25.00 ± 7.07',
                     '0.300 ± 0.000', '0.200 ± 0.000', '1.000 ± 0.000', '1.500 ± 0.000',
                     '0.250 ± 0.000', '1.0 ± 0.0']
    row_b = next(line for line in lines if line.startswith('| b |'))
    assert [c.strip() for c in row_b.strip('|').split('|')][3:7] == ['1', '5.00', '10.00',
                                                                     '1.419']
    assert any(line.startswith('- a > b on mAP: holds') for line in lines)
    assert 'Command: `python tools/run_tables.py --seeds 0 1`' in lines
    assert 'Seeds: 0, 1' in lines


def test_dry_run_commands(tmp_path, load_tool, capsys, monkeypatch):
    tool = load_tool('run_tables')
    monkeypatch.setattr(tool.subprocess, 'run', _no_subprocess)
    work, data = str(tmp_path / 'w'), str(tmp_path / 'data')
    out = tool.main(['--data-root', data, '--work-dir', work, '--configs', 'cfgs/x.py',
                     'cfgs/y.py', '--names', 'X', 'Y', '--seeds', '0', '3', '--split', 'val',
                     '--cfg-options', 'train_cfg.max_epochs=2', '--mim', 'MIM', '--dry-run'])
    cmds = out['commands']
    assert len(cmds) == 8                  # 2 configs x 2 seeds x (train, test)
    train, test = cmds[2], cmds[3]         # X, seed 3
    roots = [f'{s}_dataloader.dataset.data_root={data}' for s in ('train', 'val', 'test')]
    assert train == ['MIM', 'train', 'mmdet3d', 'cfgs/x.py', '--launcher', 'none',
                     '--work-dir', f'{work}/X/seed3/train', '--cfg-options',
                     'randomness.seed=3', *roots, 'train_cfg.max_epochs=2']
    assert test == ['MIM', 'test', 'mmdet3d', 'cfgs/x.py', '--checkpoint',
                    f'{work}/X/seed3/train/<newest epoch_*.pth>', '--launcher', 'none',
                    '--work-dir', f'{work}/X/seed3/test', '--cfg-options',
                    'randomness.seed=3', *roots,
                    'test_dataloader.dataset.ann_file=uav_infos_val.pkl',
                    'train_cfg.max_epochs=2']
    assert cmds[4][3] == 'cfgs/y.py' and f'{work}/Y/seed0/train' in cmds[4]
    printed = capsys.readouterr().out.splitlines()
    assert [shlex.split(line) for line in printed] == cmds
    assert not (tmp_path / 'w').exists()   # nothing written


def _no_subprocess(*args, **kwargs):
    raise AssertionError(f'no subprocess expected: {args}')


def test_skip_existing_aggregates_without_training(tmp_path, load_tool, monkeypatch):
    tool = load_tool('run_tables')
    monkeypatch.setattr(tool.subprocess, 'run', _no_subprocess)
    work = tmp_path / 'w'
    values = {('srcf', 0): 0.50, ('srcf', 1): 0.60, ('base', 0): 0.10, ('base', 1): 0.12}
    for (name, seed), m_ap in values.items():
        method = 'SRCF-UAV-cpu' if name == 'srcf' else 'SparseBEV-cpu'
        _report(work / name / f'seed{seed}' / 'test' / '20260101_000000' / 'uav_metric.json',
                method, m_ap, m_ap / 2)
    (work / 'srcf' / 'seed0' / 'run.json').write_text(json.dumps(dict(train_s=90.0)))
    md, js = tmp_path / 'out' / 't.md', tmp_path / 'out' / 't.json'
    argv = ['--data-root', 'd', '--work-dir', str(work), '--configs', 'a.py', 'b.py',
            '--names', 'srcf', 'base', '--seeds', '0', '1', '--skip-existing',
            '--claims', 'SRCF-UAV-cpu>SparseBEV-cpu', '--json', str(js), '--markdown', str(md)]
    result = tool.main(argv)
    assert [(r['name'], r['seed']) for r in result['runs']] == list(values)
    srcf, base = result['rows']
    assert srcf['method'] == 'SRCF-UAV-cpu' and srcf['mAP']['mean'] == pytest.approx(0.55)
    assert srcf['train_min']['values'] == [1.5, None]    # seed 1 has no run.json
    assert base['mAP']['std'] == pytest.approx(math.sqrt(0.0002))
    assert result['claims'][0]['holds'] is True
    saved = json.loads(js.read_text())
    assert set(saved) >= {'command', 'split', 'runs', 'rows'} and saved['split'] == 'test'
    assert saved['command'] == 'python tools/run_tables.py ' + shlex.join(argv)
    text = md.read_text()
    assert '| SRCF-UAV-cpu | Img+Rad | R-18 | 2 | 55.00 ± 7.07 |' in text
    assert 'SRCF-UAV-cpu > SparseBEV-cpu on mAP: holds' in text


def test_report_only_tables_from_what_is_there_and_lists_the_rest(tmp_path, load_tool,
                                                                  monkeypatch, capsys):
    tool = load_tool('run_tables')
    monkeypatch.setattr(tool.subprocess, 'run', _no_subprocess)
    work = tmp_path / 'w'
    for seed, m_ap in ((0, 0.40), (1, 0.50), (2, 0.45)):
        _report(work / 'srcf' / f'seed{seed}' / 'test' / '20260101_000000' / 'uav_metric.json',
                'SRCF-UAV-cpu', m_ap, m_ap / 2)
    _report(work / 'base' / 'seed1' / 'test' / '20260101_000000' / 'uav_metric.json',
            'SparseBEV-cpu', 0.1, 0.05)
    (work / 'base' / 'seed0' / 'train').mkdir(parents=True)       # trained, never tested
    result = tool.main(['--data-root', 'd', '--work-dir', str(work), '--configs', 'a.py',
                        'b.py', '--names', 'srcf', 'base', '--seeds', '0', '1', '2',
                        '--report-only'])
    srcf, base = result['rows']
    assert srcf['num_seeds'] == 3 and srcf['mAP']['mean'] == pytest.approx(0.45)
    assert base['seeds'] == [1] and base['mAP']['std'] is None
    assert result['missing'] == [dict(name='base', config='b.py', seed=0),
                                 dict(name='base', config='b.py', seed=2)]
    out = capsys.readouterr().out
    assert 'missing base seed 0: no uav_metric.json' in out and 'missing base seed 2' in out
    assert json.loads((work / 'run_tables.json').read_text())['missing'][1]['seed'] == 2


def test_failed_call_names_config_seed_and_log(tmp_path, load_tool, monkeypatch):
    tool = load_tool('run_tables')

    def fail(cmd, **kwargs):
        raise tool.subprocess.CalledProcessError(2, cmd)
    monkeypatch.setattr(tool.subprocess, 'run', fail)
    work = tmp_path / 'w'
    with pytest.raises(SystemExit, match=r'a\.py seed 4: `train` failed \(exit 2\), see .*'
                                         r'seed4/train\.log'):
        tool.main(['--data-root', 'd', '--work-dir', str(work), '--configs', 'a.py',
                   '--seeds', '4', '--mim', 'MIM'])


def _setting(m_ap, ahe):
    return dict(mAP=m_ap, ATE=0.3, AVE=1.0, AHE=ahe, num_samples=5, num_gt=5)


def test_table_v_by_drone_and_day_night_over_seeds(tmp_path, load_tool, monkeypatch):
    """Table V from the same runs: each drone type and daytime / night with mean ± std
    over the seeds; the scene and range breakdowns stay out of it."""
    tool = load_tool('run_tables')
    monkeypatch.setattr(tool.subprocess, 'run', _no_subprocess)
    work = tmp_path / 'w'
    for seed, (m350, night) in enumerate([(0.9, 0.4), (0.7, 0.6)]):
        breakdown = dict(drone_model=dict(m350rtk=_setting(m350, 0.2),
                                          mavic3e=_setting(0.5, None)),
                         day_night=dict(daytime=_setting(0.8, 0.1), night=_setting(night, 0.3)),
                         scene=dict(rooftop=_setting(0.1, 0.1)))
        _report(work / 'srcf' / f'seed{seed}' / 'test' / 'uav_metric.json', 'SRCF-UAV-cpu',
                0.5, 0.4, breakdown=breakdown)
    result = tool.main(['--data-root', 'd', '--work-dir', str(work), '--configs', 'a.py',
                        '--names', 'srcf', '--seeds', '0', '1', '--skip-existing'])
    tv = result['rows'][0]['table_v']
    assert list(tv) == ['drone_model/m350rtk', 'drone_model/mavic3e', 'day_night/daytime',
                        'day_night/night']
    assert tv['drone_model/m350rtk']['mAP']['mean'] == pytest.approx(0.8)
    assert tv['drone_model/m350rtk']['mAP']['std'] == pytest.approx(math.sqrt(0.02))
    assert tv['drone_model/mavic3e']['AHE'] == dict(mean=None, std=None, values=[None, None])
    text = (work / 'run_tables.md').read_text()
    assert '| SRCF-UAV-cpu | drone_model/m350rtk | 2 | 80.00 ± 14.14 | 0.300 ± 0.000 | ' \
           '1.000 ± 0.000 | 0.200 ± 0.000 |' in text
    assert '| SRCF-UAV-cpu | day_night/night | 2 | 50.00 ± 14.14 |' in text
    assert 'rooftop' not in text
