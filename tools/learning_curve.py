"""A learning-curve figure: validation mAP against training minutes, one line per run, from
mmengine's training logs (and end-of-training test reports).

    python tools/learning_curve.py --run LABEL=WORK_DIR [--run ...] \
        [--point LABEL=MINUTES:UAV_METRIC_JSON_OR_DIR ...] [--metric UAV/mAP] \
        [--out learning_curve.png] [--title TITLE] [--xlabel XLABEL]

``--run`` reads the newest ``*/vis_data/scalars.json`` (else ``*/vis_data/<timestamp>.json``)
under ``WORK_DIR`` (a label given again continues the minutes and iterations of its
previous ``--run``: a run resumed into a new log): JSON lines, training lines with
``iter`` and ``time`` (seconds per iteration, averaged over the logger interval),
validation lines with ``UAV/mAP``. The
training minutes at a validation add up, over the training lines before it, the iterations
since the previous training line (the gap between their ``iter`` values) times ``time``;
validation and data loading outside the iteration time do not count. ``--point`` adds one
point from a ``uav_metric.json`` (or the newest one under a folder), e.g. a run tested only
at its end, at the training minutes given, or at those of a training work dir's log
(``LABEL=WORK_DIR:REPORT``). The figure is written with matplotlib's Agg
backend, and the points are printed as a table.
"""
import argparse
import glob
import json
import os
import os.path as osp
import sys

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, osp.dirname(osp.abspath(__file__)))
from results_table import find_report, load_row  # noqa: E402

DEFAULT_METRIC = 'UAV/mAP'
PERCENT = 100.0
SECONDS_PER_MINUTE = 60.0
DEFAULT_OUT = 'learning_curve.png'
DEFAULT_XLABEL = 'training time (min, 2 CPU cores)'
DEFAULT_YLABEL = 'val mAP (%)'
FIGURE_SIZE = (6.0, 4.0)     # inches
FIGURE_DPI = 120
MINUTE_DECIMALS = 1
PERCENT_DECIMALS = 2


# ---------------------------------------------------------------- log parsing


def parse_lines(lines) -> list:
    """JSON lines (strings, blank ones skipped, or already parsed dicts) -> dicts."""
    out = []
    for line in lines:
        if isinstance(line, dict):
            out.append(line)
        elif line.strip():
            out.append(json.loads(line))
    return out


def is_train_line(d: dict, metric: str = DEFAULT_METRIC) -> bool:
    return 'iter' in d and 'time' in d and metric not in d


def timeline(lines, metric: str = DEFAULT_METRIC, start=(0.0, 0)):
    """Yield ``(training minutes so far, line)`` for each parsed line; a training line's
    own iterations count towards it. ``start``: ``(minutes, iteration)`` where the log
    begins (a run resumed after an earlier log)."""
    minutes, last_iter = start
    for d in parse_lines(lines):
        if is_train_line(d, metric):
            gap = d['iter'] - last_iter
            if gap < 0:             # a new log started in the same file: count from 0
                gap = d['iter']
            minutes += gap * d['time'] / SECONDS_PER_MINUTE
            last_iter = d['iter']
        yield minutes, d


def train_minutes(lines, metric: str = DEFAULT_METRIC) -> float:
    """Total training minutes of the log ``lines``."""
    return log_end(lines, metric)[0]


def log_end(lines, metric: str = DEFAULT_METRIC, start=(0.0, 0)):
    """``(training minutes, last iteration)`` at the end of the log ``lines``."""
    minutes, last_iter = start
    for minutes, d in timeline(lines, metric, start):
        if is_train_line(d, metric):
            last_iter = d['iter']
    return minutes, last_iter


def val_points(lines, metric: str = DEFAULT_METRIC, start=(0.0, 0)) -> list:
    """``[(training minutes, metric * 100), ...]`` at each validation line with ``metric``."""
    return [(m, d[metric] * PERCENT) for m, d in timeline(lines, metric, start)
            if d.get(metric) is not None]


def find_log(work_dir: str) -> str:
    """The newest ``vis_data/scalars.json`` under ``work_dir``, else the newest
    ``vis_data/<timestamp>.json``."""
    for name in ('scalars.json', '*.json'):
        found = glob.glob(osp.join(work_dir, '**', 'vis_data', name), recursive=True)
        if found:
            return max(found, key=os.path.getmtime)
    raise SystemExit(f'{work_dir}: no vis_data/scalars.json (not an mmengine work dir?)')


