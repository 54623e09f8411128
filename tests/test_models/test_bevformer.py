"""BEVFormer baseline: TSA, SCA + pillar projection, encoder, decoder, head (history BEV)
and SRCFUAV end to end (CPU config, reduced)."""
import numpy as np
import pytest
import torch
from _detector_factory import (PLATFORM2CAM_ROT, build_model, camera, make_batch, top_box_errors,
                               train_steps)
from mmengine.config import Config

BEV_CPU_CONFIG = 'configs/baselines/bevformer-cpu_r18_3f_192x512_1e_uav.py'
PC_RANGE = [-36.0, 0.0, -2.0, 36.0, 36.0, 16.0]


def _modules():
    import srcf_uav.models as m
    return m


def _bev_ref(bev_h, bev_w, B):
    ys, xs = torch.meshgrid((torch.arange(bev_h) + 0.5) / bev_h,
                            (torch.arange(bev_w) + 0.5) / bev_w, indexing='ij')
    ref = torch.stack([xs, ys], -1).reshape(1, -1, 1, 2).expand(B, -1, 1, -1)
    return ref, torch.tensor([[bev_h, bev_w]]), torch.zeros(1, dtype=torch.long)


def _tsa(C=16, heads=2, points=2):
    torch.manual_seed(0)
    tsa = _modules().TemporalSelfAttention(C, heads, 1, points, 2, dropout=0.0)
    tsa.init_weights()
    for lin in (tsa.sampling_offsets, tsa.attention_weights):   # off the symmetric init
        torch.nn.init.normal_(lin.weight, std=0.05)
    return tsa.eval()


class _CudaLooking(torch.Tensor):
    """A CPU tensor that reports ``is_cuda`` (to reach the CUDA dispatch on a CPU)."""

    @property
    def is_cuda(self):
        return True


@pytest.mark.parametrize('dtype, kernel_dtype', [(torch.bfloat16, torch.float32),
                                                 (torch.float16, torch.float16),
                                                 (torch.float32, torch.float32)])
def test_ms_deform_attn_cuda_dispatch_runs_bf16_in_fp32(monkeypatch, dtype, kernel_dtype):
    """mmcv's CUDA kernel has no bf16 path: a bf16 value (bf16 autocast on a GPU) reaches it
    in fp32 and the result comes back in bf16; fp16 and fp32 go through unchanged."""
    tsa_module = __import__('srcf_uav.models.temporal_self_attention', fromlist=['x'])
    seen = {}

    class _Kernel:
        @staticmethod
        def apply(value, shapes, starts, locs, weights, step):
            seen.update(value=value.dtype, locs=locs.dtype, weights=weights.dtype)
            B, _, M, Cm = value.shape
            return torch.zeros(B, locs.shape[1], M * Cm, dtype=value.dtype)

    monkeypatch.setattr(tsa_module, 'MultiScaleDeformableAttnFunction', _Kernel)
    value = torch.Tensor._make_subclass(_CudaLooking, torch.rand(1, 4, 2, 3).to(dtype))
    out = tsa_module.ms_deform_attn(value, torch.tensor([[2, 2]]), torch.tensor([0]),
                                    torch.rand(1, 5, 2, 1, 2, 2), torch.rand(1, 5, 2, 1, 2))
    assert seen == dict(value=kernel_dtype, locs=kernel_dtype, weights=kernel_dtype)
    assert out.dtype == dtype and out.shape == (1, 5, 6)


def test_tsa_no_history_is_query_query_and_batches_do_not_mix():
    tsa = _tsa()
    B, H, W, C = 2, 3, 4, 16
    ref, shapes, start = _bev_ref(H, W, B)
    q, pos, prev = (torch.randn(B, H * W, C) for _ in range(3))
    out = tsa(q, ref, shapes, start, None, pos)
    assert out.shape == (B, H * W, C)
    # the definition: no history = the value [query, query]
    torch.testing.assert_close(out, tsa(q, ref, shapes, start, torch.stack([q, q], 1), pos))
    # with history the result differs, and sample 1 reads its own maps only (the
    # reference's value[:bs] of the (B * 2)-stacked value hands sample 1 sample 0's
    # current BEV as its previous one)
    value = torch.stack([prev, q], 1)
    out_h = tsa(q, ref, shapes, start, value, pos)
    assert not torch.allclose(out_h, out)
    value2 = value.clone()
    value2[0] += 1.0                                # both maps of sample 0
    out_h2 = tsa(q, ref, shapes, start, value2, pos)
    torch.testing.assert_close(out_h2[1], out_h[1])
    assert not torch.allclose(out_h2[0], out_h[0])


