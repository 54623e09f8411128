"""RaCFormerHead through the SRCFUAV detector on generated batches (CPU config, reduced)."""
import copy
import os.path as osp

import pytest
import torch
from _detector_factory import build_model, make_batch, top_box_errors, train_steps
from mmengine.config import Config

ROOT = osp.abspath(osp.join(osp.dirname(__file__), '..', '..'))
CONFIG = osp.join(ROOT, 'configs', 'baselines', 'racformer-cpu_r18_4f_192x512_1e_uav.py')


def small_cfg(dropout=True):
    """The CPU config's model with 6 rays x 3 rings, 2 layers and 2 m BEV cells."""
    model = copy.deepcopy(Config.fromfile(CONFIG).model)
    head = model.pts_bbox_head
    head.view_transform.bev_cell = model.radar_encoder.pillar_size = (2.0, 2.0)
    head.query_init.num_rays, head.query_init.num_rings = 6, 3
    head.decoder.num_layers = 2
    head.decoder.ray_radius = [3.2, 1.2]
    model.img_backbone.zero_init_residual = False   # gradients everywhere at step 0
    if not dropout:
        head.decoder.layer_cfg.dropout = head.decoder.layer_cfg.ffn_drop = 0.0
    return model


def with_dt(inputs, period=0.05, sweeps=4):
    """The generated (x, y, z, rcs, v_r) points plus a dt channel (the config's radar_use_dim
    6): point i in sweep i % 4, dt = -0.05 (i % 4) s."""
    inputs['points'] = [torch.cat([p, -period * (torch.arange(len(p)) % sweeps)[:, None]], 1)
                        for p in inputs['points']]
    return inputs


def test_builds_from_the_cpu_config():
    model = build_model(Config.fromfile(CONFIG).model)
    head = model.pts_bbox_head
    assert type(model).__name__ == 'SRCFUAV'
    assert type(model.radar_encoder).__name__ == 'RadarPillarBEVEncoder'
    assert type(head).__name__ == 'RaCFormerHead' and head.query_init.num_queries == 60
    assert type(head.assigner).__name__ == 'PolarHungarianAssigner3D'
    assert head.decoder.num_layers == 3 and head.decoder.ray_radius == sorted(
        head.decoder.ray_radius, reverse=True)
    assert type(model.radar_encoder.temporal).__name__ == 'RadarConvGRU'


def test_depth_targets_at_the_gt_centre_cell():
    """A drone centred at (2.5, 5, 0.5) in the factory camera (fx = 80, c = (80, 32), 64 x
    160): pixel (120, 24), stride 16 -> cell (1, 7); camera depth 5 m -> LID bin 9 of 32
    over 1..45 m (edges 1 + i (i + 1) / 24: e_9 = 4.75, e_10 = 5.58)."""
    model = build_model(small_cfg())
    inputs, samples = make_batch(seed=0, num_samples=1, empty_radar=(), centre=(2.5, 5.0, 0.5))
    feats, radar, metas = model.extract_feat(with_dt(inputs), samples)
    out = model.pts_bbox_head(feats, radar, metas)
    assert out['depth_logits'].shape == (1, 32, 4, 10) and out['depth_stride'] == (16.0, 16.0)
    tgt = model.pts_bbox_head.depth_targets(out, metas, [s.gt_instances_3d for s in samples])
    assert [int(t) for t in torch.stack(tgt, 1)[0]] == [0, 1, 7, 9]
    assert out['bevs']['radar'].shape == out['bevs']['lss'].shape == (1, 64, 18, 36)


def test_loss_predict_and_gradients():
    model = build_model(small_cfg())
    inputs, samples = make_batch(seed=0, empty_radar=(1,))   # sample 1: no radar point
    with_dt(inputs)
    model.train()
    losses = model(inputs, samples, mode='loss')
    assert {'loss_cls', 'loss_bbox', 'd0.loss_cls', 'd0.loss_bbox', 'loss_depth'} <= set(losses)
    total = sum(v for k, v in losses.items() if 'loss' in k)
    assert torch.isfinite(total)
    total.backward()
    missing = [n for n, p in model.named_parameters()
               if p.requires_grad and (p.grad is None or not p.grad.abs().sum() > 0)]
    assert not missing, missing
    model.eval()
    with torch.no_grad():
        out = model(inputs, samples, mode='predict')
        cls_scores, bbox_preds = model(inputs, samples, mode='tensor')
    assert len(out) == 2 and out[0].pred_instances_3d.bboxes_3d.tensor.shape[-1] == 9
    assert len(cls_scores) == 2 and bbox_preds[-1].shape == (2, 18, 10)


