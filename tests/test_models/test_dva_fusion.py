"""DVAFusion: eq. (5) of the paper, masking, invariances, alpha/beta behaviour, gradients."""
import math

import numpy as np
import pytest
import torch
from mmdet3d.registry import MODELS

from srcf_uav.models.dva_fusion import DVAFusion, radial_velocity
from srcf_uav.models.radar_encoder import RadarFeatures


def _radar(feats, xyz, vr, mask):
    return RadarFeatures(feats=feats, xyz=xyz, vr=vr, conf=torch.zeros_like(vr), mask=mask)


def _random_module(C, heads, K, seed=0, **kw):
    torch.manual_seed(seed)
    m = DVAFusion(embed_dims=C, num_heads=heads, num_points=K, dropout=0.0, **kw)
    # Non-trivial norm affine so the reference must apply it too.
    with torch.no_grad():
        m.norm.weight.uniform_(0.5, 1.5)
        m.norm.bias.uniform_(-0.5, 0.5)
    return m.eval()


def _reference(m, qf, qxyz, qvel, feats, xyz, vr, mask, origin):
    """Eq. (5) with explicit loops in float64 numpy, from the module's own weights."""
    def np64(t):
        return 0. if t is None else t.detach().double().numpy()
    W = {n: (np64(getattr(m, n).weight), np64(getattr(m, n).bias))
         for n in ('q_proj', 'k_proj', 'v_proj', 'out_proj')}
    ln_w = m.norm.weight.detach().double().numpy()
    ln_b = m.norm.bias.detach().double().numpy()
    qf, qxyz, qvel, feats, xyz, vr, mask, origin = (
        t.detach().double().numpy() if t.dtype != torch.bool else t.numpy()
        for t in (qf, qxyz, qvel, feats, xyz, vr, mask, origin))
    B, Q, C = qf.shape
    H = m.num_heads
    dh = C // H
    out = np.zeros((B, Q, C))
    for b in range(B):
        real = [n for n in range(mask.shape[1]) if mask[b, n]]
        for i in range(Q):
            lq = qxyz[b, i]
            dists = {n: math.sqrt(sum((lq[c] - xyz[b, n, c]) ** 2 for c in range(3)))
                     for n in real}
            nbrs = sorted(real, key=lambda n: dists[n])[:m.num_points]
            los = lq - origin[b]
            los = los / np.linalg.norm(los)
            v_q = qvel[b, i, 0] * los[0] + qvel[b, i, 1] * los[1]
            q = W['q_proj'][0] @ qf[b, i] + W['q_proj'][1]
            attn = np.zeros(C)
            if nbrs:
                for h in range(H):
                    sl = slice(h * dh, (h + 1) * dh)
                    logits, values = [], []
                    for n in nbrs:
                        k = W['k_proj'][0] @ feats[b, n] + W['k_proj'][1]
                        v = W['v_proj'][0] @ feats[b, n] + W['v_proj'][1]
                        dv = v_q - vr[b, n]
                        if m.wrap_vmax is not None:
                            vm = m.wrap_vmax
                            dv = (dv + vm) % (2 * vm) - vm
                        logit = float(q[sl] @ k[sl]) / math.sqrt(dh)
                        logit -= m.alpha * dists[n]
                        logit -= m.beta * abs(dv)
                        logits.append(logit)
                        values.append(v[sl])
                    e = np.exp(np.array(logits) - max(logits))
                    w = e / e.sum()
                    attn[sl] = sum(wk * vk for wk, vk in zip(w, values))
                branch = W['out_proj'][0] @ attn + W['out_proj'][1]
            else:
                branch = np.zeros(C)
            x = qf[b, i] + branch
            x = (x - x.mean()) / math.sqrt(x.var() + m.norm.eps)
            out[b, i] = x * ln_w + ln_b
    return out


