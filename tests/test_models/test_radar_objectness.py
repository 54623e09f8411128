"""RadarObjectness: targets and focal loss by hand, learnt ranking of the radar queries,
the score's embedding (neutral at start), and the head's loss key."""
import math

import pytest
import torch
from mmdet3d.registry import MODELS
from mmdet3d.structures import LiDARInstance3DBoxes
from mmengine.structures import InstanceData

from _detector_factory import build_model, make_batch, small_model_cfg
from srcf_uav.models.box_coding import query_centers
from srcf_uav.models.query_init import SOURCE_RADAR
from test_query_init import EMBED, build, hand_radar, make_feats, make_metas


def _module(**kw):
    cfg = dict(type='RadarObjectness', embed_dims=EMBED, hidden_dims=(), pos_radius=1.0)
    cfg.update(kw)
    return MODELS.build(cfg)


def test_targets_by_hand():
    m = _module()
    xyz = torch.tensor([[[0.0, 10.0, 3.0],     # on the centre: positive
                         [0.0, 11.0, 3.0],     # 1.0 m away: positive (<=)
                         [0.0, 10.0, 4.1],     # 1.1 m away: negative
                         [0.0, 10.0, 3.0]]])   # padding: 0 whatever its position
    mask = torch.tensor([[True, True, True, False]])
    t = m.targets(xyz, mask, [torch.tensor([[0.0, 10.0, 3.0]])])
    assert t.tolist() == [[1.0, 1.0, 0.0, 0.0]]
    assert m.targets(xyz, mask, [torch.zeros(0, 3)]).sum() == 0     # no GT: all negative
    with pytest.raises(ValueError, match='pos_radius'):
        _module(pos_radius=0.0)


def test_focal_loss_by_hand():
    """Logits 0 (p = 0.5), alpha 0.25, gamma 2: a positive costs 0.25 * 0.5^2 * ln 2, a
    negative 0.75 * 0.5^2 * ln 2; 1 positive + 2 negatives + 1 padded, / 1 positive."""
    m = _module()
    xyz = torch.tensor([[[0.0, 10.0, 3.0], [5.0, 10.0, 3.0], [9.0, 9.0, 1.0],
                         [0.0, 10.0, 3.0]]])
    mask = torch.tensor([[True, True, True, False]])
    logits = torch.zeros(1, 4, requires_grad=True)
    loss = m.loss(logits, xyz, mask, [torch.tensor([[0.0, 10.0, 3.0]])])['loss_radar_obj']
    ln2 = math.log(2.0)
    expect = 0.25 * 0.25 * ln2 + 2 * 0.75 * 0.25 * ln2
    assert float(loss.detach()) == pytest.approx(expect, rel=1e-5)
    loss.backward()
    g = logits.grad[0]
    assert g[0] < 0 < g[1] and g[3] == 0        # up on the drone, down on clutter, padding 0


def _set_score(init, weights):
    """objectness = feats @ weights (one linear layer, no bias)."""
    lin = init.radar_objectness.mlp[-1]
    with torch.no_grad():
        lin.weight.copy_(torch.as_tensor(weights, dtype=torch.float32)[None])
        lin.bias.zero_()


def _radar_with_feats(B=2):
    radar = hand_radar(B)
    N = radar.xyz.shape[1]
    feats = torch.zeros(B, N, EMBED)
    feats[:, 0, 0] = 1.0     # A (1, 15, 3): the SNR ranking's second
    feats[:, 1, 1] = 1.0     # E (-2, 10, 2): the SNR ranking's first
    radar.feats = feats
    return radar


