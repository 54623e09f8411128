"""Train and test a list of configs with several seeds on one dataset, then write the paper's
table as mean ± std over the seeds (one JSON and one markdown file).

    python tools/run_tables.py --data-root DIR --work-dir DIR --configs CFG [CFG ...] \
        --seeds 0 1 2 [--names NAME ...] [--split test] [--cfg-options k=v ...] \
        [--claims "A>B" ...] [--json OUT.json] [--markdown OUT.md] [--mim MIM] \
        [--dry-run] [--skip-existing] [--report-only]

Each (config, seed) runs ``mim train mmdet3d CFG --launcher none --work-dir
W/<name>/seed<k>/train --cfg-options randomness.seed=<k> <data roots> <extra>`` and then
``mim test`` with the newest ``epoch_*.pth`` into ``W/<name>/seed<k>/test`` on
``uav_infos_<split>.pkl``; the output of each call goes to ``train.log`` / ``test.log``
in ``W/<name>/seed<k>``, and the runner's record (seed, training wall time) to
``run.json`` there. ``<name>`` is the config's file name without ``.py`` unless
``--names`` gives one per config. ``--skip-existing`` reuses a run whose test folder
already holds a ``uav_metric.json``; ``--dry-run`` only prints the commands;
``--report-only`` trains nothing: the tables from the runs already there (a queue stopped
part-way), each missing (config, seed) listed on stdout and in the JSON's ``missing``.

Rows aggregate per config: mean and sample standard deviation (ddof=1; none for one seed)
of mAP, NDS and the five error metrics, the per-seed values and the training minutes.
``--claims "SRCF-UAV-cpu>SparseBEV-cpu"`` (row method names) states whether the first
row's mean mAP exceeds the second's by more than the two standard deviations together.
The JSON (default ``W/run_tables.json``) holds ``command``, ``split``, ``runs`` and
``rows``; the markdown (default ``W/run_tables.md``) Table I, Table V (the same runs'
mAP / ATE / AVE / AHE by drone type and by daytime / night, mean ± std over the seeds),
the claims, the command and the seeds.
"""
import argparse
import glob
import json
import os
import os.path as osp
import shlex
import statistics
import subprocess
import sys
import time

sys.path.insert(0, osp.dirname(osp.abspath(__file__)))
from results_table import find_report, load_row  # noqa: E402

REPO = osp.dirname(osp.dirname(osp.abspath(__file__)))
METRICS = ('mAP', 'NDS', 'ATE', 'ASE', 'AOE', 'AVE', 'AHE')
PERCENT_METRICS = ('mAP', 'NDS')      # printed in percent
PERCENT = 100.0
PERCENT_DECIMALS = 2
ERROR_DECIMALS = 3
MINUTE_DECIMALS = 1
SECONDS_PER_MINUTE = 60.0
TRAIN_MIN = 'train_min'               # the training wall time's key in the rows
REPORT_NAME = 'uav_metric.json'
RUN_RECORD = 'run.json'
DEFAULT_JSON = 'run_tables.json'
DEFAULT_MARKDOWN = 'run_tables.md'
CKPT_GLOB = 'epoch_*.pth'
DRY_RUN_CKPT = '<newest epoch_*.pth>'
TABLE_HEADER = ('Method', 'Modality', 'Backbone', 'seeds', 'mAP(%)', 'NDS', 'ATE', 'ASE',
                'AOE', 'AVE', 'AHE', 'train min')
# Table V: UAVMetric's breakdowns by drone type and by daytime / night (its merged
# breakdown of the lighting), the metrics of the paper's Table V plus AHE
TABLE_V_GROUPS = ('drone_model', 'day_night')
TABLE_V_METRICS = ('mAP', 'ATE', 'AVE', 'AHE')
TABLE_V_HEADER = ('Method', 'Setting', 'seeds', 'mAP(%)', 'ATE', 'AVE', 'AHE')


# ---------------------------------------------------------------- commands


def default_mim() -> str:
    """The ``mim`` beside the running Python (the project's venv)."""
    return osp.join(osp.dirname(sys.executable), 'mim')


def run_name(config: str) -> str:
    """A config's file name without ``.py``."""
    return osp.splitext(osp.basename(config))[0]


def run_dir(work_dir: str, name: str, seed: int) -> str:
    return osp.join(work_dir, name, f'seed{seed}')


def data_options(data_root: str) -> list:
    """``--cfg-options`` pointing the three dataloaders at ``data_root``."""
    return [f'{loader}_dataloader.dataset.data_root={data_root}'
            for loader in ('train', 'val', 'test')]


def train_command(mim, config, folder, seed, data_root, extra=()) -> list:
    return [mim, 'train', 'mmdet3d', config, '--launcher', 'none',
            '--work-dir', osp.join(folder, 'train'), '--cfg-options',
            f'randomness.seed={seed}', *data_options(data_root), *extra]


