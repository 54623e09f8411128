"""The converter's summary: totals per split, per condition (scene, lighting, drone) and per
skip reason, the coverage check of the splits, the clock offsets (:func:`summarize`), and the
end-of-run table (:func:`format_summary`).
"""
from collections import defaultdict
from typing import Dict, List

from .converter_config import REASONS, RECORDING_REASON, SPLITS


def summarize(stats: List[dict], by_split: Dict[str, list], elapsed: float, cfg) -> dict:
    """Totals per split, per condition and per reason; the coverage check of the splits."""
    totals = {'key_candidates': 0, 'kept': 0, 'skipped': {r: 0 for r in REASONS},
              RECORDING_REASON: 0, 'radar_missing_sweeps': 0}
    issues = defaultdict(int)
    warnings = []
    for st in stats:
        if st['error'] is not None:
            totals[RECORDING_REASON] += 1
            warnings.append(f"{st['recording']}: {RECORDING_REASON}: {st['error']}")
            continue
        totals['key_candidates'] += st['key_candidates']
        totals['kept'] += st['kept']
        totals['radar_missing_sweeps'] += int(st.get('radar_missing_sweeps', 0))
        for r in REASONS:
            totals['skipped'][r] += st['skipped'][r]
        for k, v in st['log_issues'].items():
            issues[k] += v
        warnings.extend(f"{st['recording']}: {w}" for w in st['warnings'])
    per_split = {}
    conds_all = set()
    for s in SPLITS:
        d = {'samples': len(by_split[s]),
             'recordings': len({smp['recording'] for smp in by_split[s]}),
             'scene': defaultdict(int), 'lighting': defaultdict(int),
             'drone_model': defaultdict(int)}
        for smp in by_split[s]:
            for key in ('scene', 'lighting', 'drone_model'):
                d[key][smp[key]] += 1
        per_split[s] = {k: (dict(v) if isinstance(v, defaultdict) else v) for k, v in d.items()}
    for st in stats:
        if st['error'] is None:
            conds_all.add((st['scene'], st['lighting'], st['drone_model']))
    coverage = {}
    ratios = dict(cfg.split_ratios)
    for s in SPLITS:
        if ratios.get(s, 0) <= 0:
            continue
        have = {(d['scene'], d['lighting'], d['drone_model']) for d in by_split[s]}
        missing = sorted(conds_all - have)
        coverage[s] = [list(m) for m in missing]
        for m in missing:
            warnings.append(f'split {s} has no sample of (scene, lighting, drone) = {m}')
    every = not any(coverage.values())
    if not every:
        warnings.append('not every condition (scene, lighting, drone) reaches every split: '
                        + ', '.join(f'{s} lacks {len(m)} of {len(conds_all)}'
                                    for s, m in coverage.items() if m))
    split_info = {'mode': cfg.get('split_mode', 'block'), 'conditions': len(conds_all),
                  'all_conditions_in_every_split': every,
                  'recording_splits': {st['recording']: [st.get('split'), st.get('split_source')]
                                       for st in stats if st.get('split') is not None}}
    if split_info['mode'] == 'block':
        split_info['guard_s'] = float(cfg.get('split_guard_s', 0.0))
    # refused estimates: assumed 0 s, the same drone's median (on_failure='drone_median'),
    # or (on_failure='skip_recording', or no median) the recording skipped
    clock = {'meta': 0, 'estimated': 0, 'drone_median': 0, 'assumed_zero': 0, 'skipped': 0,
             'refused': {},
             'warnings': {}}
    for st in stats:
        c = st.get('clock')
        if c is None or (st['error'] is not None and c['source'] != 'refused'):
            continue
        clock['skipped' if c['source'] == 'refused' else c['source']] += 1
        if c['source'] in ('assumed_zero', 'refused', 'drone_median'):
            clock['refused'][c['status']] = clock['refused'].get(c['status'], 0) + 1
        elif c['source'] == 'estimated':
            for w in c.get('warnings', []):
                reason = w.split(':', 1)[0]          # warnings start with their reason
                clock['warnings'][reason] = clock['warnings'].get(reason, 0) + 1
    totals['clock_offset'] = clock
    n_cand = totals['key_candidates']
    return {'recordings': stats, 'totals': totals, 'per_split': per_split,
            'missing_conditions': coverage, 'splits': split_info,
            'log_issues': dict(issues), 'warnings': warnings,
            'elapsed_s': elapsed,
            'candidates_per_s': n_cand / elapsed if elapsed > 0 else float('nan'),
            'samples_per_s': totals['kept'] / elapsed if elapsed > 0 else float('nan')}


_ABBR = {'missing_image': 'no_img', 'missing_history': 'no_hist', 'missing_radar': 'no_rad',
         'no_valid_pose': 'no_pose', 'split_guard': 'guard', 'drone_outside_fov': 'out_fov',
         'bad_image': 'bad_img', 'bad_radar': 'bad_rad'}