def _case(seed=1, B=2, Q=2, N=5, C=4, n_real=(5, 3)):
    g = torch.Generator().manual_seed(seed)
    qf = torch.randn(B, Q, C, generator=g)
    qxyz = torch.randn(B, Q, 3, generator=g) * 2 + torch.tensor([0., 8., 1.])
    qvel = torch.randn(B, Q, 2, generator=g) * 3
    feats = torch.randn(B, N, C, generator=g) * 2
    xyz = torch.randn(B, N, 3, generator=g) * 2 + torch.tensor([0., 8., 1.])
    vr = torch.randn(B, N, generator=g) * 3
    mask = torch.arange(N)[None] < torch.tensor(n_real)[:, None]
    origin = torch.randn(B, 3, generator=g) * 0.5
    return qf, qxyz, qvel, feats, xyz, vr, mask, origin


@pytest.mark.parametrize('heads,K,wrap', [(1, 3, None), (2, 3, None), (2, 4, None),
                                          (2, 3, 2.0)])
def test_matches_eq5_by_hand(heads, K, wrap):
    # Sample 1 has 3 real points: with K = 4 its surplus slot must be masked.
    m = _random_module(4, heads, K, alpha=0.7, beta=0.3, wrap_vmax=wrap)
    qf, qxyz, qvel, feats, xyz, vr, mask, origin = case = _case()
    out = m(qf, qxyz, qvel, _radar(feats, xyz, vr, mask), origin)
    ref = _reference(m, *case)
    np.testing.assert_allclose(out.detach().numpy(), ref, rtol=1e-4, atol=1e-5)


def test_reference_is_sensitive():
    # Guard against a reference that trivially agrees: the terms must matter.
    m = _random_module(4, 2, 3, alpha=0.7, beta=0.3)
    case = _case()
    base = _reference(m, *case)
    m.beta = 0.0
    assert not np.allclose(base, _reference(m, *case), atol=1e-4)
    m.beta, m.alpha = 0.3, 0.0
    assert not np.allclose(base, _reference(m, *case), atol=1e-4)


def test_radial_velocity():
    xyz = torch.tensor([[[3., 4., 0.], [0., 0., 5.]]])
    vel = torch.tensor([[[1., 2.], [7., 7.]]])
    v = radial_velocity(xyz, vel, torch.zeros(1, 3))
    torch.testing.assert_close(v, torch.tensor([[(3 + 8) / 5, 0.]]))
    # The line of sight starts at the radar, not at the platform origin.
    v = radial_velocity(xyz, vel, torch.tensor([[3., 0., 0.]]))
    torch.testing.assert_close(v[0, 0], torch.tensor(2.))


@pytest.mark.parametrize('K', [3, 7])  # 7 > 5 real points: padded slots are gathered
def test_padding_is_ignored_even_nan(K):
    m = _random_module(4, 2, K)
    qf, qxyz, qvel, feats, xyz, vr, mask, origin = _case(n_real=(5, 5))
    ref = m(qf, qxyz, qvel, _radar(feats, xyz, vr, mask), origin)
    pad = 4
    g = torch.Generator().manual_seed(5)
    # Padding near the queries (would be nearest if not masked), then NaN/inf garbage.
    feats_p = torch.cat([feats, torch.randn(2, pad, 4, generator=g) * 100], 1)
    xyz_p = torch.cat([xyz, qxyz[:, :1].expand(-1, pad, -1).clone()], 1)
    vr_p = torch.cat([vr, torch.randn(2, pad, generator=g)], 1)
    mask_p = torch.cat([mask, torch.zeros(2, pad, dtype=torch.bool)], 1)
    out = m(qf, qxyz, qvel, _radar(feats_p, xyz_p, vr_p, mask_p), origin)
    torch.testing.assert_close(out, ref)

    feats_p[:, 5:] = float('nan')
    xyz_p[:, 5:] = float('inf')
    xyz_p[:, -1] = float('nan')
    vr_p[:, 5:] = float('nan')
    qxyz = qxyz.clone().requires_grad_(True)
    qvel = qvel.clone().requires_grad_(True)
    out = m(qf, qxyz, qvel, _radar(feats_p.requires_grad_(True), xyz_p, vr_p, mask_p), origin)
    torch.testing.assert_close(out, ref)
    out.sum().backward()
    assert torch.isfinite(qxyz.grad).all() and torch.isfinite(qvel.grad).all()
    assert torch.isfinite(feats_p.grad).all()


