"""tools/query_sources.py: per-sample statistics by hand, their summary, and one pass
through a small generated SRCF-UAV."""
import os.path as osp
import sys

import numpy as np
import pytest

sys.path.insert(0, osp.join(osp.dirname(osp.dirname(osp.abspath(__file__))), 'test_models'))

# sources of 5 queries: uniform, radar, radar, proposal, filled
SOURCE = np.array([0, 1, 1, 2, 3])
GT = np.array([0.0, 10.0, 2.0])


def _centres(offsets):
    return GT + np.asarray(offsets, float)


def test_sample_stats_by_hand(load_tool):
    tool = load_tool('query_sources')
    # final centres: query 2 (radar) 0.5 m off and top-scored, query 0 0.2 m off (closest)
    final = _centres([[0.2, 0, 0], [5, 0, 0], [0, 0.5, 0], [0, 3, 0], [9, 9, 0]])
    init = _centres([[8, 0, 0], [1.5, 0, 0], [0, 4, 0], [0, 0, 2.5], [9, 9, 0]])
    s = tool.sample_stats(SOURCE, np.array([0.1, 0.3, 0.9, 0.2, 0.05]), final, init, GT)
    assert s['top_source'] == 1 and s['top_dist'] == pytest.approx(0.5)
    assert s['best_dist'] == pytest.approx(0.2)
    assert s['radar_valid'] == 2 and s['radar_init_dist'] == pytest.approx(1.5)
    assert s['proposal_valid'] == 1 and s['proposal_init_dist'] == pytest.approx(2.5)


def test_summarize_fractions(load_tool):
    tool = load_tool('query_sources')
    stats = [dict(top_source=1, top_dist=0.5, best_dist=0.2, radar_valid=2,
                  radar_init_dist=1.5, proposal_valid=1, proposal_init_dist=2.5),
             dict(top_source=1, top_dist=3.0, best_dist=0.8, radar_valid=4,
                  radar_init_dist=0.4, proposal_valid=0, proposal_init_dist=float('inf')),
             dict(top_source=0, top_dist=1.5, best_dist=1.5, radar_valid=0,
                  radar_init_dist=float('inf'), proposal_valid=1, proposal_init_dist=1.0)]
    r = tool.summarize(stats, skipped=2)
    assert r['samples'] == 3 and r['skipped_no_gt'] == 2
    assert r['top_source'] == dict(uniform=1, radar=2, proposal=0, filled=0)
    assert r['top_within_1m'] == pytest.approx(1 / 3)
    assert r['top_within_2m'] == pytest.approx(2 / 3)
    assert r['any_within_1m'] == pytest.approx(2 / 3)
    assert r['top_within_1m_by_source'] == dict(uniform=0.0, radar=0.5)
    assert r['radar_init_within_2m'] == pytest.approx(2 / 3)
    assert r['proposal_init_within_2m'] == pytest.approx(1 / 3)
    assert r['radar_valid_mean'] == pytest.approx(2.0)
    text = tool.format_summary('ckpt', r)
    assert 'radar 2' in text and '2 without a GT drone' in text
    with pytest.raises(SystemExit, match='no sample with a GT drone'):
        tool.summarize([], skipped=4)


def test_model_stats_on_a_generated_model(load_tool):
    import torch
    from _detector_factory import build_model, make_batch, small_model_cfg
    tool = load_tool('query_sources')
    model = build_model(small_model_cfg()).eval()
    inputs, samples = make_batch(seed=0, num_samples=2, empty_radar=())
    batches = []
    for i, ds in enumerate(samples):
        data = dict(inputs=dict(imgs=inputs['imgs'][i:i + 1], points=inputs['points'][i:i + 1]),
                    data_samples=[ds])
        gt = ds.gt_instances_3d.bboxes_3d.gravity_center[0].numpy()
        batches.append((data, gt))
    batches.append((batches[0][0], None))      # a sample without a GT drone: skipped
    with torch.no_grad():
        r = tool.model_stats(model, batches)
    q = model.pts_bbox_head.query_init
    assert r['samples'] == 2 and r['skipped_no_gt'] == 1
    assert sum(r['top_source'].values()) == 2
    assert 0 < r['radar_valid_mean'] <= q.num_radar
    assert 0.0 <= r['top_within_1m'] <= r['top_within_2m'] <= 1.0
    assert r['any_within_1m'] >= r['top_within_1m']


def test_cfg_options_reach_the_config(load_tool):
    tool = load_tool('query_sources')
    args = tool.parse_args(['CFG', 'a.pth', 'b.pth', '--data-root', 'D', '--cfg-options',
                            'model.pts_bbox_head.query_init.heatmap_prior=True'])
    assert args.checkpoints == ['a.pth', 'b.pth'] and args.split == 'val'
    assert args.cfg_options == {'model.pts_bbox_head.query_init.heatmap_prior': True}