def test_command(mim, config, checkpoint, folder, seed, data_root, split, extra=()) -> list:
    return [mim, 'test', 'mmdet3d', config, '--checkpoint', checkpoint, '--launcher', 'none',
            '--work-dir', osp.join(folder, 'test'), '--cfg-options',
            f'randomness.seed={seed}', *data_options(data_root),
            f'test_dataloader.dataset.ann_file=uav_infos_{split}.pkl', *extra]


def newest_checkpoint(train_dir: str) -> str:
    found = glob.glob(osp.join(train_dir, CKPT_GLOB))
    if not found:
        raise SystemExit(f'{train_dir}: no {CKPT_GLOB} after training')
    return max(found, key=os.path.getmtime)


def existing_report(folder: str):
    """The newest ``uav_metric.json`` under ``folder``/test, or None."""
    test_dir = osp.join(folder, 'test')
    if not glob.glob(osp.join(test_dir, '**', REPORT_NAME), recursive=True):
        return None
    return find_report(test_dir)


def call_logged(cmd, log_path, what):
    """``subprocess.run(cmd, check=True)`` with stdout and stderr in ``log_path``; a failure
    raises SystemExit naming ``what`` (config and seed) and the log."""
    with open(log_path, 'w') as log:
        try:
            subprocess.run(cmd, check=True, stdout=log, stderr=subprocess.STDOUT)
        except subprocess.CalledProcessError as e:
            raise SystemExit(f'{what}: `{cmd[1]}` failed (exit {e.returncode}), '
                             f'see {log_path}') from None
        except OSError as e:
            raise SystemExit(f'{what}: cannot run {cmd[0]} ({e})') from None


# ---------------------------------------------------------------- runs


def read_record(folder: str) -> dict:
    path = osp.join(folder, RUN_RECORD)
    if not osp.isfile(path):
        return {}
    with open(path) as f:
        return json.load(f)


def table_v_settings(breakdown: dict) -> dict:
    """``{'<group>/<value>': {metric: value}}`` of the Table V groups in a report's
    breakdown (groups the report lacks are left out)."""
    return {f'{group}/{value}': {m: r.get(m) for m in TABLE_V_METRICS}
            for group in TABLE_V_GROUPS for value, r in breakdown.get(group, {}).items()}


def run_entry(name, config, seed, train_s, report) -> dict:
    """One run for the JSON: the Table I row's scalar fields, Table V's settings, seed and
    training time."""
    row = load_row(report)
    scalars = {k: v for k, v in row.items()
               if k not in ('breakdown', 'path') and not isinstance(v, (dict, list))}
    return dict(scalars, name=name, config=config, seed=seed, train_s=train_s, report=report,
                table_v=table_v_settings(row['breakdown']))


def train_and_test(args, name, config, seed, extra) -> dict:
    """Train then test one (config, seed); returns its run entry."""
    folder = run_dir(args.work_dir, name, seed)
    what = f'{config} seed {seed}'
    os.makedirs(folder, exist_ok=True)
    cmd = train_command(args.mim, config, folder, seed, args.data_root, extra)
    start = time.perf_counter()
    call_logged(cmd, osp.join(folder, 'train.log'), what)
    train_s = time.perf_counter() - start
    with open(osp.join(folder, RUN_RECORD), 'w') as f:
        json.dump(dict(name=name, config=config, seed=seed, train_s=train_s,
                       train_command=cmd), f, indent=1)
    ckpt = newest_checkpoint(osp.join(folder, 'train'))
    cmd = test_command(args.mim, config, ckpt, folder, seed, args.data_root, args.split,
                       extra)
    call_logged(cmd, osp.join(folder, 'test.log'), what)
    report = existing_report(folder)
    if report is None:
        raise SystemExit(f'{what}: no {REPORT_NAME} in {folder}/test (is UAVMetric the '
                         f'test evaluator?), see {osp.join(folder, "test.log")}')
    return run_entry(name, config, seed, train_s, report)


def dry_run_commands(args, name, config, seed, extra) -> list:
    folder = run_dir(args.work_dir, name, seed)
    ckpt = osp.join(folder, 'train', DRY_RUN_CKPT)
    return [train_command(args.mim, config, folder, seed, args.data_root, extra),
            test_command(args.mim, config, ckpt, folder, seed, args.data_root, args.split,
                         extra)]


# ---------------------------------------------------------------- aggregation


def mean_std(values) -> dict:
    """Mean and sample std (ddof=1) of the non-None ``values``; std None for one value,
    both None for none."""
    kept = [v for v in values if v is not None]
    mean = statistics.mean(kept) if kept else None
    std = statistics.stdev(kept) if len(kept) > 1 else None
    return dict(mean=mean, std=std, values=list(values))


