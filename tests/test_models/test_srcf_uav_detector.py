"""SRCFUAV end to end on generated batches (CPU config, reduced)."""

import pytest
import torch
from _detector_factory import (CPU_CONFIG, build_model, make_batch, small_model_cfg, top_box_errors,
                               train_steps)
from mmdet3d.structures import Det3DDataSample
from mmengine.runner.amp import autocast


def test_builds_from_cpu_config():
    from mmengine.config import Config
    cfg = Config.fromfile(CPU_CONFIG)
    model = build_model(cfg.model)
    assert model.radar_encoder is not None and model.stop_prev_grad
    assert model.pts_bbox_head.query_init.num_queries == 60
    assert model.pts_bbox_head.decoder.num_layers == 3


def test_loss_predict_and_gradients():
    cfg = small_model_cfg()
    # zero_init_residual would leave the residual branches without gradient at step 0
    cfg.img_backbone.zero_init_residual = False
    model = build_model(cfg)
    inputs, samples = make_batch(seed=0, empty_radar=(1,))   # sample 1: 0 radar points
    assert inputs['points'][1].shape[0] == 0
    model.train()
    losses = model(inputs, samples, mode='loss')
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
    assert len(out) == 2 and all(isinstance(o, Det3DDataSample) for o in out)
    for o in out:
        p = o.pred_instances_3d
        assert {'bboxes_3d', 'scores_3d', 'labels_3d'} <= set(p.keys())
    L = model.pts_bbox_head.decoder.num_layers
    assert len(cls_scores) == len(bbox_preds) == L
    assert bbox_preds[-1].shape[-1] == 10


def test_image_only():
    cfg = small_model_cfg()
    cfg.radar_encoder = None
    qi = cfg.pts_bbox_head.query_init
    qi.num_uniform, qi.num_radar, qi.num_proposal, qi.proposal_head = 40, 0, 0, None
    cfg.pts_bbox_head.decoder.layer_cfg.radar_attn = None
    cfg.pts_bbox_head.decoder.layer_cfg.fusion = None
    cfg.pts_bbox_head.test_cfg.ray_refine = None     # no proposal heatmap to refine with
    model = build_model(cfg)
    inputs, samples = make_batch(seed=2)
    model.train()
    losses = model.loss(inputs, samples)
    assert not any(k.startswith('proposal') for k in losses)
    sum(losses.values()).backward()


def test_stop_prev_grad_history_without_grad_in_eval_mode():
    model = build_model(small_model_cfg())
    inputs, samples = make_batch(seed=3)
    calls = []
    bn = model.img_backbone.norm1         # GroupNorm in the CPU config: .training all the same
    h = model.img_backbone.conv1.register_forward_hook(
        lambda m, i, o: calls.append((o.shape[0], torch.is_grad_enabled(), bn.training)))
    model.train()
    feats, _, _ = model.extract_feat(inputs, samples)
    h.remove()
    # key views (B x 1) with grad, train mode; history (B x 3) without, eval mode
    assert calls == [(2, True, True), (6, False, False)]
    assert model.img_backbone.training and bn.training      # mode restored
    assert feats[0].shape[:2] == (2, 4)
    assert feats[0][:, 0].requires_grad and not feats[0][:, 1:].detach().requires_grad
    # eval / stop_prev_grad=False: one pass over all views
    calls.clear()
    model.stop_prev_grad = False
    h = model.img_backbone.conv1.register_forward_hook(
        lambda m, i, o: calls.append((o.shape[0], torch.is_grad_enabled(), bn.training)))
    model.extract_feat(inputs, samples)
    h.remove()
    assert calls == [(8, True, True)]