def test_permutation_invariant():
    m = _random_module(8, 2, 3)
    qf, qxyz, qvel, feats, xyz, vr, mask, origin = _case(C=8, N=7, n_real=(7, 4))
    ref = m(qf, qxyz, qvel, _radar(feats, xyz, vr, mask), origin)
    perm = torch.randperm(7, generator=torch.Generator().manual_seed(3))
    out = m(qf, qxyz, qvel, _radar(feats[:, perm], xyz[:, perm], vr[:, perm], mask[:, perm]),
            origin)
    torch.testing.assert_close(out, ref)


def _two_point_weights(m, xyz, vr, qxyz=(0., 10., 0.), qvel=(0., 3.)):
    """Weights (heads,) of 2 points with identical features for 1 query."""
    C = m.embed_dims
    feat = torch.randn(1, 1, C).expand(1, 2, C)  # same feature -> same q.k term
    radar = _radar(feat, torch.tensor([xyz]), torch.tensor([vr]),
                   torch.ones(1, 2, dtype=torch.bool))
    with torch.no_grad():
        _, w, idx, _ = m.attention(torch.randn(1, 1, C), torch.tensor([[qxyz]]),
                                   torch.tensor([[qvel]]), radar, torch.zeros(1, 3))
    order = idx[0, 0].argsort()  # slot -> point index
    return w[0, 0][:, order]  # (H, 2), column j = point j


def test_alpha_prefers_nearer_points():
    # Point 0 at 0.5 m, point 1 at 2.5 m from the query; same velocity.
    xyz = [[0., 10.5, 0.], [0., 12.5, 0.]]
    ratios = []
    for alpha in (0.0, 0.5, 2.0):
        m = _random_module(8, 2, 2, alpha=alpha, beta=0.5)
        w = _two_point_weights(m, xyz, [3., 3.])
        # Hand value: w_near / w_far = exp(alpha * (d_far - d_near)).
        torch.testing.assert_close(w[:, 0] / w[:, 1], torch.full((2,), math.exp(alpha * 2.0)))
        ratios.append(float(w[0, 0]))
    assert ratios[0] == pytest.approx(0.5) and ratios[0] < ratios[1] < ratios[2]


def test_beta_prefers_velocity_consistent_points():
    # Query at 10 m north moving north at 3 m/s: v_q = +3. Both points 1 m away.
    xyz = [[1., 10., 0.], [-1., 10., 0.]]
    vr = [3., 0.]
    prev = None
    for beta in (0.0, 0.5, 2.0):
        m = _random_module(8, 2, 2, alpha=0.5, beta=beta)
        w = _two_point_weights(m, xyz, vr)
        torch.testing.assert_close(w[:, 0] / w[:, 1], torch.full((2,), math.exp(beta * 3.0)))
        assert prev is None or float(w[0, 0]) > prev
        prev = float(w[0, 0])
    # Without the velocity term beta does nothing.
    m = _random_module(8, 2, 2, alpha=0.5, beta=2.0, use_velocity=False)
    torch.testing.assert_close(_two_point_weights(m, xyz, vr)[:, 0], torch.full((2,), 0.5))


def test_wrap_vmax_aliases_velocity():
    # v_q = +3 with v_max = 2 aliases to -1: the point measuring -1 is consistent.
    xyz = [[1., 10., 0.], [-1., 10., 0.]]
    m = _random_module(8, 2, 2, alpha=0.5, beta=1.0, wrap_vmax=2.0)
    w = _two_point_weights(m, xyz, [-1., 0.])
    torch.testing.assert_close(w[:, 0] / w[:, 1], torch.full((2,), math.exp(1.0)))
    m.wrap_vmax = None  # unwrapped: gap 4 vs 3, the other point wins
    w = _two_point_weights(m, xyz, [-1., 0.])
    torch.testing.assert_close(w[:, 0] / w[:, 1], torch.full((2,), math.exp(-1.0)))