def aggregate(runs) -> list:
    """One row per run ``name`` (in first-seen order): Table I's labels, the seeds and per
    metric (and ``train_min``) ``{'mean', 'std', 'values'}``."""
    groups = {}
    for r in runs:
        groups.setdefault(r['name'], []).append(r)
    rows = []
    for name, group in groups.items():
        first = group[0]
        row = dict(name=name, config=first.get('config'), method=first.get('method', name),
                   modality=first.get('modality', ''), backbone=first.get('backbone', ''),
                   seeds=[r['seed'] for r in group], num_seeds=len(group))
        for m in METRICS:
            row[m] = mean_std([r.get(m) for r in group])
        row[TRAIN_MIN] = mean_std([None if r.get('train_s') is None
                                   else r['train_s'] / SECONDS_PER_MINUTE for r in group])
        settings = dict.fromkeys(k for r in group for k in r.get('table_v', {}))
        row['table_v'] = {k: {m: mean_std([r.get('table_v', {}).get(k, {}).get(m)
                                           for r in group]) for m in TABLE_V_METRICS}
                          for k in settings}
        rows.append(row)
    return rows


def find_row(rows, method: str) -> dict:
    for r in rows:
        if method in (r['method'], r['name']):
            return r
    raise SystemExit(f'claim: no row named {method!r} (rows: '
                     f'{", ".join(r["method"] for r in rows)})')


def claim(rows, better: str, worse: str, metric: str = 'mAP') -> dict:
    """Whether ``better``'s mean ``metric`` exceeds ``worse``'s by more than the combined
    spread ``std_better + std_worse`` (a single seed's std counts as 0)."""
    a, b = find_row(rows, better)[metric], find_row(rows, worse)[metric]
    if a['mean'] is None or b['mean'] is None:
        raise SystemExit(f'claim {better}>{worse}: {metric} missing')
    diff = a['mean'] - b['mean']
    spread = (a['std'] or 0.0) + (b['std'] or 0.0)
    return dict(better=better, worse=worse, metric=metric, better_mean=a['mean'],
                worse_mean=b['mean'], better_std=a['std'], worse_std=b['std'], diff=diff,
                spread=spread, holds=diff > spread)


def parse_claim(text: str):
    """``"A>B"`` -> ``('A', 'B')``."""
    better, sep, worse = text.partition('>')
    if not sep or not better.strip() or not worse.strip():
        raise SystemExit(f'--claims {text!r}: expected "BETTER>WORSE"')
    return better.strip(), worse.strip()


# ---------------------------------------------------------------- markdown


def metric_scale(metric: str):
    """(factor, decimals) a metric prints with."""
    if metric in PERCENT_METRICS:
        return PERCENT, PERCENT_DECIMALS
    if metric == TRAIN_MIN:
        return 1.0, MINUTE_DECIMALS
    return 1.0, ERROR_DECIMALS


def format_stat(stat: dict, metric: str) -> str:
    """``mean ± std``, just the mean for one seed, ``-`` without a value."""
    if stat['mean'] is None:
        return '-'
    scale, decimals = metric_scale(metric)
    text = f"{stat['mean'] * scale:.{decimals}f}"
    if stat['std'] is not None:
        text += f" ± {stat['std'] * scale:.{decimals}f}"
    return text


def format_claim(c: dict) -> str:
    scale, decimals = metric_scale(c['metric'])
    unit = ' pp' if c['metric'] in PERCENT_METRICS else ''
    verdict = 'holds' if c['holds'] else 'does NOT hold'
    relation = '>' if c['holds'] else '<='
    return (f"- {c['better']} > {c['worse']} on {c['metric']}: {verdict} beyond the seed "
            f"spread (difference {c['diff'] * scale:.{decimals}f}{unit} {relation} "
            f"std sum {c['spread'] * scale:.{decimals}f}{unit})")


def format_markdown(rows, command, seeds, split, claims=()) -> str:
    """Table I, Table V (if the runs have its breakdowns), the claims (if any), the
    command and the seeds."""
    lines = [f'Table I ({split} split, mean ± sample std over seeds)', '',
             '| ' + ' | '.join(TABLE_HEADER) + ' |',
             '|' + '---|' * len(TABLE_HEADER)]
    for r in rows:
        cells = [r['method'], r['modality'], r['backbone'], str(r['num_seeds'])]
        cells += [format_stat(r[m], m) for m in METRICS + (TRAIN_MIN,)]
        lines.append('| ' + ' | '.join(cells) + ' |')
    if any(r.get('table_v') for r in rows):
        lines += ['', f'Table V ({split} split, the same runs: by drone type and daytime / '
                  'night)', '', '| ' + ' | '.join(TABLE_V_HEADER) + ' |',
                  '|' + '---|' * len(TABLE_V_HEADER)]
        for r in rows:
            for setting, stats in r.get('table_v', {}).items():
                num_seeds = sum(v is not None for v in stats['mAP']['values'])
                cells = [r['method'], setting, str(num_seeds)]
                cells += [format_stat(stats[m], m) for m in TABLE_V_METRICS]
                lines.append('| ' + ' | '.join(cells) + ' |')
    if claims:
        lines += ['', 'Claims (mean difference against the sum of the two stds):']
        lines += [format_claim(c) for c in claims]
    lines += ['', f'Command: `{command}`', '',
              f"Seeds: {', '.join(str(s) for s in seeds)}"]
    return '\n'.join(lines) + '\n'