def read_log(path: str) -> list:
    with open(path) as f:
        return parse_lines(f)


# ---------------------------------------------------------------- arguments


def split_label(spec: str, option: str):
    label, sep, rest = spec.partition('=')
    if not sep or not label or not rest:
        raise SystemExit(f'{option} {spec!r}: expected LABEL=...')
    return label, rest


def report_point(spec: str, metric: str = DEFAULT_METRIC):
    """``LABEL=MINUTES:REPORT`` -> ``(label, minutes, mAP %)`` from the report's
    ``overall`` mAP; MINUTES is a number or a training work dir, whose log's training
    minutes are taken (the point of a run tested only after its last iteration)."""
    label, rest = split_label(spec, '--point')
    minutes, sep, path = rest.partition(':')
    if sep and osp.isdir(minutes):
        minutes = train_minutes(read_log(find_log(minutes)), metric)
    else:
        try:
            minutes = float(minutes)
        except ValueError:
            sep = ''
    if not sep or not path:
        raise SystemExit(f'--point {spec!r}: expected LABEL=MINUTES:UAV_METRIC_JSON_OR_DIR '
                         '(MINUTES a number or a training work dir)')
    m_ap = load_row(find_report(path))['mAP']
    return label, minutes, None if m_ap is None else m_ap * PERCENT


def collect(runs=(), points=(), metric: str = DEFAULT_METRIC) -> dict:
    """``{label: [(minutes, mAP %), ...] sorted by minutes}`` from ``--run`` and
    ``--point`` specs, labels in first-seen order."""
    curves, ends = {}, {}
    for spec in runs:
        label, work_dir = split_label(spec, '--run')
        path = find_log(work_dir)
        lines = read_log(path)
        # a label given again continues its previous log (a resumed run)
        start = ends.get(label, (0.0, 0))
        found = val_points(lines, metric, start)
        ends[label] = log_end(lines, metric, start)
        print(f'{label}: {path} ({len(found)} validation points)')
        curves.setdefault(label, []).extend(found)
    for spec in points:
        label, minutes, value = report_point(spec, metric)
        if value is not None:
            curves.setdefault(label, []).append((minutes, value))
    return {label: sorted(pts) for label, pts in curves.items()}


# ---------------------------------------------------------------- output


def format_points(curves: dict) -> str:
    rows = [('label', 'train min', 'mAP(%)')]
    rows += [(label, f'{m:.{MINUTE_DECIMALS}f}', f'{v:.{PERCENT_DECIMALS}f}')
             for label, pts in curves.items() for m, v in pts]
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return '\n'.join('  '.join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows)


def plot(curves: dict, out: str, title: str = '', xlabel: str = DEFAULT_XLABEL) -> str:
    """One line (with markers) per label; writes ``out``."""
    fig, ax = plt.subplots(figsize=FIGURE_SIZE)
    for label, pts in curves.items():
        if pts:
            ax.plot([m for m, _ in pts], [v for _, v in pts], marker='o', label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(DEFAULT_YLABEL)
    if title:
        ax.set_title(title)
    ax.grid(True, alpha=0.3)
    if any(curves.values()):
        ax.legend()
    os.makedirs(osp.dirname(osp.abspath(out)), exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, dpi=FIGURE_DPI)
    plt.close(fig)
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--run', action='append', default=[], metavar='LABEL=WORK_DIR',
                   help='a training work dir (repeatable)')
    p.add_argument('--point', action='append', default=[],
                   metavar='LABEL=MINUTES:REPORT', help='one point from a uav_metric.json '
                   'or the newest under a folder, at MINUTES or at the training minutes of '
                   'the work dir MINUTES (repeatable)')
    p.add_argument('--metric', default=DEFAULT_METRIC, help='validation key in the log')
    p.add_argument('--out', default=DEFAULT_OUT, help='PNG to write')
    p.add_argument('--title', default='', help='figure title')
    p.add_argument('--xlabel', default=DEFAULT_XLABEL, help='x axis label')
    args = p.parse_args(argv)
    if not args.run and not args.point:
        p.error('give at least one --run or --point')
    curves = collect(args.run, args.point, args.metric)
    print(format_points(curves))
    plot(curves, args.out, args.title, args.xlabel)
    print(f'wrote {args.out}')
    return curves


if __name__ == '__main__':
    main()
