"""Mutation pass: break guarded code on purpose and check that the test guarding it fails.

    python tools/mutation_check.py [--only NAME ...] [--list]

Each mutation replaces one exact snippet of a source file, runs the named tests with
pytest, and restores the file (also on Ctrl-C). A mutation whose tests still pass is a
test that cannot catch that bug: the script exits non-zero and names it. Nothing is left
changed in the tree; run it on a clean checkout.
"""
import argparse
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PKG = 'projects/SRCF_UAV/srcf_uav'


@dataclass
class Mutation:
    name: str
    path: str          # relative to the repository root
    old: str           # exact snippet, must occur once
    new: str
    tests: tuple       # pytest node ids that must fail with the mutation


GREEDY = '''rows, cols = [], []
        for flat in np.argsort(cost, axis=None):          # MUTATION: greedy matching
            r, c = divmod(int(flat), cost.shape[1])
            if r not in rows and c not in cols:
                rows.append(r)
                cols.append(c)
        rows, cols = np.asarray(rows), np.asarray(cols)'''

MUTATIONS = [
    Mutation('box loss off', f'{PKG}/models/srcf_uav_head.py',
             'loss_bbox = self.loss_bbox(pred[finite]',
             'loss_bbox = 0 * self.loss_bbox(pred[finite]',
             ('tests/test_models/test_srcf_uav_detector.py::test_learns_to_place_boxes',)),
    Mutation('NaN loss zeroed', f'{PKG}/models/srcf_uav_head.py',
             'self._check_finite(losses, metas)',
             'losses = {k: torch.nan_to_num(v) for k, v in losses.items()}',
             ('tests/test_models/test_srcf_uav_head.py::test_non_finite_loss_raises',)),
    Mutation('greedy matching', f'{PKG}/models/hungarian_assigner.py',
             'rows, cols = linear_sum_assignment(cost)', GREEDY,
             ('tests/test_models/test_hungarian_assigner.py::test_beats_greedy',)),
    Mutation('DVA distance term detached', f'{PKG}/models/dva_fusion.py',
             'bias = -self.alpha * dist', 'bias = -self.alpha * dist.detach()',
             ('tests/test_models/test_dva_fusion.py::'
              'test_distance_term_alone_carries_centre_gradient',)),
    Mutation('L1 loss without code weights', f'{PKG}/models/srcf_uav_head.py',
             'weights = bbox_w * self.code_weights.to(bbox_w.dtype)', 'weights = bbox_w',
             ('tests/test_models/test_srcf_uav_head.py::test_loss_values_by_hand',)),
    Mutation('L1 loss not normalised by positives', f'{PKG}/models/srcf_uav_head.py',
             'avg_factor=num_total_pos)', 'avg_factor=1.0)',
             ('tests/test_models/test_srcf_uav_head.py::test_loss_values_by_hand',)),
    Mutation('focal loss normalised twice', f'{PKG}/models/srcf_uav_head.py',
             'loss_cls = self.loss_cls(cls_flat, labels, label_w, avg_factor=cls_avg)',
             'loss_cls = self.loss_cls(cls_flat, labels, label_w, avg_factor=2 * cls_avg)',
             ('tests/test_models/test_srcf_uav_head.py::test_loss_values_by_hand',)),
    Mutation('decoded l / w swapped', f'{PKG}/models/box_coding.py',
             '        l, w, h, yaw, q10[..., VX], q10[..., VY]',
             '        w, l, h, yaw, q10[..., VX], q10[..., VY]',
             ('tests/test_models/test_nms_free_coder.py::test_decode_known_box',)),
    Mutation('devkit box size order (l, w, h)', f'{PKG}/evaluation/uav_detection_eval.py',
             'size=(float(box[4]), float(box[3]), float(box[5]))',
             'size=(float(box[3]), float(box[4]), float(box[5]))',
             ('tests/test_evaluation/test_uav_detection_eval.py::test_plain_box_by_hand',)),
    Mutation('NDS without the mAP weight', f'{PKG}/evaluation/uav_detection_eval.py',
             'return float((map_weight * m_ap + sum(scores))',
             'return float((m_ap + sum(scores))',
             ('tests/test_evaluation/test_uav_metric.py::test_nds_and_group_scores_by_hand',)),
    Mutation('Table I mAP as a fraction', f'{PKG}/evaluation/uav_metric.py',
             "        m_ap = None if r['mAP'] is None else 100 * r['mAP']\n"
             "        lines.append(f\"{r.get('method', '')",
             "        m_ap = r['mAP']\n        lines.append(f\"{r.get('method', '')",
             ('tests/test_tools/test_results_table.py::test_table_rows_and_percent',)),
    Mutation('latency median = upper middle', 'tools/benchmark_latency.py',
             'median_ms=1e3 * statistics.median(lat_s)', 'median_ms=1e3 * sorted(lat_s)[n // 2]',
             ('tests/test_tools/test_benchmark_tools.py::test_latency_summary_mean_median_parts',)),
    Mutation('resume restarts the epoch (slow)', f'{PKG}/engine/resumable_loop.py',
             'if idx >= done:', 'if True:',
             ('tests/test_engine/test_resumable_loop.py::'
              'test_sigkill_mid_epoch_then_resume_matches_uninterrupted',)),
    Mutation('latency ratio inverted', 'tools/benchmark_latency.py',
             'a["mean_ms"] / b["mean_ms"]', 'b["mean_ms"] / a["mean_ms"]',
             ('tests/test_tools/test_benchmark_tools.py::test_table_iii_ratio_and_shares',)),
]


def run(m: Mutation, python: str) -> tuple:
    path = REPO / m.path
    original = path.read_text()
    if original.count(m.old) != 1:
        return 'STALE', f'snippet found {original.count(m.old)} times in {m.path}', 0.0
    t0 = time.time()
    try:
        path.write_text(original.replace(m.old, m.new))
        proc = subprocess.run([python, '-m', 'pytest', '-q', '-x', '-m', 'slow or not slow',
                               *m.tests], cwd=REPO, capture_output=True, text=True)
    finally:
        path.write_text(original)
    tail = (proc.stdout.strip().splitlines() or [''])[-1]
    return ('caught' if proc.returncode != 0 else 'MISSED'), tail, time.time() - t0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--only', nargs='+', help='names (substrings) of mutations to run')
    p.add_argument('--list', action='store_true')
    args = p.parse_args(argv)
    todo = [m for m in MUTATIONS
            if not args.only or any(s in m.name for s in args.only)]
    if args.list:
        for m in todo:
            print(f'{m.name:40s} {m.path}  -> {", ".join(m.tests)}')
        return 0
    # the clean tree must pass first, or "caught" means nothing
    tests = sorted({t for m in todo for t in m.tests})
    base = subprocess.run([sys.executable, '-m', 'pytest', '-q', '-m', 'slow or not slow',
                           *tests], cwd=REPO,
                          capture_output=True, text=True)
    if base.returncode != 0:
        print(base.stdout[-3000:])
        print('the guarding tests fail on the unmutated tree: fix that first')
        return 2
    print('| mutation | file | guarding test | result | pytest says | s |')
    print('|---|---|---|---|---|---|')
    bad = 0
    for m in todo:
        status, tail, dt = run(m, sys.executable)
        bad += status != 'caught'
        print(f'| {m.name} | {m.path} | {" ".join(t.split("::")[-1] for t in m.tests)} '
              f'| {status} | {tail} | {dt:.0f} |', flush=True)
    print(f'{len(todo) - bad} of {len(todo)} mutations caught')
    return 1 if bad else 0


if __name__ == '__main__':
    sys.exit(main())
