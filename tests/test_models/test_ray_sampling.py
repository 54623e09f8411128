"""Ray-distributed sampling in the images and in a BEV map."""

import torch
from _detector_factory import camera


def _ray_sampling(**kw):
    from srcf_uav.models.ray_sampling import RaySpatialTemporalSampling
    m = RaySpatialTemporalSampling(embed_dims=16, num_groups=2, num_points=2,
                                   num_ray_points=3, num_levels=2, **kw)
    m.init_weights()
    return m


def test_ray_directions_and_shifts():
    from srcf_uav.models.ray_sampling import ray_directions, ray_shifts
    c = torch.tensor([[[4.0, 3.0, 7.0], [1.0, 11.0, 0.0]]])
    d = ray_directions(c, torch.tensor([[1.0, -1.0, 2.0]]))
    assert torch.allclose(d, torch.tensor([[[0.6, 0.8, 0.0], [0.0, 1.0, 0.0]]]))
    assert ray_shifts(5).tolist() == [-1.0, -0.5, 0.0, 0.5, 1.0] and ray_shifts(1).tolist() == [0]


def test_image_points_lie_along_the_ray():
    """Zero offsets: the 3 ray points of every (group, point) are centre + s r u,
    s = -1, 0, 1 (r = 2 m, u the camera ray in BEV; z unchanged)."""
    m = _ray_sampling()
    torch.nn.init.zeros_(m.sampling_offset.bias)
    q = torch.randn(1, 1, 16)
    c = torch.tensor([[[3.0, 4.0, 2.0]]])
    u = torch.tensor([[[0.6, 0.8, 0.0]]])
    m._ray = (u, 2.0)
    pts = m.sampling_points(q, c, torch.ones(1, 1, 3), torch.zeros(1, 1))
    m._ray = None
    assert pts.shape == (1, 1, 2, 6, 3)
    expect = torch.tensor([[1.8, 2.4, 2.0], [3.0, 4.0, 2.0], [4.2, 5.6, 2.0]])
    assert torch.allclose(pts[0, 0, 1].view(2, 3, 3), expect.expand(2, 3, 3), atol=1e-6)


def test_image_sampling_shapes_and_gradients():
    m = _ray_sampling()
    B, Q, V, H, W = 2, 5, 3, 32, 64
    l2i = torch.as_tensor(camera(H, W), dtype=torch.float32).expand(B, V, 4, 4)
    feats = [torch.randn(B, V, 16, H // s, W // s, requires_grad=True) for s in (4, 8)]
    q = torch.randn(B, Q, 16, requires_grad=True)
    c = torch.tensor([0.0, 10.0, 0.0]) + torch.randn(B, Q, 3)
    from srcf_uav.models.ray_sampling import ray_directions
    ray = ray_directions(c, torch.zeros(B, 3))
    out = m(q, c, torch.ones(B, Q, 3), torch.zeros(B, Q), torch.zeros(B, Q, 2), feats, l2i,
            torch.zeros(B, V), (H, W), ray_dir=ray, ray_radius=1.5)
    assert out.shape == (B, Q, 2, V * 2 * 3, 8)
    out.sum().backward()
    assert m.sampling_offset.weight.grad.abs().sum() > 0
    assert m.level_weight.weight.grad.abs().sum() > 0 and feats[0].grad.abs().sum() > 0
    assert m._ray is None


def test_bev_sampling_reads_the_cell_and_gradients():
    """A one-hot BEV cell (ix 5, iy 2 of a 1 m grid over x -8..8, y 0..6: centre (-2.5,
    2.5)) is read in full by a query there with zero offsets and one ray point; the
    output projection set to the identity passes it on."""
    from srcf_uav.models.ray_sampling import RayBEVSampling
    m = RayBEVSampling(embed_dims=4, bev_channels=4, num_heads=2, num_points=1,
                       num_ray_points=1, pc_range=(-8.0, 0.0, -1.0, 8.0, 6.0, 1.0))
    m.init_weights()
    torch.nn.init.zeros_(m.sampling_offset.bias)
    with torch.no_grad():
        m.out_proj.weight.copy_(torch.eye(4))
        m.out_proj.bias.zero_()
    bev = torch.zeros(1, 4, 6, 16)
    bev[0, :, 2, 5] = torch.tensor([1.0, 2.0, 3.0, 4.0])
    c = torch.tensor([[[-2.5, 2.5, 0.0], [-2.0, 2.5, 0.0]]])
    ray = torch.tensor([[[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]])
    out = m(torch.zeros(1, 2, 4), c, ray, 3.0, bev)
    assert torch.allclose(out[0, 0], torch.tensor([1.0, 2.0, 3.0, 4.0]), atol=1e-5)
    # half a cell off in x: bilinear -> half of it
    assert torch.allclose(out[0, 1], torch.tensor([0.5, 1.0, 1.5, 2.0]), atol=1e-5)

    m2 = RayBEVSampling(embed_dims=8, bev_channels=4, num_heads=2, num_points=2,
                        num_ray_points=3, pc_range=(-8.0, 0.0, -1.0, 8.0, 6.0, 1.0))
    m2.init_weights()
    q = torch.randn(1, 2, 8, requires_grad=True)
    bev = torch.randn(1, 4, 6, 16, requires_grad=True)
    pts = m2.sampling_locations(q, c, ray, 3.0)
    assert pts.shape == (1, 2, 2, 6, 2)
    # ray points s = -1, 0, 1 times r = 3 m along +x around each offset point
    assert torch.allclose(pts[0, 0, 0, 2] - pts[0, 0, 0, 0], torch.tensor([6.0, 0.0]))
    out = m2(q, c, ray, 3.0, bev)
    assert out.shape == (1, 2, 8)
    out.sum().backward()
    assert bev.grad.abs().sum() > 0 and m2.sampling_offset.weight.grad.abs().sum() > 0
    assert m2.attn_weight.weight.grad.abs().sum() > 0