def command_line(argv) -> str:
    """The command that produced the tables, as typed from the repository root."""
    return shlex.join(['python', osp.relpath(osp.abspath(__file__), REPO), *argv])


# ---------------------------------------------------------------- main


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--data-root', required=True, help='converted dataset folder')
    p.add_argument('--work-dir', required=True, help='W: runs go to W/<name>/seed<k>')
    p.add_argument('--configs', nargs='+', required=True, help='model configs')
    p.add_argument('--seeds', nargs='+', type=int, required=True, help='randomness seeds')
    p.add_argument('--names', nargs='+', help='one run name per config (default: file name)')
    p.add_argument('--split', default='test', help='info file tested: uav_infos_<split>.pkl')
    p.add_argument('--cfg-options', nargs='+', default=[], metavar='K=V',
                   help='extra --cfg-options for train and test')
    p.add_argument('--claims', nargs='+', default=[], metavar='A>B',
                   help='state whether row A beats row B on mAP beyond the seed spread')
    p.add_argument('--json', help=f'output JSON (default W/{DEFAULT_JSON})')
    p.add_argument('--markdown', help=f'output markdown (default W/{DEFAULT_MARKDOWN})')
    p.add_argument('--mim', default=default_mim(), help='mim executable (default: beside '
                   'the running Python)')
    p.add_argument('--dry-run', action='store_true', help='print the commands only')
    p.add_argument('--report-only', action='store_true',
                   help='train nothing: tables from the runs already there, missing ones listed')
    p.add_argument('--skip-existing', action='store_true',
                   help='reuse runs whose test folder has a uav_metric.json')
    args = p.parse_args(argv)
    if args.names and len(args.names) != len(args.configs):
        p.error(f'--names: {len(args.names)} names for {len(args.configs)} configs')
    args.names = args.names or [run_name(c) for c in args.configs]
    if len(set(args.names)) != len(args.names):
        p.error(f'run names must differ: {args.names}')
    return args


def write_outputs(args, result, markdown):
    json_path = args.json or osp.join(args.work_dir, DEFAULT_JSON)
    md_path = args.markdown or osp.join(args.work_dir, DEFAULT_MARKDOWN)
    for path in (json_path, md_path):
        os.makedirs(osp.dirname(osp.abspath(path)), exist_ok=True)
    with open(json_path, 'w') as f:
        json.dump(result, f, indent=1)
    with open(md_path, 'w') as f:
        f.write(markdown)
    print(f'wrote {json_path} and {md_path}')


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parse_args(argv)
    command = command_line(argv)
    claims_wanted = [parse_claim(c) for c in args.claims]
    runs, commands, missing = [], [], []
    for name, config in zip(args.names, args.configs):
        for seed in args.seeds:
            folder = run_dir(args.work_dir, name, seed)
            report = (existing_report(folder) if args.skip_existing or args.report_only
                      else None)
            if report is not None:
                print(f'reuse {name} seed {seed}: {report}')
                runs.append(run_entry(name, config, seed,
                                      read_record(folder).get('train_s'), report))
            elif args.report_only:
                print(f'missing {name} seed {seed}: no {REPORT_NAME} under {folder}/test')
                missing.append(dict(name=name, config=config, seed=seed))
            elif args.dry_run:
                commands += dry_run_commands(args, name, config, seed, args.cfg_options)
            else:
                print(f'== {name} seed {seed} -> {folder}', flush=True)
                runs.append(train_and_test(args, name, config, seed, args.cfg_options))
    if args.dry_run:
        for cmd in commands:
            print(shlex.join(cmd))
        return dict(command=command, commands=commands)
    rows = aggregate(runs)
    claims = [claim(rows, better, worse) for better, worse in claims_wanted]
    markdown = format_markdown(rows, command, args.seeds, args.split, claims)
    print(markdown)
    result = dict(command=command, split=args.split, seeds=args.seeds, runs=runs, rows=rows,
                  claims=claims)
    if args.report_only:
        result['missing'] = missing
    write_outputs(args, result, markdown)
    return result


if __name__ == '__main__':
    main()