def test_tsa_zero_offsets_sample_the_own_cell_and_average_the_two_maps():
    """Hand check: with zero offsets every point samples its query's own cell centre (the
    bilinear weight is 1 there), so TSA = q + out_proj(value_proj(mean(prev, cur)))."""
    tsa = _tsa()
    torch.nn.init.zeros_(tsa.sampling_offsets.weight)
    torch.nn.init.zeros_(tsa.sampling_offsets.bias)
    B, H, W, C = 2, 3, 4, 16
    ref, shapes, start = _bev_ref(H, W, B)
    q, pos, prev = (torch.randn(B, H * W, C) for _ in range(3))
    out = tsa(q, ref, shapes, start, torch.stack([prev, q], 1), pos)
    want = q + tsa.output_proj(tsa.value_proj(0.5 * (prev + q)))
    torch.testing.assert_close(out, want, atol=1e-5, rtol=1e-5)
    out0 = tsa(q, ref, shapes, start, None, pos)
    torch.testing.assert_close(out0, q + tsa.output_proj(tsa.value_proj(q)),
                               atol=1e-5, rtol=1e-5)


def test_project_pillars_pinhole_hand_checked():
    project_pillars = _modules().spatial_cross_attention.project_pillars
    h, w = 64, 160
    l2i = torch.tensor(camera(h, w), dtype=torch.float32)[None, None]
    # in view: (2, 10, 1) -> camera (2, -1, 10): u = 0.5w * 0.2 + 0.5w, v = 0.5w * -0.1 + 0.5h
    pts = torch.tensor([[[2.0, 10.0, 1.0]],         # in view
                        [[2.0, -5.0, 1.0]],         # behind the camera
                        [[30.0, 5.0, 1.0]]])        # in front, outside the field of view
    uv, mask = project_pillars(pts, l2i, (h, w))
    assert uv.shape == (1, 1, 3, 1, 2) and mask.shape == (1, 1, 3, 1)
    u, v = 0.5 * w * 0.2 + 0.5 * w, -0.5 * w * 0.1 + 0.5 * h
    torch.testing.assert_close(uv[0, 0, 0, 0], torch.tensor([u / w, v / h]))
    assert mask[0, 0, :, 0].tolist() == [True, False, False]
    assert uv[0, 0, 2, 0, 0] > 1.0                  # u = 3.5 w: right of the image


def test_encoder_z_anchors_span_the_config_heights_and_project_where_computed():
    m = _modules()
    enc = m.BEVFormerEncoder(PC_RANGE, bev_h=4, bev_w=6, embed_dims=16, num_layers=1,
                             num_levels=1, num_z_anchors=3, z_range=(0.0, 16.0),
                             z_anchor_margin=0.5,
                             layer_cfg=dict(num_heads=2, tsa_points=2, sca_points=3,
                                            ffn_hidden=32))
    assert enc.pillars.shape == (24, 3, 3)
    # cell (row i = 2 along y, column j = 4 along x): centre (-36 + 4.5 * 12, 0 + 2.5 * 9)
    cell = 2 * 6 + 4
    torch.testing.assert_close(enc.pillars[cell, :, :2],
                               torch.tensor([[18.0, 22.5]] * 3))
    torch.testing.assert_close(enc.pillars[cell, :, 2], torch.tensor([0.5, 8.0, 15.5]))
    torch.testing.assert_close(enc.ref_2d[cell], torch.tensor([4.5 / 6, 2.5 / 4]))
    # anchor z = 15.5 of that cell through the pinhole camera, by hand
    h, w = 64, 160
    l2i = torch.tensor(camera(h, w), dtype=torch.float32)[None, None]
    uv, mask = m.spatial_cross_attention.project_pillars(enc.pillars, l2i, (h, w))
    xc, yc, zc = PLATFORM2CAM_ROT @ np.array([18.0, 22.5, 15.5])
    want = [(0.5 * w * xc / zc + 0.5 * w) / w, (0.5 * w * yc / zc + 0.5 * h) / h]
    torch.testing.assert_close(uv[0, 0, cell, 2], torch.tensor(want, dtype=torch.float32))
    assert bool(mask[0, 0, cell, 2]) == (0 < want[0] < 1 and 0 < want[1] < 1)


