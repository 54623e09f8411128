import pytest
import torch
from torch import nn

from _decoder_factory import PAD_H, PAD_W, PC_RANGE, lidar2img, metas, query_bbox
from mmdet3d.registry import MODELS
from srcf_uav.models.radar_encoder import RadarFeatures
from srcf_uav.models.srcf_uav_decoder import SRCFUAVDecoder, decoder_geometry

C = 32
CALLS = dict(radar_attn=0, fusion=0)


# Local stand-ins for the radar self-attention and the fusion (the real ones are tested
# in their own files); they record that the decoder calls them with the contract shapes.
@MODELS.register_module(name='_TestRadarAttn', force=True)
class _TestRadarAttn(nn.Module):
    def __init__(self, embed_dims):
        super().__init__()
        self.proj = nn.Linear(embed_dims, embed_dims)

    def forward(self, radar):
        B, N, Cr = radar.feats.shape
        assert radar.xyz.shape == (B, N, 3) and radar.mask.shape == (B, N)
        CALLS['radar_attn'] += 1
        return radar.replace(feats=radar.feats + self.proj(radar.feats))


@MODELS.register_module(name='_TestFusion', force=True)
class _TestFusion(nn.Module):
    def __init__(self, embed_dims):
        super().__init__()
        self.proj = nn.Linear(embed_dims, embed_dims)

    def forward(self, query_feat, query_xyz, query_vel, radar, radar_origin):
        B, Q, Cq = query_feat.shape
        assert query_xyz.shape == (B, Q, 3) and query_vel.shape == (B, Q, 2)
        assert radar_origin.shape == (B, 3)
        CALLS['fusion'] += 1
        m = radar.mask.float()[..., None]
        mean = (radar.feats * m).sum(1) / m.sum(1).clamp(min=1)
        return query_feat + self.proj(mean)[:, None]


def _decoder(num_images=2, num_layers=3, share=False, radar=False, **kw):
    torch.manual_seed(0)
    layer = dict(embed_dims=C, num_classes=2, num_images=num_images, num_heads=4,
                 dropout=0.0, num_groups=2, num_points=2, num_levels=2, out_points=4,
                 ffn_hidden=48, ffn_drop=0.0, num_cls_fcs=1, num_reg_fcs=2)
    if radar:
        layer.update(radar_attn=dict(type='_TestRadarAttn', embed_dims=C),
                     fusion=dict(type='_TestFusion', embed_dims=C))
    layer.update(kw)
    dec = SRCFUAVDecoder(num_layers=num_layers, pc_range=PC_RANGE, share_weights=share,
                         layer_cfg=layer)
    dec.init_weights()
    return dec


