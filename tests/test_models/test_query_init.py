"""RadarImageQueryInit and UAVProposalHead: radar / proposal / uniform queries."""
import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
import pytest
import torch
from mmdet3d.registry import MODELS
from mmengine.structures import InstanceData

from srcf_uav.models.box_coding import query_centers
from srcf_uav.models.proposal_head import UAVProposalHead
from srcf_uav.models.query_init import (SOURCE_FILLED, SOURCE_PROPOSAL, SOURCE_RADAR,
                                        SOURCE_UNIFORM, RadarImageQueryInit, bev_grid,
                                        heatmap_at_points)
from srcf_uav.models.ray_utils import project_points

PC_RANGE = (-20.0, -10.0, -2.0, 20.0, 40.0, 15.0)
IMG_HW = (160, 416)
C_FEAT = 8
EMBED = 16


@dataclass
class FakeRadar:
    """Mirrors the RadarFeatures contract of docs/model_design.md."""
    xyz: torch.Tensor
    vr: torch.Tensor
    conf: torch.Tensor
    mask: torch.Tensor
    feats: Optional[torch.Tensor] = None


def make_lidar2img(fx=400.0, pitch_deg=10.0, centre=(0.0, 0.0, 1.0), scale=1.0,
                   crop=(0.0, 0.0)):
    """A north-looking camera pitched up, with an augmentation-like scale/crop."""
    K = np.array([[fx, 0, 208.0 / scale + crop[0] / scale],
                  [0, fx, 80.0 / scale + crop[1] / scale], [0, 0, 1]])
    K[0, 0] = K[1, 1] = fx / scale
    R0 = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])
    p = math.radians(pitch_deg)
    Rx = np.array([[1, 0, 0], [0, math.cos(p), -math.sin(p)], [0, math.sin(p), math.cos(p)]])
    R = Rx @ R0
    l2c = np.eye(4)
    l2c[:3, :3] = R.T
    l2c[:3, 3] = -R.T @ np.asarray(centre)
    A4 = np.eye(4)
    A4[0, 0] = A4[1, 1] = scale
    A4[0, 2], A4[1, 2] = -crop[0], -crop[1]
    K4 = np.eye(4)
    K4[:3, :3] = K
    return A4 @ K4 @ l2c


def make_metas(B=2, fx=400.0, radar_origin=(0.1, 0.0, 0.8), **kw):
    l2i = make_lidar2img(fx=fx, **kw)
    other = make_lidar2img(fx=fx, pitch_deg=-40.0)  # a history frame: must not be used
    return [dict(lidar2img=np.stack([l2i, other]), img_shape=IMG_HW, pad_shape=IMG_HW,
                 batch_input_shape=IMG_HW, radar_origin=np.asarray(radar_origin, np.float32))
            for _ in range(B)]