def test_zero_radar_points_is_residual():
    m = _random_module(4, 2, 3)
    qf, qxyz, qvel, feats, xyz, vr, mask, origin = _case(n_real=(5, 0))
    qf.requires_grad_(True)
    radar = _radar(feats, xyz, vr, mask)
    out = m(qf, qxyz, qvel, radar, origin)
    assert torch.isfinite(out).all()
    torch.testing.assert_close(out[1], m.norm(qf[1]))
    _, w, _, valid = m.attention(qf, qxyz, qvel, radar, origin)
    assert not valid[1].any() and (w[1] == 0).all() and valid[0].all()
    assert not torch.allclose(out[0], m.norm(qf[0]))
    out.sum().backward()
    assert torch.isfinite(qf.grad).all()
    # Whole batch without points (N = 1, all padding).
    out = m(qf, qxyz, qvel, _radar(feats[:, :1], xyz[:, :1], vr[:, :1],
                                   torch.zeros(2, 1, dtype=torch.bool)), origin)
    torch.testing.assert_close(out, m.norm(qf))


def test_bev_distance():
    m = _random_module(4, 1, 1, distance_in='bev', alpha=1.0, beta=0.0)
    # Point 0 is nearer in 3D, point 1 in BEV.
    xyz = torch.tensor([[[0., 11., 0.], [0., 10.5, 5.]]])
    radar = _radar(torch.randn(1, 2, 4), xyz, torch.zeros(1, 2), torch.ones(1, 2, dtype=torch.bool))
    _, _, idx, _ = m.attention(torch.randn(1, 1, 4), torch.tensor([[[0., 10., 0.]]]),
                               torch.zeros(1, 1, 2), radar, torch.zeros(1, 3))
    assert idx.item() == 1
    m.distance_in = '3d'
    _, _, idx, _ = m.attention(torch.randn(1, 1, 4), torch.tensor([[[0., 10., 0.]]]),
                               torch.zeros(1, 1, 2), radar, torch.zeros(1, 3))
    assert idx.item() == 0


def test_gradients_reach_all_parameters_and_geometry():
    m = MODELS.build(dict(type='DVAFusion', embed_dims=8, num_heads=2, num_points=3,
                          dropout=0.1))
    m.train()
    qf, qxyz, qvel, feats, xyz, vr, mask, origin = _case(C=8, N=6, n_real=(6, 4))
    for t in (qf, qxyz, qvel, feats, xyz, vr):
        t.requires_grad_(True)
    out = m(qf, qxyz, qvel, _radar(feats, xyz, vr, mask), origin)
    assert out.shape == (2, 2, 8)
    (out * torch.randn_like(out)).sum().backward()
    for name, p in m.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name
    for t in (qf, qxyz, qvel, feats, xyz, vr):
        assert torch.isfinite(t.grad).all() and t.grad.abs().sum() > 0
    # Padded points get no gradient.
    assert (feats.grad[1, 4:] == 0).all() and (vr.grad[1, 4:] == 0).all()


def test_distance_term_alone_carries_centre_gradient():
    """Without the velocity term only alpha * ||l_q - l_r|| depends on the query centre.
    Read out through a fixed random projection (a LayerNorm output sums to 0 whatever its
    input, so its plain sum has no gradient): float64 gradcheck against finite
    differences, and a gradient far above rounding that vanishes with alpha = 0."""
    m = _random_module(8, 2, 3, use_velocity=False).double()
    qf, qxyz, qvel, feats, xyz, vr, mask, origin = (
        t.double() if t.is_floating_point() else t for t in _case(C=8, N=6, n_real=(6, 4)))
    radar = _radar(feats, xyz, vr, mask)
    readout = torch.randn(qf.shape, generator=torch.Generator().manual_seed(3),
                          dtype=torch.float64)

    def f(centres):
        return (m(qf, centres, qvel, radar, origin) * readout).sum()

    assert torch.autograd.gradcheck(f, (qxyz.clone().requires_grad_(True),))
    centres = qxyz.clone().requires_grad_(True)
    f(centres).backward()
    assert centres.grad.abs().max() > 1e-2, centres.grad
    m.alpha = 0.0
    centres.grad = None
    f(centres).backward()
    assert centres.grad is None or centres.grad.abs().max() < 1e-12


def test_config_validation():
    with pytest.raises(ValueError, match='distance_in'):
        DVAFusion(embed_dims=8, num_heads=2, distance_in='2.5d')
    with pytest.raises(ValueError, match='divisible'):
        DVAFusion(embed_dims=8, num_heads=3)
    with pytest.raises(ValueError, match='wrap_vmax'):
        DVAFusion(embed_dims=8, num_heads=2, wrap_vmax=0.)