def format_summary(summary: dict) -> str:
    """The end-of-run table as text."""
    cols = ['cam', 'radar', 'log', 'valid', 'cand', 'kept'] + [_ABBR[r] for r in REASONS]
    name_w = max([len('recording')] + [len(s['recording']) for s in summary['recordings']])
    lines = ['', 'Conversion summary (skip columns: ' +
             ', '.join(f'{_ABBR[r]}={r}' for r in REASONS) + ')']
    head = f"{'recording':<{name_w}} " + ' '.join(f'{c:>7}' for c in cols)
    lines += [head, '-' * len(head)]
    for st in summary['recordings']:
        if st['error'] is not None:
            lines.append(f"{st['recording']:<{name_w}} {RECORDING_REASON}: {st['error']}")
            continue
        vals = [st['camera_frames'], st['radar_sweeps'], st['log_rows'], st['valid_log_rows'],
                st['key_candidates'], st['kept']] + [st['skipped'][r] for r in REASONS]
        lines.append(f"{st['recording']:<{name_w}} " + ' '.join(f'{v:>7}' for v in vals))
    t = summary['totals']
    lines.append('-' * len(head))
    lines.append(f"{'total':<{name_w}} " + ' '.join(f'{"":>7}' for _ in range(4)) + ' ' +
                 ' '.join(f'{v:>7}' for v in [t['key_candidates'], t['kept']] +
                          [t['skipped'][r] for r in REASONS]))
    if t[RECORDING_REASON]:
        lines.append(f'{RECORDING_REASON}: {t[RECORDING_REASON]} recording(s) skipped')
    lines.append('')
    lines.append(f"{'split':<6} {'samples':>8} {'recs':>5}  scene / lighting / drone")
    for s, d in summary['per_split'].items():
        desc = '; '.join(', '.join(f'{k}={v}' for k, v in sorted(d[key].items()))
                         for key in ('scene', 'lighting', 'drone_model'))
        lines.append(f"{s:<6} {d['samples']:>8} {d.get('recordings', 0):>5}  {desc}")
    sp = summary.get('splits')
    if sp:
        srcs = defaultdict(int)
        for _split, src in sp['recording_splits'].values():
            srcs[src] += 1
        how = (f"whole recordings ({', '.join(f'{k}={v}' for k, v in sorted(srcs.items()))})"
               if sp['mode'] == 'recording'
               else f"time blocks, guard {sp.get('guard_s', 0.0)} s")
        lines.append(f"split by {how}; every condition ({sp['conditions']}) in every split: "
                     + ('yes' if sp['all_conditions_in_every_split'] else 'NO (see warnings)'))
    if t.get('radar_missing_sweeps'):
        lines.append(f"radar sweeps missing (stamp gaps): {t['radar_missing_sweeps']}")
    for st in summary['recordings']:
        if st.get('log_issues'):
            lines.append(f"log issues {st['recording']}: " + ', '.join(
                f'{k}={v}' for k, v in sorted(st['log_issues'].items())))
    for st in summary['recordings']:
        c = st.get('clock')
        if c is None or c['source'] == 'meta':
            continue
        if c['source'] == 'estimated':
            mt = c['metrics']
            std = c.get('offset_std_s')
            da = mt.get('doppler_agreement')
            lines.append(f"clock {st['recording']}: estimated {c['offset_s']:+.4f} s "
                         f"(+- {'?' if std is None else f'{std:.4f}'} s, confidence "
                         f"{c['confidence']:.2f}, {mt.get('n_associated', 0)}/"
                         f"{mt.get('n_sweeps', 0)} sweeps, Doppler agreement "
                         f"{'n/a' if da is None else f'{da:.2f}'})")
        elif c['source'] == 'drone_median':
            lines.append(f"clock {st['recording']}: drone median {c['offset_s']:+.4f} s "
                         f"(refused: {c['status']})")
        else:
            what = 'skipped' if c['source'] == 'refused' else 'assumed 0 s'
            lines.append(f"clock {st['recording']}: {what} ({c['status']})")
    co = summary['totals'].get('clock_offset')
    if co:
        lines.append(f"clock offsets: meta={co['meta']}, estimated={co['estimated']}, "
                     f"drone_median={co['drone_median']}, assumed_zero={co['assumed_zero']}, "
                     f"skipped={co['skipped']}" + (
                         ' (' + ', '.join(f'{k}={v}' for k, v in sorted(co['refused'].items()))
                         + ')' if co['refused'] else '')
                     + ('; estimates with warnings: ' + ', '.join(
                         f'{k}={v}' for k, v in sorted(co['warnings'].items()))
                        if co.get('warnings') else ''))
    if summary['log_issues']:
        lines.append('log issues total: ' + ', '.join(f'{k}={v}' for k, v in
                                                      sorted(summary['log_issues'].items())))
    for w in summary['warnings']:
        lines.append(f'WARNING: {w}')
    lines.append(f"{t['kept']} samples from {t['key_candidates']} candidates in "
                 f"{summary['elapsed_s']:.2f} s: {summary['samples_per_s']:.1f} samples/s "
                 f"({summary['candidates_per_s']:.1f} candidates/s"
                 + (f", {summary['samples_per_cpu_s']:.1f} samples per CPU-s"
                    if 'samples_per_cpu_s' in summary else '') + ')')
    return '\n'.join(lines)


__all__ = ['summarize', 'format_summary']