def test_learned_rank_selects_by_objectness():
    obj = dict(hidden_dims=())
    snr = build(num_uniform=4, num_radar=1, radar_rank='snr', radar_objectness=obj)
    learned = build(num_uniform=4, num_radar=1, radar_rank='learned', radar_objectness=obj)
    w = [0.0] * EMBED
    w[0] = 3.0                                 # A scores 3, E 0
    for m in (snr, learned):
        _set_score(m, w)
    radar, feats, metas = _radar_with_feats(), make_feats(), make_metas()
    by_snr = snr(feats, radar, metas)
    by_obj = learned(feats, radar, metas)
    xyz_snr = query_centers(by_snr['query_bbox'], snr.pc_range)[0, 4]
    xyz_obj = query_centers(by_obj['query_bbox'], learned.pc_range)[0, 4]
    torch.testing.assert_close(xyz_snr, torch.tensor([-2.0, 10.0, 2.0]))   # E
    torch.testing.assert_close(xyz_obj, torch.tensor([1.0, 15.0, 3.0]))    # A
    assert by_obj['radar_objectness']['logits'].shape == radar.mask.shape
    with pytest.raises(ValueError, match="radar_rank='learned' needs radar_objectness"):
        build(num_uniform=4, num_radar=1, radar_rank='learned')
    with pytest.raises(ValueError, match='needs the radar features'):
        learned(feats, hand_radar(), metas)                 # points without features


def test_objectness_embed_starts_neutral_and_reaches_radar_queries_only():
    plain = build(num_uniform=4, num_radar=3)
    m = build(num_uniform=4, num_radar=3, radar_objectness=dict(hidden_dims=()))
    m.init_weights()
    missing, unexpected = m.load_state_dict(plain.state_dict(), strict=False)
    assert all(k.startswith(('radar_objectness.', 'objectness_embed.')) for k in missing)
    assert not unexpected
    radar, feats, metas = _radar_with_feats(), make_feats(), make_metas()
    assert torch.equal(plain(feats, radar, metas)['query_feat'],
                       m(feats, radar, metas)['query_feat'])     # zero last layer
    with torch.no_grad():
        m.objectness_embed[-1].bias.fill_(1.0)
    out = m(feats, radar, metas)
    diff = (out['query_feat'] - plain(feats, radar, metas)['query_feat']).abs().sum(-1)
    radar_q = out['query_source'] == SOURCE_RADAR
    assert radar_q.sum() == 4                       # A and E in each sample
    assert torch.all(diff[radar_q] > 0) and torch.all(diff[~radar_q] == 0)
    # the score reaches the feature detached: the embedding learns, the scorer does not
    out['query_feat'].pow(2).mean().backward()
    assert m.objectness_embed[-1].weight.grad.abs().sum() > 0
    assert m.radar_objectness.mlp[-1].weight.grad is None


def test_head_loss_has_the_objectness_term_and_it_learns():
    cfg = small_model_cfg()
    qi = cfg['pts_bbox_head']['query_init']
    qi.update(radar_rank='learned', radar_objectness=dict(pos_radius=1.0))
    model = build_model(cfg)
    model.train()
    inputs, samples = make_batch(seed=0)
    mlvl, radar, metas = model.extract_feat(inputs, samples)
    head = model.pts_bbox_head
    gts = [s.gt_instances_3d for s in samples]
    losses = head.loss(mlvl, radar, metas, gts, [s.gt_instances for s in samples])
    assert 'loss_radar_obj' in losses and torch.isfinite(losses['loss_radar_obj'])
    losses['loss_radar_obj'].backward()
    assert head.query_init.radar_objectness.mlp[0].weight.grad.abs().sum() > 0
    assert model.radar_encoder.mlp[0].weight.grad.abs().sum() > 0   # into the encoder
    # the centres are the boxes' gravity centres (z + h / 2), also from a raw tensor
    box = torch.tensor([[1.0, 12.0, 3.0, 0.4, 0.4, 0.2, 0.0]])
    gt = InstanceData(bboxes_3d=LiDARInstance3DBoxes(box), labels_3d=torch.zeros(1).long())
    torch.testing.assert_close(head._gt_centres(gt, 'cpu'), torch.tensor([[1.0, 12.0, 3.1]]))
    gt.bboxes_3d = box
    torch.testing.assert_close(head._gt_centres(gt, 'cpu'), torch.tensor([[1.0, 12.0, 3.1]]))
    gt.bboxes_3d = torch.cat([box, torch.tensor([[0.5, -0.5]])], 1)   # with (vx, vy)
    torch.testing.assert_close(head._gt_centres(gt, 'cpu'), torch.tensor([[1.0, 12.0, 3.1]]))
