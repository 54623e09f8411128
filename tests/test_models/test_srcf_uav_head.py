"""SRCFUAVHead: loss keys / values, 0 GT, assignment targets, predict."""
import math

import pytest
import torch
from mmdet3d.structures import LiDARInstance3DBoxes
from mmengine.structures import InstanceData

from _detector_factory import build_model, make_batch, small_model_cfg


@pytest.fixture(scope='module')
def model_and_batch():
    model = build_model(small_model_cfg())
    inputs, samples = make_batch(seed=0)
    return model, inputs, samples


def _feats(model, inputs, samples):
    return model.extract_feat(inputs, samples)


def test_loss_keys_all_layers(model_and_batch):
    model, inputs, samples = model_and_batch
    model.train()
    mlvl, radar, metas = _feats(model, inputs, samples)
    head = model.pts_bbox_head
    losses = head.loss(mlvl, radar, metas, [s.gt_instances_3d for s in samples],
                       [s.gt_instances for s in samples])
    L = head.decoder.num_layers
    expect = {'loss_cls', 'loss_bbox'} | {f'd{i}.loss_{k}' for i in range(L - 1)
                                          for k in ('cls', 'bbox')}
    assert expect <= set(losses)
    assert any(k.startswith('proposal') for k in losses)
    for k, v in losses.items():
        assert torch.isfinite(v).all(), k
        assert v.dim() == 0


def test_zero_gt(model_and_batch):
    model, inputs, samples = model_and_batch
    model.train()
    mlvl, radar, metas = _feats(model, inputs, samples)
    empty = InstanceData()
    empty.bboxes_3d = LiDARInstance3DBoxes(torch.zeros(0, 9), box_dim=9)
    empty.labels_3d = torch.zeros(0, dtype=torch.long)
    empty2d = InstanceData(bboxes=torch.zeros(0, 4), labels=torch.zeros(0, dtype=torch.long))
    losses = model.pts_bbox_head.loss(mlvl, radar, metas, [empty, empty], [empty2d, empty2d])
    assert float(losses['loss_bbox'].detach()) == 0.0
    assert float(losses['loss_cls'].detach()) > 0
    total = sum(v for k, v in losses.items() if 'loss' in k)
    total.backward()          # the graph stays connected with no positives


def test_targets_and_metric_centre():
    head = build_model(small_model_cfg()).pts_bbox_head
    # metric_centre: the centre components are scaled by the pc_range extents
    pcr = torch.tensor(head.pc_range)
    assert torch.allclose(head.reg_scale[:3], pcr[3:] - pcr[:3])
    assert torch.all(head.reg_scale[3:] == 1)
    # a query exactly on the GT: matched, target = its regression vector
    Q = 6
    gt_reg = head._to_reg(torch.rand(1, 10))
    bbox_pred = torch.rand(Q, 10)
    bbox_pred[3] = gt_reg[0] / head.reg_scale
    cls = torch.full((Q, 1), -4.0)
    cls[3] = 4.0
    labels, lw, bt, bw, npos = head._get_target_single(cls, bbox_pred, torch.tensor([0]),
                                                       gt_reg)
    assert npos == 1
    assert labels.tolist() == [1, 1, 1, 0, 1, 1]      # 1 = background (num_classes)
    assert torch.allclose(bt[3], gt_reg[0]) and bw[3].sum() == 10 and bw.sum() == 10


def test_one_to_many_matches_the_k_cheapest_queries():
    """num_matches_per_gt = 3: the GT takes the 3 queries nearest to it (all scoring the
    same, so the L1 cost decides), each with the GT's target; k is capped at Q / #GT."""
    cfg = small_model_cfg()
    cfg.pts_bbox_head.train_cfg = dict(num_matches_per_gt=3)
    head = build_model(cfg).pts_bbox_head
    Q = 6
    gt_reg = head._to_reg(torch.full((1, 10), 0.5))
    bbox_pred = torch.full((Q, 10), 0.5)
    for q, off in enumerate([0.30, 0.01, 0.20, 0.02, 0.40, 0.03]):
        bbox_pred[q, 0] += off                   # query q is off by off x 72 m in x
    cls = torch.zeros(Q, 1)
    labels, lw, bt, bw, npos = head._get_target_single(cls, bbox_pred, torch.tensor([0]),
                                                       gt_reg)
    assert npos == 3 and labels.tolist() == [1, 0, 1, 0, 1, 0]
    assert torch.allclose(bt[[1, 3, 5]], gt_reg.expand(3, -1)) and bw.sum() == 30
    head.num_matches_per_gt = 10                 # more than Q / #GT = 3 per GT: capped
    two = torch.cat([gt_reg, head._to_reg(torch.full((1, 10), 0.2))])
    *_, npos = head._get_target_single(cls, bbox_pred, torch.tensor([0, 0]), two)
    assert npos == Q


