import torch
import torch.nn.functional as F

from srcf_uav.models.adaptive_mixing import AdaptiveMixing


def _mixing(random_generators=True, **kw):
    torch.manual_seed(0)
    cfg = dict(embed_dims=16, in_points=6, out_points=5, num_groups=2)
    cfg.update(kw)
    m = AdaptiveMixing(**cfg)
    m.init_weights()
    if random_generators:
        torch.nn.init.normal_(m.channel_generator.weight, std=0.1)
        torch.nn.init.normal_(m.point_generator.weight, std=0.1)
    return m


def _reference(m, x, q):
    """Query by query, group by group (no batching)."""
    B, Q, G, P, Cg = x.shape
    out = torch.empty_like(q)
    for b in range(B):
        for i in range(Q):
            g_in = q[b, i] if m.generator_dims is None else \
                q[b, i] @ m.generator_proj.weight.T
            mc = m.channel_generator(g_in).view(G, Cg, Cg)
            sp = m.point_generator(g_in).view(G, m.out_points, P)
            hs = []
            for g in range(G):
                h = F.relu(F.layer_norm(x[b, i, g] @ mc[g], (P, Cg)))
                h = F.relu(F.layer_norm(sp[g] @ h, (m.out_points, Cg)))
                hs.append(h.reshape(-1))
            out[b, i] = m.norm(q[b, i] + m.out_proj(torch.cat(hs)))
    return out


def test_shapes_and_matches_per_query_reference():
    m = _mixing()
    x, q = torch.randn(2, 3, 2, 6, 8), torch.randn(2, 3, 16)
    out = m(x, q)
    assert out.shape == (2, 3, 16)
    torch.testing.assert_close(out, _reference(m, x, q), atol=1e-5, rtol=1e-4)


def test_low_rank_generators_match_reference_and_factorise():
    m = _mixing(generator_dims=3)
    x, q = torch.randn(2, 3, 2, 6, 8), torch.randn(2, 3, 16)
    torch.testing.assert_close(m(x, q), _reference(m, x, q), atol=1e-5, rtol=1e-4)
    # the same as a full-rank mixing whose generator weights are the rank-3 products
    full = _mixing(random_generators=False)
    full.load_state_dict({k: v for k, v in m.state_dict().items()
                          if not k.startswith(('generator_proj', 'channel_generator.weight',
                                               'point_generator.weight'))}, strict=False)
    with torch.no_grad():
        for name in ('channel_generator', 'point_generator'):
            w = getattr(m, name).weight @ m.generator_proj.weight      # (N, r) @ (r, C)
            assert torch.linalg.matrix_rank(w) == 3
            getattr(full, name).weight.copy_(w)
            getattr(full, name).bias.copy_(getattr(m, name).bias)
    torch.testing.assert_close(full(x, q), m(x, q), atol=1e-5, rtol=1e-4)
    # parameters: C*r + r*(N_M + N_S) instead of C*(N_M + N_S) (biases alike)
    n_m, n_s = 2 * 8 * 8, 2 * 5 * 6
    assert sum(p.numel() for p in m.parameters()) - \
        sum(p.numel() for p in full.parameters()) == 16 * 3 + 3 * (n_m + n_s) - 16 * (n_m + n_s)


def test_low_rank_generators_learn_from_zero_init():
    """Zero second layers: the bottleneck gets its first gradient after one step."""
    m = _mixing(random_generators=False, generator_dims=3)
    x, q = torch.randn(1, 4, 2, 6, 8), torch.randn(1, 4, 16)
    target = torch.randn(1, 4, 16)
    opt = torch.optim.SGD(m.parameters(), lr=0.1)
    for _ in range(2):
        opt.zero_grad()
        (m(x, q) * target).sum().backward()
        opt.step()
    for name, p in m.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name
    m.norm = torch.nn.Identity()              # trained: the mixing depends on the query
    xs = torch.randn(1, 1, 2, 6, 8).expand(1, 2, 2, 6, 8)
    qs = torch.randn(1, 2, 16)
    mixed = m(xs, qs) - qs
    assert not torch.allclose(mixed[0, 0], mixed[0, 1], atol=1e-6)


def test_mixing_parameters_depend_on_the_query():
    x = torch.randn(1, 1, 2, 6, 8).expand(1, 2, 2, 6, 8)    # same samples for 2 queries
    q = torch.randn(1, 2, 16)
    for random_generators in (False, True):
        m = _mixing(random_generators)
        m.norm = torch.nn.Identity()          # look at out_proj(mix) = out - q
        mixed = m(x, q) - q
        same = torch.allclose(mixed[0, 0], mixed[0, 1], atol=1e-6)
        # init (zero generator weights): static parameters; trained: dynamic
        assert same is (not random_generators)


def test_generators_get_gradients_from_zero_init():
    m = _mixing(random_generators=False)
    x, q = torch.randn(1, 4, 2, 6, 8), torch.randn(1, 4, 16)
    (m(x, q) * torch.randn(1, 4, 16)).sum().backward()
    for name, p in m.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name


def test_flops_per_query_default():
    f = AdaptiveMixing.flops_per_query(256, 32, 128, 4)
    assert f['total'] == 4 * (256 * 64 * 64 + 256 * 32 * 128 + 32 * 64 * 64 + 128 * 32 * 64
                              + 128 * 64 * 256)


def test_flops_per_query_low_rank():
    f = AdaptiveMixing.flops_per_query(256, 32, 32, 4, generator_dims=64)
    assert f['generator_proj'] == 256 * 64
    assert f['channel_generator'] == 64 * 4 * 64 * 64
    assert f['point_generator'] == 64 * 4 * 32 * 32
    assert f['total'] == 256 * 64 + 4 * (64 * 64 * 64 + 64 * 32 * 32 + 32 * 64 * 64
                                         + 32 * 32 * 64 + 32 * 64 * 256)


def test_gradcheck():
    m = _mixing(embed_dims=4, in_points=3, out_points=2, num_groups=2).double()
    x = torch.randn(1, 2, 2, 3, 2, dtype=torch.double, requires_grad=True)
    q = torch.randn(1, 2, 4, dtype=torch.double, requires_grad=True)
    assert torch.autograd.gradcheck(m, (x, q), eps=1e-6, atol=1e-5)
    low = _mixing(embed_dims=4, in_points=3, out_points=2, num_groups=2,
                  generator_dims=2).double()
    assert torch.autograd.gradcheck(low, (x, q), eps=1e-6, atol=1e-5)