def test_without_radar_encoder():
    cfg = small_cfg()
    cfg.radar_encoder = None
    model = build_model(cfg)
    inputs, samples = make_batch(seed=2)
    losses = model.loss(inputs, samples)
    assert torch.isfinite(sum(losses.values()))


def test_use_radar_bev_false_zeroes_only_the_decoder_radar_branch():
    """``use_radar_bev=False``: the decoder's radar BEV input is None (zeros), the LSS BEV
    (radar-painted) is unchanged, the predictions change, and the radar encoder gets no
    gradient through the decoder's radar branch but still one through the LSS depth net."""
    cfg = small_cfg(dropout=False)
    model = build_model(cfg, seed=0)
    cfg_off = copy.deepcopy(cfg)
    cfg_off.pts_bbox_head.use_radar_bev = False
    off = build_model(cfg_off, seed=0)
    off.load_state_dict(model.state_dict())
    inputs, samples = make_batch(seed=0, empty_radar=())
    with_dt(inputs)
    outs = []
    for m in (model, off):
        m.eval()
        with torch.no_grad():
            feats, radar, metas = m.extract_feat(inputs, samples)
            outs.append(m.pts_bbox_head(feats, radar, metas))
    on_out, off_out = outs
    assert on_out['bevs']['radar'] is not None and off_out['bevs']['radar'] is None
    assert torch.allclose(on_out['bevs']['lss'], off_out['bevs']['lss'])
    assert not torch.allclose(on_out['bbox_preds'][-1], off_out['bbox_preds'][-1])
    off.train()
    losses = off.loss(inputs, samples)
    sum(v for k, v in losses.items() if 'loss' in k).backward()
    bev_convs = [p.grad for n, p in off.radar_encoder.named_parameters()
                 if n.startswith('temporal')]
    assert bev_convs and all(g is None or g.abs().sum() == 0 for g in bev_convs)


@pytest.mark.slow
def test_overfit_one_batch():
    """2 tiny samples (48 x 128, one drone each, radar around it): 120 AdamW steps (lr
    1e-3, x 0.1 for the last 30 %) bring the loss down > 10x and each sample's top-scored
    box within 1 m of its GT centre (measured from seed 0 with the config's query
    denoising: loss 42.8 -> 0.88, top boxes 18.2 / 22.8 m -> 0.09 / 0.07 m in ~40 s CPU
    time on one thread; 150 steps: 0.05 / 0.07 m)."""
    model = build_model(small_cfg(dropout=False), seed=0)
    model.pts_bbox_head.bbox_coder.score_threshold = None
    inputs, samples = make_batch(seed=1, h=48, w=128, empty_radar=())
    with_dt(inputs)
    hist = train_steps(model, inputs, samples, steps=120, lr=1e-3, decay_at=0.7)
    errs = top_box_errors(model, inputs, samples)
    assert min(hist[-5:]) < hist[0] / 10, (hist[0], hist[-5:])
    assert max(errs) < 1.0, errs


def test_denoising_queries_reach_the_racformer_decoder():
    """The config's query denoising (``QueryDenoising``, 10 groups) through RaCFormer's
    forward: the DN losses come per layer and train the class embedding; the matching
    queries' outputs are those without the DN queries (they cannot see them)."""
    model = build_model(small_cfg(dropout=False))
    head = model.pts_bbox_head
    assert head.denoising.num_groups == 10
    inputs, samples = make_batch(seed=0, num_gt=2)
    with_dt(inputs)
    model.train()
    feats, radar, metas = model.extract_feat(inputs, samples)
    gts = [s.gt_instances_3d for s in samples]
    dn = head.denoising(gts, feats[0].device)
    assert dn['query_bbox'].shape == (2, 20, 10) and dn['valid'].all()
    out = head(feats, radar, metas, dn)
    plain = head(feats, radar, metas)
    assert torch.allclose(out['bbox_preds'][-1], plain['bbox_preds'][-1], atol=1e-5)
    losses = head.loss_by_feat(out, metas, gts)
    assert {'dn0.loss_cls', 'dn0.loss_bbox', 'dn1.loss_cls', 'dn1.loss_bbox',
            'loss_depth'} <= set(losses)
    (losses['dn1.loss_cls'] + losses['dn1.loss_bbox']).backward()
    assert head.denoising.embed.weight.grad.abs().sum() > 0
    model.eval()
    assert not any(k.startswith('dn') for k in head.loss(feats, radar, metas, gts))
