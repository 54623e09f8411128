"""LSSViewTransform: radar painting at the projected cell, lift and index_add pooling."""
import torch
from _detector_factory import camera

PCR = (-8.0, 0.0, -1.0, 8.0, 8.0, 2.0)


def _lss(**kw):
    from srcf_uav.models.lss_view_transform import LSSViewTransform
    cfg = dict(in_channels=8, bev_channels=3, num_depth_bins=4, depth_range=(1.0, 11.0),
               pc_range=PCR, bev_cell=(1.0, 1.0), level=0, mid_channels=8,
               radar_channels=4, num_rcs_bins=4, rcs_range=(-20.0, 20.0),
               norm_cfg=dict(type='GN', num_groups=2))
    cfg.update(kw)
    m = LSSViewTransform(**cfg)
    m.init_weights()
    return m


def _l2i(B=1):
    return torch.as_tensor(camera(64, 160), dtype=torch.float32).expand(B, 4, 4)


def test_lid_bins():
    from srcf_uav.models.lss_view_transform import lid_bin_edges

    # e_i = 1 + 10 i (i + 1) / 20: spacing 1, 2, 3, 4 (linearly increasing)
    assert torch.allclose(lid_bin_edges(1.0, 11.0, 4), torch.tensor([1.0, 2.0, 4.0, 7.0, 11.0]))
    m = _lss()
    assert m.depth_bin(torch.tensor([0.5, 1.0, 3.9, 4.0, 10.9, 11.0])).tolist() == \
        [-1, 0, 1, 2, 3, -1]


def test_radar_painted_at_the_projected_cell_only():
    """Factory camera (fx = 80, c = (80, 32)) and stride 16: the point (2.5, 5, 0.5) is at
    camera depth 5 (bin 2 of 1, 2, 4, 7, 11), pixel (80 + 80 * 0.5, 32 - 80 * 0.1) =
    (120, 24) -> cell (row 1, col 7); rcs 7 dBsm -> bin 2 of 4 over -20..20. Only that
    cell is painted (RaCFormer paints the whole column)."""
    m = _lss()
    xyz = torch.tensor([[[2.5, 5.0, 0.5], [0.0, 3.0, 0.0]]])
    rcs = torch.tensor([[7.0, -30.0]])
    mask = torch.tensor([[True, False]])                  # the second is padding
    out = m.paint_radar(xyz, rcs, mask, _l2i(), (4, 10), (16.0, 16.0))
    assert out.shape == (1, 8, 4, 10)
    assert out[0, 2, 1, 7] == 1 and out[0, 4 + 2, 1, 7] == 1
    assert out.sum() == 2                                 # nothing else: not the column
    assert out[0, :, :, 7].sum() == 2


def test_pooling_into_the_hand_computed_cell_conserves_the_sum():
    """Cell (row 1, col 7) is pixel (120, 24): x_n = 0.5, y_n = -0.1; at bin 2's centre
    d = 5.5 it lifts to (2.75, 5.5, 0.55) -> BEV cell ix = floor(2.75 + 8) = 10, iy = 5."""
    m = _lss()
    fr = m.frustum(_l2i(), (4, 10), (16.0, 16.0))
    assert torch.allclose(fr['points'][0, 2, 1, 7], torch.tensor([2.75, 5.5, 0.55]), atol=1e-5)
    prob = torch.zeros(1, 4, 4, 10)
    prob[0, 2, 1, 7] = 1.0
    ctx = torch.zeros(1, 3, 4, 10)
    ctx[0, :, 1, 7] = torch.tensor([1.0, -2.0, 3.0])
    bev = m.pool(prob, ctx, fr['index'], fr['valid'])
    assert bev.shape == (1, 3, 8, 16)
    assert torch.allclose(bev[0, :, 5, 10], torch.tensor([1.0, -2.0, 3.0]))
    assert bev.abs().sum() == 6
    # random inputs: the BEV sum equals the weighted context summed over the kept points
    prob = torch.rand(1, 4, 4, 10)
    ctx = torch.rand(1, 3, 4, 10)
    bev = m.pool(prob, ctx, fr['index'], fr['valid'])
    expect = (prob[:, :, None] * ctx[:, None] * fr['valid'][:, :, None]).sum()
    assert torch.allclose(bev.sum(), expect, rtol=1e-5)
    assert 0 < fr['valid'].sum() < fr['valid'].numel()    # some points fall outside


def test_forward_shapes_and_gradients():
    from srcf_uav.models.radar_encoder import RadarFeatures
    m = _lss()
    feat = torch.randn(2, 8, 4, 10, requires_grad=True)
    xyz = torch.tensor([[[2.5, 5.0, 0.5]], [[0.0, 3.0, 0.0]]])
    radar = RadarFeatures(feats=torch.zeros(2, 1, 1), xyz=xyz, vr=torch.zeros(2, 1),
                          conf=torch.zeros(2, 1), mask=torch.ones(2, 1, dtype=torch.bool))
    out = m([feat], _l2i(2), (64, 160), radar)
    assert out['bev'].shape == (2, 3, 8, 16) and out['depth_logits'].shape == (2, 4, 4, 10)
    assert out['stride'] == (16.0, 16.0)
    (out['bev'].sum() + out['depth_logits'].sum()).backward()
    assert feat.grad.abs().sum() > 0
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in m.parameters())
    # no radar: the radar input is zeros, the shapes are the same
    out = m([feat], _l2i(2), (64, 160), None)
    assert out['bev'].shape == (2, 3, 8, 16)