def test_sca_cells_the_camera_does_not_see_get_no_image_term():
    m = _modules()
    torch.manual_seed(0)
    C, h, w = 16, 32, 64
    # a grid reaching behind the camera (y < 0); z anchors 1 m and 3 m
    pc = [-8.0, -8.0, 0.0, 8.0, 24.0, 4.0]
    enc = m.BEVFormerEncoder(pc, bev_h=4, bev_w=4, embed_dims=C, num_layers=1,
                             num_z_anchors=2, z_anchor_margin=1.0,
                             layer_cfg=dict(num_heads=2, tsa_points=2, sca_points=2,
                                            ffn_hidden=32))
    l2i = torch.tensor(camera(h, w), dtype=torch.float32)[None, None]
    ref_cam, bev_mask = m.spatial_cross_attention.project_pillars(enc.pillars, l2i, (h, w))
    # by hand: row 0 (y = -4) is behind the camera; cell (row 2, col 1) at (-2, 12) is in
    # view: u = 0.5w * (-2 / 12) + 0.5w, v = 0.5w * (-z / 12) + 0.5h for z = 1, 3
    assert not bev_mask[0, 0, :4].any()
    cell = 2 * 4 + 1
    assert bev_mask[0, 0, cell].all()
    torch.testing.assert_close(ref_cam[0, 0, cell, 0],
                               torch.tensor([(0.5 - 0.5 / 6) / 1, (-w / 24 + h / 2) / h]))
    sca = m.SpatialCrossAttention(C, 2, 1, 2, 2, dropout=0.0)
    sca.init_weights()
    torch.nn.init.normal_(sca.output_proj.bias)
    shapes = torch.tensor([[h // 8, w // 8]])
    start = torch.zeros(1, dtype=torch.long)
    q, pos = torch.randn(1, 16, C), torch.randn(1, 16, C)
    v1, v2 = (torch.randn(1, 1, (h // 8) * (w // 8), C) for _ in range(2))
    o1 = sca(q, v1, ref_cam, bev_mask, shapes, start, pos)
    o2 = sca(q, v2, ref_cam, bev_mask, shapes, start, pos)
    hit = bev_mask[0, 0].any(-1)
    assert 0 < int(hit.sum()) < 16
    # unseen cells: residual + output_proj(0) whatever the image; seen cells read it
    torch.testing.assert_close(o1[0, ~hit], q[0, ~hit] + sca.output_proj.bias)
    torch.testing.assert_close(o1[0, ~hit], o2[0, ~hit])
    assert ((o1[0, hit] - o2[0, hit]).abs().sum(-1) > 1e-4).all()
    # the mask itself (not just zero padding): two queries whose anchors sit just right of
    # the image, where the initial offsets (1 and 2 feature cells, 8 directions) reach
    # into it; only the one marked as hit reads the image
    ref = torch.full((1, 1, 2, 2, 2), 0.5)
    ref[..., 0] = 1.02
    mask = torch.tensor([[[[False, False], [True, False]]]])
    p1 = sca(q[:, :2], v1, ref, mask, shapes, start, pos[:, :2])
    p2 = sca(q[:, :2], v2, ref, mask, shapes, start, pos[:, :2])
    torch.testing.assert_close(p1[0, 0], p2[0, 0])
    assert (p1[0, 1] - p2[0, 1]).abs().sum() > 1e-4


# ----------------------------------------------------------------------------- head
def small_bevformer_cfg(dropout=None):
    """The CPU config's model with a smaller BEV, fewer queries and layers."""
    cfg = Config.fromfile(BEV_CPU_CONFIG)
    model = cfg.model
    head = model.pts_bbox_head
    head.encoder.update(bev_h=9, bev_w=18, num_layers=2)
    head.decoder.update(num_query=30, num_layers=2)
    if dropout is not None:
        head.encoder.layer_cfg.update(dropout=dropout, ffn_drop=dropout)
        head.decoder.update(dropout=dropout, ffn_drop=dropout)
    return model


def make_batch_frames(num_frames=3, **kw):
    """``make_batch`` cut to its first ``num_frames`` frames (the configs' 3)."""
    inputs, samples = make_batch(**kw)
    inputs['imgs'] = inputs['imgs'][:, :num_frames].contiguous()
    for s in samples:
        meta = s.metainfo
        s.set_metainfo(dict(lidar2img=meta['lidar2img'][:num_frames],
                            img_timestamp=meta['img_timestamp'][:num_frames],
                            num_views=num_frames, num_frames=num_frames))
    return inputs, samples


def _off_symmetric_init(model):
    """The zero-initialised offset / weight layers would leave everything that reaches
    the attentions only through them (the BEV positional embedding, the object query
    positions) without gradient at step 0; small random weights as after a step."""
    torch.manual_seed(1)
    for name, mod in model.named_modules():
        if name.endswith(('sampling_offsets', 'attention_weights')):
            torch.nn.init.normal_(mod.weight, std=0.01)


def test_builds_from_cpu_config():
    cfg = Config.fromfile(BEV_CPU_CONFIG)
    model = build_model(cfg.model)
    head = model.pts_bbox_head
    assert type(head).__name__ == 'BEVFormerHead' and head.query_init is None
    assert model.radar_encoder is None and head.num_frames == 3
    assert (head.encoder.bev_h, head.encoder.bev_w, len(head.encoder.layers)) == (18, 36, 2)
    assert head.decoder.num_query == 90 and len(head.decoder.layers) == 3
    assert head.encoder.pillars[0, :, 2].tolist() == pytest.approx(
        np.linspace(-1.5, 15.5, 8).tolist())


def test_history_bev_oldest_to_newest_without_grad():
    model = build_model(small_bevformer_cfg())
    head = model.pts_bbox_head
    inputs, samples = make_batch(seed=3)        # 4 frames; the head uses num_frames = 3
    for s in samples:                           # a distinct camera per frame
        s.set_metainfo(dict(lidar2img=[l2i * (1.0 + 0.01 * f)
                                       for f, l2i in enumerate(s.metainfo['lidar2img'])]))
    calls = []

    def hook(mod, args, out):
        feats, l2i, _, prev = args
        calls.append(dict(scale=float(l2i[0, 0, 3, 3]), grad=torch.is_grad_enabled(),
                          training=mod.training, prev=prev, out=out))

    h = head.encoder.register_forward_hook(hook)
    model.train()
    mlvl, _, metas = model.extract_feat(inputs, samples)
    out = head(mlvl, None, metas)
    h.remove()
    # frames 2 (oldest used), 1, then the key frame 0
    assert [c['scale'] for c in calls] == pytest.approx([1.02, 1.01, 1.0])
    assert [c['grad'] for c in calls] == [False, False, True]
    assert [c['training'] for c in calls] == [False, False, True] and head.encoder.training
    assert calls[0]['prev'] is None
    assert calls[1]['prev'] is calls[0]['out'] and calls[2]['prev'] is calls[1]['out']
    assert not calls[1]['out'].requires_grad and out['bev'].requires_grad
    assert out['bev'].shape == (2, 9 * 18, 128)
    assert out['init']['proposal'] is None
    # the key BEV reads the history: other history features, another BEV
    mlvl2 = [f.clone() for f in mlvl]
    mlvl2[0][:, 1] += 1.0
    with torch.no_grad():
        head.eval()
        b1, b2 = head(mlvl, None, metas)['bev'], head(mlvl2, None, metas)['bev']
    assert not torch.allclose(b1, b2)
    # single frame: no history pass
    calls.clear()
    h = head.encoder.register_forward_hook(hook)
    with torch.no_grad():
        head([f[:, :1] for f in mlvl], None, metas)
    h.remove()
    assert len(calls) == 1 and calls[0]['prev'] is None


def test_loss_predict_and_gradients():
    cfg = small_bevformer_cfg()
    cfg.img_backbone.zero_init_residual = False
    model = build_model(cfg)
    _off_symmetric_init(model)
    inputs, samples = make_batch_frames(seed=0)
    model.train()
    losses = model(inputs, samples, mode='loss')
    assert set(losses) == {'d0.loss_cls', 'd0.loss_bbox', 'loss_cls', 'loss_bbox'}
    total = sum(losses.values())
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
    assert len(cls_scores) == len(bbox_preds) == 2
    assert cls_scores[-1].shape == (2, 30, 1) and bbox_preds[-1].shape == (2, 30, 10)
    assert ((bbox_preds[-1][..., :3] > 0) & (bbox_preds[-1][..., :3] < 1)).all()


def test_decoder_refines_from_the_detached_previous_centre():
    """Layer l's centre = sigmoid(delta + logit(layer l-1's centre)), the reference of
    the next layer detached (no gradient from layer 2's box into layer 1's)."""
    m = _modules()
    torch.manual_seed(0)
    dec = m.BEVFormerDecoder(num_query=5, num_layers=2, embed_dims=16, num_heads=2,
                             num_points=2, ffn_hidden=32, dropout=0.0, ffn_drop=0.0)
    dec.init_weights()
    bev = torch.randn(1, 12, 16, requires_grad=True)
    deltas = []
    for branch in dec.reg_branches:
        branch.register_forward_hook(lambda mod, i, o: deltas.append(o))
    cls, boxes = dec(bev, (3, 4))
    ref0 = dec.reference_points(dec.query_embedding.weight[:, :16]).sigmoid()
    torch.testing.assert_close(boxes[0][0, :, :3],
                               torch.sigmoid(deltas[0][0, :, :3] + torch.logit(ref0)))
    torch.testing.assert_close(boxes[1][0, :, :3], torch.sigmoid(
        deltas[1][0, :, :3] + torch.logit(boxes[0][0, :, :3])))
    torch.testing.assert_close(boxes[1][..., 3:], deltas[1][..., 3:])
    g = torch.autograd.grad(boxes[1][..., 0].sum(), deltas[0], allow_unused=True)[0]
    assert g is None or not g.abs().sum() > 0


# ----------------------------------------------------------------------------- slow
@pytest.mark.slow
def test_overfit_one_batch():
    """SRCFUAV + BEVFormer head (3 frames, 9 x 18 BEV, 1 encoder layer to stay in the slow
    budget) on 2 tiny samples (32 x 96, one drone each): from seed 0, 100 AdamW steps
    bring the top-scored box of each sample from 35.1 / 41.2 m to within 1 m of its GT
    centre (measured: 0.06 / 0.05 m; after 80 steps 0.33 / 0.16 m) and the loss below
    0.3 x its start (0.07 x measured). 35-48 s beside a training run on 2 cores (2 encoder
    layers: 0.28 / 0.20 m, but 55-62 s)."""
    cfg = small_bevformer_cfg(dropout=0.0)
    cfg.pts_bbox_head.encoder.num_layers = 1
    model = build_model(cfg, seed=0)
    model.pts_bbox_head.bbox_coder.score_threshold = None
    inputs, samples = make_batch_frames(seed=1, h=32, w=96, empty_radar=())
    before = top_box_errors(model, inputs, samples)
    hist = train_steps(model, inputs, samples, steps=100, lr=1e-3, decay_at=0.7)
    after = top_box_errors(model, inputs, samples)
    assert min(before) > 3.0, before
    assert max(after) < 1.0, (before, after)
    assert min(hist[-5:]) < 0.3 * hist[0], hist