def make_feats(B=2, seed=0):
    g = torch.Generator().manual_seed(seed)
    return [torch.randn(B, C_FEAT, IMG_HW[0] // 8, IMG_HW[1] // 8, generator=g),
            torch.randn(B, C_FEAT, IMG_HW[0] // 16, IMG_HW[1] // 16, generator=g)]


HEAD = dict(type='mmdet.CenterNetHead', in_channels=C_FEAT, feat_channels=16, num_classes=1)


def build(**kw):
    cfg = dict(type='RadarImageQueryInit', num_uniform=24, num_radar=0, num_proposal=0,
               proposal_depths=dict(depth_min=2.0, depth_max=30.0, num_depths=4),
               uniform_height=3.0, radar_velocity_range=(0.5, 20.0),
               size_prior=(0.5, 0.4, 0.2), embed_dims=EMBED, pc_range=PC_RANGE,
               proposal_head=None, proposal_score_thr=0.0)
    cfg.update(kw)
    return MODELS.build(cfg)


def hand_radar(B=2):
    #        x     y    z    vr    conf  mask   expected
    rows = [(1.0, 15.0, 3.0, 3.0, 10.0, True),    # A valid
            (-2.0, 10.0, 2.0, -4.0, 5.0, True),   # E valid, lower confidence
            (0.0, -5.0, 1.0, 5.0, 50.0, True),    # behind the camera
            (0.0, 20.0, 4.0, 0.1, 40.0, True),    # static: |v_r| < 0.5
            (0.0, 20.0, 4.0, 30.0, 30.0, True),   # too fast: |v_r| > 20
            (0.0, 12.0, 2.0, 3.0, 100.0, False),  # padding (mask False)
            (15.0, 10.0, 1.0, 2.0, 20.0, True),   # outside the horizontal FoV
            (0.0, 45.0, 3.0, 2.0, 60.0, True)]    # in the image but outside pc_range
    t = torch.tensor([r[:5] for r in rows])
    mask = torch.tensor([r[5] for r in rows])
    return FakeRadar(xyz=t[None, :, :3].repeat(B, 1, 1), vr=t[None, :, 3].repeat(B, 1),
                     conf=t[None, :, 4].repeat(B, 1), mask=mask[None].repeat(B, 1))


def _metric(out, m):
    return query_centers(out['query_bbox'], m.pc_range)


# ----------------------------------------------------------------------------- uniform
@pytest.mark.parametrize('num', [900, 40, 7, 1])
def test_uniform_grid_covers_pc_range(num):
    pts = bev_grid(num, PC_RANGE, 3.0)
    assert pts.shape == (num, 3) and torch.all(pts[:, 2] == 3.0)
    assert len(torch.unique(pts[:, :2], dim=0)) == num
    lo, hi = torch.tensor(PC_RANGE[:2]), torch.tensor(PC_RANGE[3:5])
    assert torch.all(pts[:, :2] > lo) and torch.all(pts[:, :2] < hi)
    if num >= 40:
        # near-square cells: every point of the range is within one cell diagonal
        cell = math.sqrt((hi - lo).prod().item() / num)
        probe = lo + (hi - lo) * torch.rand(2000, 2, generator=torch.Generator().manual_seed(0))
        d = torch.cdist(probe, pts[:, :2]).min(1).values
        assert d.max() < 1.5 * cell, (d.max(), cell)
    if num == 900:  # 40 m x 50 m: the factor pair closest to aspect 0.8 is 25 x 36
        xs, ys = torch.unique(pts[:, 0]), torch.unique(pts[:, 1])
        assert (len(xs), len(ys)) == (25, 36)
        # cell centres: half a cell from the edges
        assert abs(xs.min().item() - (-20 + 20 / 25)) < 1e-4
        assert abs(ys.max().item() - (40 - 25 / 36)) < 1e-4


def test_uniform_mode_state():
    m = build(num_uniform=24)
    out = m(make_feats(), None, make_metas())
    qb, qf = out['query_bbox'], out['query_feat']
    assert qb.shape == (2, 24, 10) and qf.shape == (2, 24, EMBED)
    torch.testing.assert_close(_metric(out, m)[0], bev_grid(24, PC_RANGE, 3.0))
    torch.testing.assert_close(qb[..., 3:6], torch.tensor([0.5, 0.4, 0.2]).log().expand(2, 24, 3))
    assert torch.all(qb[..., 6] == 0) and torch.all(qb[..., 7] == 1)
    assert torch.all(qb[..., 8:] == 0)
    assert torch.all(out['query_source'] == SOURCE_UNIFORM)
    assert out['proposal'] is None and m.loss(out['proposal'], [], []) == {}


def test_learned_uniform_boxes_start_on_the_grid_and_learn():
    """SparseBEV's learned query boxes: the uniform block starts as the fixed grid with the
    size prior; a loss pulling every centre towards (5, 20, 8) and sizes towards 1 m moves
    the parameters (and the fixed version has none)."""
    m = build(num_uniform=24, num_radar=4, learn_uniform_boxes=True)
    fixed = build(num_uniform=24, num_radar=4)
    assert sum(p.numel() for p in m.parameters()) == \
        sum(p.numel() for p in fixed.parameters()) + 24 * 6
    out = m(make_feats(), hand_radar(), make_metas())
    torch.testing.assert_close(_metric(out, m)[0, :24], bev_grid(24, PC_RANGE, 3.0))
    torch.testing.assert_close(out['query_bbox'][..., 3:6],
                               torch.tensor([0.5, 0.4, 0.2]).log().expand(2, 28, 3))
    opt = torch.optim.Adam([m.uniform_box], lr=0.05)
    target = torch.tensor([5.0, 20.0, 8.0])
    for _ in range(50):
        out = m(make_feats(), hand_radar(), make_metas())
        loss = (_metric(out, m)[:, :24] - target).abs().mean() + \
            out['query_bbox'][:, :24, 3:6].abs().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    start = (bev_grid(24, PC_RANGE, 3.0) - target).abs().mean()
    assert (_metric(out, m)[0, :24] - target).abs().mean() < 0.5 * start
    assert out['query_bbox'][0, :24, 3:6].abs().max() < 0.2       # from |log 0.2| = 1.6
    # the radar block keeps the prior size
    torch.testing.assert_close(out['query_bbox'][0, 24:, 3:6],
                               torch.tensor([0.5, 0.4, 0.2]).log().expand(4, 3))


# ----------------------------------------------------------------------------- radar
def test_radar_filter_velocity_fov_confidence():
    m = build(num_uniform=4, num_radar=3)
    out = m(make_feats(), hand_radar(), make_metas())
    assert out['query_bbox'].shape == (2, 7, 10)
    xyz = _metric(out, m)[:, 4:]
    src = out['query_source'][:, 4:]
    torch.testing.assert_close(xyz[:, 0], torch.tensor([1.0, 15.0, 3.0]).expand(2, 3))
    torch.testing.assert_close(xyz[:, 1], torch.tensor([-2.0, 10.0, 2.0]).expand(2, 3))
    assert src.tolist() == [[SOURCE_RADAR, SOURCE_RADAR, SOURCE_FILLED]] * 2
    # the unfilled slot takes its fill-grid position, zero velocity
    torch.testing.assert_close(xyz[:, 2], m.radar_fill_xyz[2].expand(2, 3))
    assert torch.all(out['query_bbox'][:, 6, 8:] == 0)
    # without the velocity filter the static / fast points (conf 40, 30) win
    m2 = build(num_uniform=4, num_radar=3, radar_velocity_range=None)
    xyz2 = _metric(m2(make_feats(), hand_radar(), make_metas()), m2)[0, 4:]
    torch.testing.assert_close(xyz2[:2], torch.tensor([[0.0, 20.0, 4.0]] * 2))
    torch.testing.assert_close(xyz2[2], torch.tensor([1.0, 15.0, 3.0]))


def test_radar_rank_by_snr_prefers_the_stronger_echo():
    """A (1, 15, 3) rcs 10 dBsm and E (-2, 10, 2) rcs 5 from the radar at (0.1, 0, 0.8):
    by rcs A leads; by SNR (rcs - 40 log10 R) E does: 5 - 40 log10 10.29 = -35.49 against
    10 - 40 log10 15.19 = -37.26."""
    origin = np.array([0.1, 0.0, 0.8])
    snr = {k: c - 40 * np.log10(np.linalg.norm(np.array(p) - origin))
           for k, p, c in [('A', (1.0, 15.0, 3.0), 10.0), ('E', (-2.0, 10.0, 2.0), 5.0)]}
    assert snr['E'] == pytest.approx(-35.49, abs=0.01) and snr['A'] == pytest.approx(
        -37.26, abs=0.01)
    for rank, first in [('conf', (1.0, 15.0, 3.0)), ('snr', (-2.0, 10.0, 2.0))]:
        m = build(num_uniform=4, num_radar=1, radar_rank=rank)
        xyz = _metric(m(make_feats(), hand_radar(), make_metas()), m)[0, 4]
        torch.testing.assert_close(xyz, torch.tensor(first))
    with pytest.raises(AssertionError, match='radar_rank'):
        build(radar_rank='rcs_per_m')


def test_radar_fov_uses_key_image():
    # a narrow key camera (fx large) keeps only the point near the optical axis
    m = build(num_uniform=0, num_radar=2)
    out = m(make_feats(), hand_radar(), make_metas(fx=1500.0))
    src = out['query_source'][0]
    assert src.tolist() == [SOURCE_RADAR, SOURCE_FILLED]
    torch.testing.assert_close(_metric(out, m)[0, 0], torch.tensor([1.0, 15.0, 3.0]))


def test_radar_doppler_velocity():
    origin = torch.tensor([1.0, 2.0, 0.5])
    u1 = torch.tensor([0.48, 0.8, 0.36])  # unit line of sight with elevation
    p1, p2 = origin + 10 * u1, origin + torch.tensor([0.0, 20.0, 0.0])
    radar = FakeRadar(xyz=torch.stack([p1, p2])[None], vr=torch.tensor([[-5.0, 2.5]]),
                      conf=torch.tensor([[2.0, 1.0]]), mask=torch.ones(1, 2, dtype=torch.bool))
    m = build(num_uniform=0, num_radar=2)
    out = m(make_feats(B=1), radar, make_metas(B=1, fx=200.0, radar_origin=origin.tolist()))
    assert out['query_source'][0].tolist() == [SOURCE_RADAR, SOURCE_RADAR]
    vel = out['query_bbox'][0, :, 8:]
    torch.testing.assert_close(vel, torch.tensor([[-2.4, -4.0], [0.0, 2.5]]), atol=1e-5, rtol=0)
    torch.testing.assert_close(_metric(out, m)[0], torch.stack([p1, p2]), atol=1e-4, rtol=0)


def test_zero_radar_points():
    m = build(num_uniform=4, num_radar=5)
    empty = FakeRadar(xyz=torch.zeros(2, 1, 3), vr=torch.zeros(2, 1), conf=torch.zeros(2, 1),
                      mask=torch.zeros(2, 1, dtype=torch.bool))
    for radar in (empty, None):
        out = m(make_feats(), radar, make_metas())
        assert out['query_bbox'].shape == (2, 9, 10)
        assert torch.all(out['query_source'][:, 4:] == SOURCE_FILLED)
        torch.testing.assert_close(_metric(out, m)[0, 4:], m.radar_fill_xyz)
    # one sample with points, one without
    r = hand_radar()
    r.mask[1] = False
    out = m(make_feats(), r, make_metas())
    assert (out['query_source'][0, 4:] == SOURCE_RADAR).sum() == 2
    assert torch.all(out['query_source'][1, 4:] == SOURCE_FILLED)


# ----------------------------------------------------------------------------- proposals
def test_proposal_queries_lie_on_rays_3d():
    m = build(num_uniform=4, num_proposal=12, proposal_head=HEAD)  # 3 proposals x 4 depths
    metas = make_metas(scale=0.5, crop=(10.0, 20.0))
    out = m(make_feats(), None, metas)
    assert out['query_bbox'].shape == (2, 16, 10)
    centres = out['proposal']['centers']  # (B, 3, 2)
    assert centres.shape == (2, 3, 2)
    xyz = _metric(out, m)[:, 4:]
    assert torch.all(out['query_source'][:, 4:] == SOURCE_PROPOSAL)
    l2i = torch.from_numpy(metas[0]['lidar2img'][0]).float()
    uv, depth = project_points(xyz, l2i)
    expect = centres.repeat_interleave(4, dim=1)
    assert (uv - expect).abs().max() < 2e-2
    assert torch.all(depth > 0)
    # 3D: heights differ along a ray (pitched camera); all inside the range
    assert (xyz[0, :4, 2].max() - xyz[0, :4, 2].min()) > 0.1
    n = out['query_bbox'][..., :3]
    assert torch.all(n > 0) and torch.all(n < 1)


def test_proposal_bev_mode_keeps_xy_fixed_height():
    torch.manual_seed(0)
    m3 = build(num_uniform=0, num_proposal=8, proposal_head=HEAD, clip_rays_to_range=False,
               proposal_depths=dict(depth_min=3.0, depth_max=12.0, num_depths=4))
    mb = build(num_uniform=0, num_proposal=8, proposal_head=HEAD, clip_rays_to_range=False,
               proposal_depths=dict(depth_min=3.0, depth_max=12.0, num_depths=4),
               proposal_mode='bev')
    mb.load_state_dict(m3.state_dict())
    feats, metas = make_feats(), make_metas()
    x3, xb = _metric(m3(feats, None, metas), m3), _metric(mb(feats, None, metas), mb)
    torch.testing.assert_close(xb[..., :2], x3[..., :2])
    torch.testing.assert_close(xb[..., 2], torch.full_like(xb[..., 2], 3.0))
    assert (x3[..., 2] - 3.0).abs().max() > 0.1
    # unclipped: camera depths are exactly the configured ones
    _, depth = project_points(x3, torch.from_numpy(metas[0]['lidar2img'][0]).float())
    torch.testing.assert_close(depth[0], torch.tensor([3.0, 6.0, 9.0, 12.0]).repeat(2),
                               atol=1e-4, rtol=0)


def test_zero_proposals():
    # scores all tiny -> every proposal slot filled
    m = build(num_uniform=4, num_proposal=8, proposal_head=HEAD, proposal_score_thr=1.1)
    out = m(make_feats(), None, make_metas())
    assert out['query_bbox'].shape == (2, 12, 10)
    assert torch.all(out['query_source'][:, 4:] == SOURCE_FILLED)
    torch.testing.assert_close(_metric(out, m)[0, 4:], m.proposal_fill_xyz)
    assert not out['proposal']['valid'].any()
    # num_proposal = 0 with a head: the head still runs (its loss trains it)
    m0 = build(num_uniform=4, num_proposal=0, proposal_head=HEAD)
    out0 = m0(make_feats(), None, make_metas())
    assert out0['query_bbox'].shape == (2, 4, 10) and 'heatmap' in out0['proposal']
    # more proposals asked than heatmap cells: padded as filled
    m1 = build(num_uniform=0, num_proposal=4 * 60, proposal_head=dict(HEAD),
               proposal_level=1)  # level 1 is 10 x 26 = 260 cells >= 60: all there
    feats = make_feats()
    feats[1] = feats[1][:, :, :5, :10]  # 50 cells < 60 proposals
    out1 = m1(feats, None, make_metas())
    assert out1['query_bbox'].shape == (2, 240, 10)
    assert torch.all(out1['query_source'][:, 200:] == SOURCE_FILLED)


@pytest.mark.parametrize('mode', ['uniform', 'rayformer', 'proposal3d', 'radar',
                                  'radar+proposal'])
def test_table_vi_modes_build_and_shape(mode):
    cfgs = {
        'uniform': dict(num_uniform=20),
        'rayformer': dict(num_uniform=8, num_proposal=12, proposal_mode='bev',
                          proposal_head=HEAD),
        'proposal3d': dict(num_uniform=8, num_proposal=12, proposal_head=HEAD),
        'radar': dict(num_uniform=8, num_radar=6),
        'radar+proposal': dict(num_uniform=8, num_radar=6, num_proposal=12,
                               proposal_head=dict(type='UAVProposalHead', head=HEAD,
                                                  level=1)),
    }
    m = build(**cfgs[mode])
    assert isinstance(m, RadarImageQueryInit)
    out = m(make_feats(), hand_radar(), make_metas())
    Q = m.num_queries
    assert out['query_bbox'].shape == (2, Q, 10) and out['query_feat'].shape == (2, Q, EMBED)
    assert torch.isfinite(out['query_bbox']).all() and torch.isfinite(out['query_feat']).all()
    if m.proposal_head is not None:
        assert isinstance(m.proposal_head, UAVProposalHead)


def test_gradients_to_embeddings_pe_and_proposal_head():
    m = build(num_uniform=4, num_radar=3, num_proposal=8, proposal_head=HEAD)
    feats = [f.requires_grad_(True) for f in make_feats()]
    metas = make_metas()
    out = m(feats, hand_radar(), metas)
    gts = [InstanceData(bboxes=torch.tensor([[100.0, 40.0, 140.0, 70.0]]),
                        labels=torch.tensor([0])),
           InstanceData(bboxes=torch.zeros(0, 4), labels=torch.zeros(0, dtype=torch.long))]
    losses = m.loss(out['proposal'], gts, metas)
    assert set(losses) == {'proposal_loss_center_heatmap', 'proposal_loss_wh',
                           'proposal_loss_offset'}
    total = (out['query_feat'] ** 2).mean() + sum(losses.values())
    total.backward()
    g = m.source_embed.weight.grad
    assert g is not None and torch.all(g.abs().sum(1) > 0)  # all three sources used
    assert m.pos_encoder[0].weight.grad.abs().sum() > 0
    for name, p in m.proposal_head.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name
    assert feats[0].grad.abs().sum() > 0  # reaches the image features (backbone)
    assert out['query_bbox'].grad_fn is None  # positions carry no gradient


# ----------------------------------------------------------------------------- heatmap prior
def test_heatmap_at_points_by_hand():
    """A 4 x 8 heatmap (stride 8 on a 32 x 64 input), 0.8 in cell (row 1, col 5), read
    through a camera with the platform frame as its own (fx = fy = 10, c = (32, 16)):
    (6, -2, 5) projects to pixel (44, 12), that cell's centre -> 0.8; (4, -2, 5) to (40, 12),
    half-way to the zero cell beside it -> 0.4; (-20, 0, 5) to (-8, 16), outside -> 0;
    (6, -2, -5) is behind the camera -> 0."""
    hm = torch.zeros(1, 1, 4, 8)
    hm[0, 0, 1, 5] = 0.8
    l2i = torch.tensor([[10.0, 0, 32, 0], [0, 10, 16, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    xyz = torch.tensor([[[6.0, -2, 5], [4, -2, 5], [-20, 0, 5], [6, -2, -5]]])
    got = heatmap_at_points(hm, xyz, l2i[None], (32, 64))
    assert torch.allclose(got, torch.tensor([[0.8, 0.4, 0.0, 0.0]]), atol=1e-6)
    two = torch.cat([hm, torch.full_like(hm, 0.1)], 1)    # the max over classes
    assert torch.allclose(heatmap_at_points(two, xyz, l2i[None], (32, 64)),
                          torch.tensor([[0.8, 0.45, 0.0, 0.0]]), atol=1e-6)


def test_heatmap_prior_starts_neutral_and_learns():
    m = build(num_uniform=4, num_radar=3, num_proposal=8, proposal_head=HEAD)
    p = build(num_uniform=4, num_radar=3, num_proposal=8, proposal_head=HEAD,
              heatmap_prior=True)
    p.init_weights()
    missing, unexpected = p.load_state_dict(m.state_dict(), strict=False)
    assert all(k.startswith('heatmap_embed.') for k in missing) and not unexpected
    feats, metas = make_feats(), make_metas()
    out_m, out_p = m(feats, hand_radar(), metas), p(feats, hand_radar(), metas)
    assert torch.equal(out_m['query_feat'], out_p['query_feat'])   # zero last layer
    (out_p['query_feat'] ** 2).mean().backward()
    assert p.heatmap_embed[-1].weight.grad.abs().sum() > 0
    # with a trained (here: set) last layer the feature moves by the heatmap value
    with torch.no_grad():
        p.heatmap_embed[-1].bias.fill_(1.0)
    assert not torch.equal(m(feats, hand_radar(), metas)['query_feat'],
                           p(feats, hand_radar(), metas)['query_feat'])


def test_heatmap_prior_needs_a_proposal_head():
    with pytest.raises(ValueError, match='heatmap_prior needs a proposal_head'):
        build(heatmap_prior=True)


# ----------------------------------------------------------------------------- head
def _bump_feats(centre_uv, in_hw=(128, 192), seed=0):
    """Two FPN levels (stride 4, 8); the object's bump only on level 1 (stride 8)."""
    g = torch.Generator().manual_seed(seed)
    f0 = 0.1 * torch.randn(1, C_FEAT, in_hw[0] // 4, in_hw[1] // 4, generator=g)
    f1 = 0.1 * torch.randn(1, C_FEAT, in_hw[0] // 8, in_hw[1] // 8, generator=g)
    ys, xs = torch.meshgrid(torch.arange(f1.shape[2]).float(), torch.arange(f1.shape[3]).float(),
                            indexing='ij')
    cx, cy = centre_uv[0] / 8 - 0.5, centre_uv[1] / 8 - 0.5
    f1[0, 0] += torch.exp(-((xs - cx) ** 2 + (ys - cy) ** 2) / 4.0)
    return [f0, f1]


def test_proposal_head_overfits_one_box():
    torch.manual_seed(0)
    head = MODELS.build(dict(type='UAVProposalHead', head=dict(HEAD, feat_channels=8),
                             level=1, num_proposals=5))
    box = torch.tensor([[70.0, 40.0, 102.0, 62.0]])
    centre = torch.tensor([86.0, 51.0])
    gts = [InstanceData(bboxes=box, labels=torch.tensor([0]))]
    metas = [dict(batch_input_shape=(128, 192), img_shape=(128, 192))]
    feats = _bump_feats(centre)
    opt = torch.optim.Adam(head.parameters(), lr=2e-2)
    hist = []
    for _ in range(30):
        losses = head.loss(head(feats), gts, metas)
        loss = sum(losses.values())
        opt.zero_grad()
        loss.backward()
        opt.step()
        hist.append(loss.item())
    assert hist[-1] < 0.5 * hist[0], hist[::5]
    props = head.get_proposals(head(feats), metas)
    assert props['centers'].shape == (1, 5, 2)
    # level 1 = stride 8: within one cell of the box centre
    assert (props['centers'][0, 0] - centre).norm() < 8.0, props['centers'][0, 0]
    assert props['scores'][0, 0] > props['scores'][0, 1]


def test_proposal_head_ignores_zero_area_boxes():
    torch.manual_seed(0)
    head = UAVProposalHead(head=HEAD, level=1)
    metas = [dict(batch_input_shape=(128, 192))]
    feats = _bump_feats(torch.tensor([86.0, 51.0]))
    out = head(feats)
    good = torch.tensor([[70.0, 40.0, 102.0, 62.0]])
    bad = torch.tensor([[192.0, 10.0, 192.0, 50.0],   # outside the crop: clipped to zero
                        [20.0, 30.0, 60.0, 30.0]])    # zero height
    l_good = head.loss(out, [InstanceData(bboxes=good, labels=torch.tensor([0]))], metas)
    l_mix = head.loss(out, [InstanceData(bboxes=torch.cat([good, bad]),
                                         labels=torch.tensor([0, 0, 0]))], metas)
    for k in l_good:
        torch.testing.assert_close(l_mix[k], l_good[k])
    l_none = head.loss(out, [InstanceData(bboxes=bad, labels=torch.tensor([0, 0]))], metas)
    assert torch.isfinite(l_none['proposal_loss_center_heatmap'])
    assert l_none['proposal_loss_wh'] == 0 and l_none['proposal_loss_offset'] == 0


def test_proposal_head_builds_under_mmdet3d_scope():
    """Configs run with default_scope='mmdet3d': CenterNetHead's own loss names must still
    resolve (they live in mmdet's registry)."""
    from mmengine.registry import DefaultScope
    with DefaultScope.overwrite_default_scope('mmdet3d'):
        head = MODELS.build(dict(type='UAVProposalHead', head=HEAD))
    assert type(head.head.loss_center_heatmap).__name__ == 'GaussianFocalLoss'
