"""RaCFormerDecoderLayer / RaCFormerDecoder: polar refinement, fusion of image + 2 BEVs."""
import math

import torch
from _detector_factory import camera

PCR = (-36.0, 0.0, -2.0, 36.0, 36.0, 16.0)


def _layer_cfg(**kw):
    cfg = dict(type='RaCFormerDecoderLayer', pc_range=PCR, embed_dims=16, num_classes=1,
               num_images=2, num_heads=2, dropout=0.0, num_groups=2, num_points=2,
               num_ray_points=3, num_levels=2, out_points=8, ffn_hidden=32, ffn_drop=0.0,
               bev_channels=8, bev_heads=2, bev_points=2, bev_ray_points=3,
               max_distance=50.0, radar_attn=None, fusion=None)
    cfg.update(kw)
    return cfg


def _build(cfg):
    from mmdet3d.registry import MODELS

    import srcf_uav.models  # noqa: F401
    m = MODELS.build(cfg)
    m.init_weights()
    return m


def _query(xyz):
    from srcf_uav.models.box_coding import normalize_xyz
    xyz = torch.as_tensor(xyz, dtype=torch.float32).view(1, -1, 3)
    Q = xyz.shape[1]
    return torch.cat([normalize_xyz(xyz, PCR), torch.full((1, Q, 3), math.log(0.4)),
                      torch.zeros(1, Q, 1), torch.ones(1, Q, 1), torch.zeros(1, Q, 2)], -1)


def test_polar_refinement_hand_checked():
    """Camera at (1, 2): a query at d = 10 m, theta = 60 deg. delta_0 -> +inf moves it one
    ray step (0.1 rad) counter-clockwise; delta_1 = logit(0.4) - logit(0.2) takes d from
    10 to 20 m (of max 50); delta_2 = 0 keeps z; delta = 0 keeps the centre."""
    layer = _build(_layer_cfg())
    C = torch.tensor([[1.0, 2.0, 0.5]])
    t = math.radians(60)
    q = _query([1 + 10 * math.cos(t), 2 + 10 * math.sin(t), 5.0])
    polar = dict(cam_centre=C, theta_step=torch.tensor([0.1]))
    from srcf_uav.models.box_coding import query_centers
    same = layer.refine_bbox(q, torch.zeros(1, 1, 10), None, polar)
    assert torch.allclose(query_centers(same, PCR), query_centers(q, PCR), atol=1e-4)
    delta = torch.zeros(1, 1, 10)
    delta[..., 0] = 30.0
    delta[..., 1] = math.log(0.4 / 0.6) - math.log(0.2 / 0.8)
    c = query_centers(layer.refine_bbox(q, delta, None, polar), PCR)[0, 0]
    expect = torch.tensor([1 + 20 * math.cos(t + 0.1), 2 + 20 * math.sin(t + 0.1), 5.0])
    assert torch.allclose(c, expect, atol=1e-3), (c, expect)
    # the Cartesian (parent) update without polar geometry
    cart = layer.refine_bbox(q, delta, None, None)
    assert not torch.allclose(query_centers(cart, PCR), c)


def test_layer_and_decoder_shapes_and_gradients():
    cfg = dict(type='RaCFormerDecoder', num_layers=2, ray_radius=(3.0, 1.0), pc_range=PCR,
               layer_cfg={k: v for k, v in _layer_cfg().items() if k not in ('type', 'pc_range')})
    dec = _build(cfg)
    assert dec.layers[0].mixing.in_points == 2 * 2 * 3       # V x P x R
    B, Q, V, H, W = 2, 6, 2, 32, 64
    feats = [torch.randn(B, V, 16, H // s, W // s) for s in (4, 8)]
    l2i = torch.as_tensor(camera(H, W), dtype=torch.float32)
    metas = [dict(lidar2img=l2i.expand(V, 4, 4), time_diff=torch.tensor([0.0, 0.2]),
                  img_shape=(H, W), pad_shape=(H, W), num_cams=1)] * B
    from srcf_uav.models.srcf_uav_decoder import decoder_geometry
    geo = decoder_geometry(metas, 'cpu', V)
    geo['polar'] = dict(cam_centre=torch.zeros(B, 3), theta_step=torch.full((B,), 0.1))
    q = _query([[0.0, 10.0 + i, 3.0] for i in range(Q)]).expand(B, -1, -1)
    lss = torch.randn(B, 8, 36, 72, requires_grad=True)
    radar = torch.randn(B, 8, 36, 72, requires_grad=True)
    cls, box = dec(q, torch.randn(B, Q, 16), feats, metas, bevs=dict(lss=lss, radar=radar),
                   geometry=geo)
    assert len(cls) == len(box) == 2 and cls[0].shape == (B, Q, 1) and box[1].shape == (B, Q, 10)
    (sum(c.sum() for c in cls) + sum(b.sum() for b in box)).backward()
    assert lss.grad.abs().sum() > 0 and radar.grad.abs().sum() > 0
    layer = dec.layers[0]
    for mod in (layer.fusion_proj, layer.radar_bev_sampling.attn_weight,
                layer.lss_bev_sampling.sampling_offset, layer.sampling.sampling_offset):
        assert mod.weight.grad.abs().sum() > 0
    # no radar BEV: zeros in its place
    cls, box = dec(q, torch.randn(B, Q, 16), feats, metas, bevs=dict(lss=lss, radar=None),
                   geometry=geo)
    assert torch.isfinite(box[-1]).all()
