"""Print the paper's Table I (one row per method) and Table V (breakdowns) from the JSON
files UAVMetric writes during `mim test`.

    python tools/results_table.py WORK_DIR_OR_JSON [...] [--breakdown] [--markdown OUT.md]

A directory is searched for its newest ``uav_metric.json``.
"""
import argparse
import glob
import json
import os
import os.path as osp
import sys

from srcf_uav.evaluation.uav_metric import format_breakdown, format_table_i


def find_report(path: str) -> str:
    """``path`` itself, or the newest ``uav_metric.json`` under the directory ``path``."""
    if osp.isfile(path):
        return path
    found = glob.glob(osp.join(path, '**', 'uav_metric.json'), recursive=True)
    if not found:
        raise SystemExit(f'{path}: no uav_metric.json (run `mim test` with UAVMetric first)')
    return max(found, key=os.path.getmtime)


def load_row(path: str) -> dict:
    with open(path) as f:
        report = json.load(f)
    try:
        row = dict(report['config']['table_row'], **report['overall'])
    except KeyError as e:
        raise SystemExit(f'{path}: not a UAVMetric report (missing {e})') from None
    return dict(row, breakdown=report.get('breakdown', {}), path=path)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('reports', nargs='+', help='uav_metric.json files or work dirs')
    p.add_argument('--breakdown', action='store_true', help='also print Table V per method')
    p.add_argument('--markdown', help='also write the tables to this file')
    args = p.parse_args(argv)
    rows = [load_row(find_report(r)) for r in args.reports]
    text = ['Table I (test split)', format_table_i(rows)]
    if args.breakdown:
        for r in rows:
            text += ['', f"Table V breakdown: {r['method']}", format_breakdown(r['breakdown'])]
    out = '\n'.join(text)
    print(out)
    if args.markdown:
        with open(args.markdown, 'w') as f:
            f.write('```\n' + out + '\n```\n')
    return rows


if __name__ == '__main__':
    sys.exit(0 if main() else 1)
