"""RadarPillarBEVEncoder: pillars, mmdet3d's PillarFeatureNet / PointPillarsScatter, convs."""
import torch

PCR = (-8.0, 0.0, -1.0, 8.0, 8.0, 2.0)


def _enc(in_channels=6):
    from srcf_uav.models.radar_pillar_bev import RadarPillarBEVEncoder
    torch.manual_seed(0)
    m = RadarPillarBEVEncoder(in_channels=in_channels, pc_range=PCR, pillar_size=(1.0, 1.0),
                              max_points_per_pillar=4, max_pillars=100, pfn_channels=(8,),
                              bev_channels=(8, 8, 4), pfn_norm_cfg=dict(type='GN', num_groups=2),
                              norm_cfg=dict(type='GN', num_groups=2))
    m.init_weights()
    return m


def test_pillar_scatter_to_the_right_cell():
    """(2.3, 5.7) on a 1 m grid from (-8, 0): ix = floor(10.3) = 10, iy = 5; a point
    outside the range is dropped; sample 1 has no point."""
    m = _enc()
    pts = [torch.tensor([[2.3, 5.7, 0.4, 5.0, 1.0, -0.1], [2.6, 5.2, 1.4, 0.0, 1.0, 0.0],
                         [30.0, 5.0, 0.0, 0.0, 0.0, 0.0]]), torch.zeros(0, 6)]
    bev = m.pillar_bev(pts)
    assert bev.shape == (2, 8, 8, 16)
    nz = bev.abs().sum(1).nonzero().tolist()
    assert nz == [[0, 5, 10]], nz
    assert bev[1].abs().sum() == 0


def test_radar_z_changes_the_pillar_feature():
    m = _enc()
    a = m.pillar_bev([torch.tensor([[2.3, 5.7, 0.4, 5.0, 1.0, 0.0]])])
    b = m.pillar_bev([torch.tensor([[2.3, 5.7, 1.6, 5.0, 1.0, 0.0]])])
    assert not torch.allclose(a[0, :, 5, 10], b[0, :, 5, 10])


def test_forward_radar_features_and_gradients():
    m = _enc(in_channels=5)
    pts = [torch.tensor([[2.3, 5.7, 0.4, 5.0, 1.0], [-3.0, 2.0, 0.0, -5.0, -2.0]]),
           torch.zeros(0, 5)]
    out = m(pts)
    assert out.bev.shape == (2, 4, 8, 16) and out.feats.shape == (2, 2, 4)
    assert out.mask.tolist() == [[True, True], [False, False]]
    assert torch.allclose(out.xyz[0, 1], torch.tensor([-3.0, 2.0, 0.0]))
    assert out.conf[0, 0] == 5.0 and out.vr[0, 1] == -2.0
    assert out.feats[1].abs().sum() == 0                   # padding
    (out.bev.sum() + out.feats.sum()).backward()
    missing = [n for n, p in m.named_parameters() if p.grad is None or p.grad.abs().sum() == 0]
    assert not missing, missing
    empty = m([torch.zeros(0, 5)])                         # no pillar in the batch
    assert empty.bev.shape == (1, 4, 8, 16) and empty.mask.sum() == 0


def test_conv_gru_over_the_sweeps():
    """Sweeps by dt at 0.05 s: dt 0 -> 0, -0.1 -> 2, -0.3 -> 3 (clamped); each sweep's
    pillar map is filled only by its points; the ConvGRU's output depends on the old sweep
    (the newest alone gives another map) and trains."""
    from srcf_uav.models.radar_pillar_bev import RadarPillarBEVEncoder
    torch.manual_seed(0)
    m = RadarPillarBEVEncoder(in_channels=6, pc_range=PCR, pillar_size=(1.0, 1.0),
                              pfn_channels=(8,), bev_channels=(8, 8, 4),
                              pfn_norm_cfg=dict(type='GN', num_groups=2),
                              norm_cfg=dict(type='GN', num_groups=2), num_sweeps=4,
                              sweep_period=0.05, temporal=dict(type='RadarConvGRU', channels=4))
    m.init_weights()
    pts = torch.tensor([[2.3, 5.7, 0.4, 5.0, 1.0, 0.0], [-3.5, 2.5, 0.0, 1.0, -1.0, -0.1],
                        [0.5, 0.5, 0.0, 1.0, 1.0, -0.3]])
    assert m.sweep_index(pts).tolist() == [0, 2, 3]
    split = [pts[m.sweep_index(pts) == t] for t in range(4)]
    per_sweep = m.pillar_bev(split).abs().sum(1)                   # (T, Y, X)
    assert per_sweep.nonzero().tolist() == [[0, 5, 10], [2, 2, 4], [3, 0, 8]]
    out = m([pts])
    newest = m([pts[:1]])
    assert out.bev.shape == (1, 4, 8, 16) and not torch.allclose(out.bev, newest.bev)
    out.bev.sum().backward()
    assert m.temporal.gates.weight.grad.abs().sum() > 0
    assert m.temporal.candidate.weight.grad.abs().sum() > 0