def test_img_channels_last_is_the_same_function():
    """``img_channels_last=True``: the encoder's weights stay channels-last through
    ``init_weights`` and ``load_state_dict``, the FPN levels come back contiguous, and
    levels, head outputs, losses and gradients equal the NCHW model's with the same
    weights (fp32, to float tolerance)."""
    cfg = small_model_cfg()
    cfg.img_backbone.zero_init_residual = False     # gradients in every residual branch
    cfg.img_channels_last = False
    ref = build_model(cfg)
    cfg.img_channels_last = True
    cl = build_model(cfg)
    cl.load_state_dict(ref.state_dict())
    w = cl.img_backbone.conv1.weight
    assert w.is_contiguous(memory_format=torch.channels_last) and not w.is_contiguous()
    assert ref.img_backbone.conv1.weight.is_contiguous()
    inputs, samples = make_batch(seed=4)
    ref.eval()
    cl.eval()
    with torch.no_grad():
        flat = inputs['imgs'].flatten(0, 1)
        for a, b in zip(ref._encode_images(flat), cl._encode_images(flat)):
            assert b.is_contiguous()
            torch.testing.assert_close(b, a, rtol=1e-4, atol=1e-4)
        for a, b in zip(ref(inputs, samples, mode='tensor'), cl(inputs, samples, mode='tensor')):
            torch.testing.assert_close(b[-1], a[-1], rtol=1e-3, atol=1e-3)
    totals = []
    for model in (ref, cl):
        model.train()
        torch.manual_seed(0)                          # the same denoising noise
        losses = model.loss(inputs, samples)
        total = sum(v for k, v in losses.items() if 'loss' in k)
        total.backward()
        totals.append(total.detach())
    torch.testing.assert_close(totals[1], totals[0], rtol=1e-4, atol=1e-4)
    for name in ('img_backbone.conv1.weight', 'img_neck.fpn_convs.0.conv.weight'):
        ga, gb = (dict(m.named_parameters())[name].grad for m in (ref, cl))
        torch.testing.assert_close(gb, ga, rtol=1e-3, atol=1e-5 * float(ga.abs().max()))


def _no_dropout(cfg):
    lc = cfg.pts_bbox_head.decoder.layer_cfg
    lc.dropout = lc.ffn_drop = 0.0
    lc.radar_attn.dropout = 0.0
    lc.fusion.dropout = 0.0
    return cfg


def test_learns_to_place_boxes():
    """Fast learning check (default run, ~40 s): from seed 0, 160 AdamW steps on 2 tiny
    samples (32 x 96 images, one drone each, radar around it) bring the top-scored box of
    each sample from 27 / 21 m to within 1 m of its GT centre (measured with the CPU
    config's GroupNorm backbone, mover-only radar queries and 10 query-denoising groups:
    0.10 / 0.02 m; with denoising 120 steps left one sample 9.0 m off, without it 120
    steps gave 0.63 / 0.14 m). With the box loss switched off the top boxes end metres
    away (``tools/mutation_check.py --only 'box loss'``). The seed is part of the test:
    other seeds need other step counts."""
    model = build_model(_no_dropout(small_model_cfg()), seed=0)
    model.pts_bbox_head.bbox_coder.score_threshold = None    # the top box, whatever it scores
    inputs, samples = make_batch(seed=1, h=32, w=96, empty_radar=())
    before = top_box_errors(model, inputs, samples)
    hist = train_steps(model, inputs, samples, steps=160, lr=1e-3, decay_at=0.6)
    after = top_box_errors(model, inputs, samples)
    assert min(before) > 5.0, before                        # not placed by initialisation
    assert max(after) < 1.0, (before, after)
    assert min(hist[-5:]) < 0.3 * hist[0], hist
    # the bf16 inference mode (`--cfg-options test_cfg.fp16=True`: mmengine's TestLoop
    # runs the forward under this autocast, bf16 on a CPU) finds the same drones: a box
    # within 1 m of each GT among its two best-scored (measured: sample 0's two best fp32
    # scores tie at 0.332, 0.63 / 10.2 m off, and bf16's rounding swaps them; logits move
    # by up to 0.8); its results are fp32, which the metric's numpy conversion needs
    model.eval()
    with autocast(device_type='cpu'), torch.no_grad():
        preds = model.predict(inputs, samples)
    for o, s in zip(preds, samples):
        p = o.pred_instances_3d
        gt = s.gt_instances_3d.bboxes_3d.gravity_center[0]
        assert (p.bboxes_3d.gravity_center[:2] - gt).norm(dim=-1).min() < 1.0, p.scores_3d[:2]
        assert p.bboxes_3d.tensor.dtype == p.scores_3d.dtype == torch.float32


@pytest.mark.slow
def test_overfit_four_samples():
    """4 tiny samples: the loss falls > 10x and the top prediction of every sample is
    within 0.5 m of its GT centre."""
    torch.manual_seed(0)
    model = build_model(_no_dropout(small_model_cfg()))
    inputs, samples = make_batch(seed=1, num_samples=4, empty_radar=(3,), h=48, w=128)
    hist = train_steps(model, inputs, samples, steps=300, lr=1e-3, decay_at=0.7)
    assert min(hist[-10:]) < hist[0] / 10, (hist[0], hist[-10:])
    errs = top_box_errors(model, inputs, samples)
    assert max(errs) < 0.5, errs