def test_predict(model_and_batch):
    model, inputs, samples = model_and_batch
    model.eval()
    head = model.pts_bbox_head
    head.bbox_coder.score_threshold = None        # keep everything: shapes only
    nms, head.bbox_coder.circle_nms_radius = head.bbox_coder.circle_nms_radius, None
    with torch.no_grad():
        mlvl, radar, metas = _feats(model, inputs, samples)
        results = head.predict(mlvl, radar, metas)
    head.bbox_coder.score_threshold = 0.05
    head.bbox_coder.circle_nms_radius = nms
    assert len(results) == 2
    Q = head.query_init.num_queries
    for r in results:
        assert isinstance(r.bboxes_3d, LiDARInstance3DBoxes) and r.bboxes_3d.box_dim == 9
        n = min(head.bbox_coder.max_num, Q)
        assert r.scores_3d.shape == (n,) and r.labels_3d.shape == (n,)
        assert torch.isfinite(r.bboxes_3d.tensor).all()
        assert (r.bboxes_3d.tensor[:, 3:6] > 0).all()
        assert (r.bboxes_3d.tensor[:, 6].abs() <= math.pi + 1e-6).all()


def test_frame_dt_uses_num_cams(model_and_batch):
    model, inputs, samples = model_and_batch
    _, _, metas = _feats(model, inputs, samples)
    geo = model.pts_bbox_head.geometry(metas, torch.device('cpu'))
    assert geo['lidar2img'].shape == (2, 4, 4, 4) and geo['lidar2img'].dtype == torch.float32
    # 4 frames 0.1 s apart at absolute stamps ~1.7e9 s: float64 differences
    assert torch.allclose(geo['time_diff'][0], torch.tensor([0.0, 0.1, 0.2, 0.3]), atol=1e-5)
    assert torch.allclose(geo['frame_dt'], torch.full((2,), 0.1), atol=1e-5)
    assert geo['radar_origin'].shape == (2, 3)


def _focal(x: float, t: float, alpha: float, gamma: float) -> float:
    """Sigmoid focal loss of one logit, written out (Lin et al.)."""
    p = 1.0 / (1.0 + math.exp(-x))
    bce = -(t * math.log(p) + (1 - t) * math.log(1 - p))
    pt = p if t else 1 - p
    return (alpha if t else 1 - alpha) * (1 - pt) ** gamma * bce


def test_loss_values_by_hand(model_and_batch):
    """2 samples x 2 queries, one GT each: the matched query is the one near its GT; the
    focal loss sums over all (query, class) pairs and the weighted L1 over the matched
    queries, both divided by the number of positives (2) and times their loss weights."""
    head = model_and_batch[0].pts_bbox_head
    assert head.num_classes == 1
    g = torch.Generator().manual_seed(0)
    gt_q = torch.rand(2, 1, 10, generator=g)                # query space, one GT per sample
    gt_reg = [head._to_reg(q) for q in gt_q]
    preds = torch.rand(2, 2, 10, generator=g) + 3.0         # both queries far ...
    preds[0, 1] = gt_q[0, 0] + 0.01 * torch.arange(10)      # ... but s0 q1 and s1 q0
    preds[1, 0] = gt_q[1, 0] - 0.02                         # sit next to their GT
    logits = torch.tensor([[[0.3], [-1.2]], [[2.0], [0.7]]])
    loss_cls, loss_bbox = head.loss_by_layer(logits, preds, [torch.zeros(1).long()] * 2,
                                             gt_reg)
    fl, l1 = head.loss_cls, head.loss_bbox
    pos = {(0, 1), (1, 0)}
    expect_cls = sum(_focal(float(logits[b, q, 0]), (b, q) in pos, fl.alpha, fl.gamma)
                     for b in range(2) for q in range(2)) / 2 * fl.loss_weight
    scale = head.reg_scale.tolist()
    cw = head.code_weights.tolist()
    expect_l1 = sum(cw[j] * abs(float(preds[b, q, j]) * scale[j] - float(gt_reg[b][0, j]))
                    for b, q in pos for j in range(10)) / 2 * l1.loss_weight
    assert float(loss_cls) == pytest.approx(expect_cls, rel=1e-5)
    assert float(loss_bbox) == pytest.approx(expect_l1, rel=1e-5)
    assert expect_l1 > 0.1 and expect_cls > 0.1          # non-trivial values


def test_non_finite_loss_raises(model_and_batch):
    model, inputs, samples = model_and_batch
    model.train()
    mlvl, radar, metas = _feats(model, inputs, samples)
    head = model.pts_bbox_head
    out = head(mlvl, radar, metas)
    out['bbox_preds'][0] = out['bbox_preds'][0].clone()
    out['bbox_preds'][0][0, 0, 0] = float('nan')            # one diverged value, layer 0
    with pytest.raises(FloatingPointError, match=r'd0\.loss_bbox'):
        head.loss_by_feat(out, metas, [s.gt_instances_3d for s in samples],
                          [s.gt_instances for s in samples])