def _inputs(num_images=2, batch=2, Q=6, num_cams=1):
    torch.manual_seed(1)
    l2is = [lidar2img(pitch_deg=10.0 + 3 * (i % num_cams), yaw_deg=5.0 * (i % num_cams))
            for i in range(num_images)]
    t0 = 1.7e9
    ts = [t0 - 0.1 * (i // num_cams) for i in range(num_images)]
    m = metas(l2is, ts, num_cams=num_cams, batch=batch)
    centres = torch.stack([torch.linspace(-3, 3, Q), torch.linspace(10, 25, Q),
                           torch.linspace(1, 5, Q)], -1).expand(batch, Q, 3)
    qb = query_bbox(centres, vel=(1.0, -0.5))
    qf = torch.randn(batch, Q, C)
    feats = [torch.randn(batch, num_images, C, PAD_H // s, PAD_W // s) for s in (8, 16)]
    return qb, qf, feats, m


def _radar(batch=2, n=5):
    feats = torch.randn(batch, n, C)
    mask = torch.ones(batch, n, dtype=torch.bool)
    mask[0, 3:] = False
    return RadarFeatures(feats=feats, xyz=torch.randn(batch, n, 3) * 3 + 15,
                         vr=torch.randn(batch, n), conf=torch.randn(batch, n), mask=mask)


def _check_outputs(cls_scores, bbox_preds, L, B, Q):
    assert len(cls_scores) == len(bbox_preds) == L
    for c, b in zip(cls_scores, bbox_preds):
        assert c.shape == (B, Q, 2) and b.shape == (B, Q, 10)
        assert torch.isfinite(c).all() and torch.isfinite(b).all()
        assert ((b[..., :3] > 0) & (b[..., :3] < 1)).all()


def test_image_only_radar_none():
    for k in CALLS:
        CALLS[k] = 0
    dec = _decoder(radar=True)                 # configured, but no radar given
    qb, qf, feats, m = _inputs()
    cls_scores, bbox_preds = dec(qb, qf, feats, m, radar=None)
    _check_outputs(cls_scores, bbox_preds, 3, 2, 6)
    assert CALLS == dict(radar_attn=0, fusion=0)
    dec = _decoder(radar=False)                # built without radar modules
    _check_outputs(*dec(qb, qf, feats, m), 3, 2, 6)


@pytest.mark.parametrize('share', [False, True])
def test_gradients_reach_every_parameter(share):
    for k in CALLS:
        CALLS[k] = 0
    dec = _decoder(radar=True, share=share).train()
    qb, qf, feats, m = _inputs()
    cls_scores, bbox_preds = dec(qb, qf, feats, m, radar=_radar())
    assert CALLS == dict(radar_attn=3, fusion=3)
    loss = sum((c * torch.randn_like(c)).sum() + (b * torch.randn_like(b)).sum()
               for c, b in zip(cls_scores, bbox_preds))
    loss.backward()
    n = 0
    for name, p in dec.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name
        n += 1
    assert n > 40


def test_refined_box_is_detached_between_layers():
    dec = _decoder(num_layers=2, share=False)
    qb, qf, feats, m = _inputs()
    cls_scores, _ = dec(qb, qf, feats, m)
    (cls_scores[-1] * torch.randn_like(cls_scores[-1])).sum().backward()
    # layer 1 sees layer 0's features (gradient) but not its box (detached)
    assert dec.layers[0].ffn[0].weight.grad.abs().sum() > 0
    assert all(p.grad is None for p in dec.layers[0].reg_branch.parameters())


@pytest.mark.parametrize('num_images,num_cams', [(1, 1), (8, 2)])
def test_any_number_of_images(num_images, num_cams):
    dec = _decoder(num_images=num_images, num_layers=2, share=True)
    qb, qf, feats, m = _inputs(num_images=num_images, num_cams=num_cams)
    with torch.no_grad():
        _check_outputs(*dec(qb, qf, feats, m, radar=None), 2, 2, 6)
    # (B*V, C, H, W) features work too
    flat = [f.flatten(0, 1) for f in feats]
    with torch.no_grad():
        a = dec(qb, qf, feats, m)[1][-1]
        b = dec(qb, qf, flat, m)[1][-1]
    torch.testing.assert_close(a, b)


def test_geometry_time_in_float64_and_frame_interval():
    l2is = [lidar2img() for _ in range(6)]          # 2 cameras x 3 frames
    ts = [1.7e9, 1.7e9 + 0.004, 1.7e9 - 0.1, 1.7e9 - 0.096, 1.7e9 - 0.2, 1.7e9 - 0.196]
    g = decoder_geometry(metas(l2is, ts, num_cams=2, batch=2), 'cpu')
    exp = torch.tensor([0.0, -0.004, 0.1, 0.096, 0.2, 0.196])
    torch.testing.assert_close(g['time_diff'], exp.expand(2, 6), atol=1e-6, rtol=0)
    torch.testing.assert_close(g['frame_dt'], torch.full((2,), 0.1), atol=1e-6, rtol=0)
    assert g['lidar2img'].shape == (2, 6, 4, 4) and g['pad_shape'] == (PAD_H, PAD_W)
    assert g['radar_origin'].shape == (2, 3)
    one = decoder_geometry(metas(l2is[:1], ts[:1]), 'cpu')
    assert one['frame_dt'].tolist() == [1.0]           # single frame: no division


def test_geometry_of_tensor_metas_stays_in_torch():
    """Tensor metas (the detector's, the ONNX export's) are stacked in torch: the values
    keep their autograd history (a numpy round trip would cut it, and a traced graph would
    freeze them) and equal the numpy path's."""
    l2i = torch.from_numpy(lidar2img()).float().expand(3, 4, 4).clone().requires_grad_()
    td = torch.tensor([0.0, 0.1, 0.2], requires_grad=True)
    origin = torch.tensor([0.1, 0.0, -0.2], requires_grad=True)
    m = [dict(lidar2img=l2i, time_diff=td, radar_origin=origin, num_cams=1,
              pad_shape=(PAD_H, PAD_W))]
    g = decoder_geometry(m, 'cpu')
    assert all(g[k].requires_grad for k in ('lidar2img', 'time_diff', 'radar_origin',
                                            'frame_dt'))
    (g['lidar2img'].sum() + g['time_diff'].sum() + g['frame_dt'].sum()
     + g['radar_origin'].sum()).backward()
    assert l2i.grad is not None and td.grad[1] == 2.0     # time_diff + frame_dt = td[1]
    as_numpy = [dict(lidar2img=l2i.detach().numpy(), time_diff=td.detach().numpy(),
                     radar_origin=origin.detach().numpy(), num_cams=1,
                     pad_shape=(PAD_H, PAD_W))]
    ref = decoder_geometry(as_numpy, 'cpu')
    for k in ('lidar2img', 'time_diff', 'frame_dt', 'radar_origin'):
        torch.testing.assert_close(g[k].detach(), ref[k])


def test_refinement_keeps_xyz_inside_and_codes_the_rest():
    dec = _decoder(num_layers=1)
    layer = dec.layers[0]
    qb = query_bbox(torch.tensor([[[0.0, 20.0, 4.0], [0.0, 20.0, 4.0]]]))
    qb[0, 0, :3] = torch.tensor([0.0, 1.0, 0.5])      # on the range border
    delta = torch.randn(1, 2, 10)
    delta[0, 0, :3] = torch.tensor([1e4, -1e4, 30.0])
    delta[0, 1, :3] = torch.tensor([-30.0, 50.0, 0.0])
    out = layer.refine_bbox(qb, delta, torch.tensor([0.1]))
    assert ((out[..., :3] > 0) & (out[..., :3] < 1)).all()
    torch.testing.assert_close(out[0, 1, 2], qb[0, 1, 2])      # zero delta: unchanged
    torch.testing.assert_close(out[..., 3:6], qb[..., 3:6] + delta[..., 3:6])  # log sizes
    torch.testing.assert_close(out[..., 6:8], delta[..., 6:8])                 # replaced
    torch.testing.assert_close(out[..., 8:10], delta[..., 8:10] / 0.1)         # per frame dt
    layer.velocity_time_norm = False
    torch.testing.assert_close(layer.refine_bbox(qb, delta, torch.tensor([0.1]))[..., 8:],
                               delta[..., 8:])


def test_layer_weights_shared_or_not():
    shared = _decoder(num_layers=4, share=True)
    separate = _decoder(num_layers=4, share=False)
    assert len(shared.layers) == 1 and len(separate.layers) == 4
    n1 = sum(p.numel() for p in shared.parameters())
    n4 = sum(p.numel() for p in separate.parameters())
    assert n4 == 4 * n1
    assert not torch.equal(separate.layers[0].reg_branch[0].weight,
                           separate.layers[1].reg_branch[0].weight)
