"""RCM-Fusion's radar-guided BEV encoder: RadarGuidedBEVAttention (the TSA value
[radar BEV, BEV query], hand-checked with zero offsets), the encoder layer (the value the
same for every layer, the gate before the FFN) and gradients."""
import pytest
import torch
from _detector_factory import camera

PC_RANGE = [-36.0, 0.0, -2.0, 36.0, 36.0, 16.0]


def _bev_ref(bev_h, bev_w, B):
    ys, xs = torch.meshgrid((torch.arange(bev_h) + 0.5) / bev_h,
                            (torch.arange(bev_w) + 0.5) / bev_w, indexing='ij')
    ref = torch.stack([xs, ys], -1).reshape(1, -1, 1, 2).expand(B, -1, 1, -1)
    return ref, torch.tensor([[bev_h, bev_w]]), torch.zeros(1, dtype=torch.long)


def test_radar_guided_attention_zero_offsets_average_radar_and_query():
    """Zero offsets sample each cell's own centre in both maps: out = q +
    out_proj(value_proj(mean(radar BEV, BEV query))) (the query + pos only steers)."""
    from srcf_uav.models import RadarGuidedBEVAttention
    torch.manual_seed(0)
    attn = RadarGuidedBEVAttention(16, 2, 1, 2, 2, dropout=0.0)
    attn.init_weights()
    torch.nn.init.normal_(attn.attention_weights.weight, std=0.05)
    torch.nn.init.zeros_(attn.sampling_offsets.weight)
    torch.nn.init.zeros_(attn.sampling_offsets.bias)
    B, H, W, C = 2, 3, 4, 16
    ref, shapes, start = _bev_ref(H, W, B)
    x, bev_query, radar, pos = (torch.randn(B, H * W, C) for _ in range(4))
    value = attn.make_value(radar, bev_query)
    assert value.shape == (B, 2, H * W, C)
    torch.testing.assert_close(value[:, 0], radar)
    out = attn(x, ref, shapes, start, value, pos)
    want = x + attn.output_proj(attn.value_proj(0.5 * (radar + bev_query)))
    torch.testing.assert_close(out, want, atol=1e-5, rtol=1e-5)
    with pytest.raises(ValueError):
        attn(x, ref, shapes, start, None, pos)


def _encoder():
    from srcf_uav.models import RCMFusionEncoder
    torch.manual_seed(0)
    enc = RCMFusionEncoder(PC_RANGE, bev_h=3, bev_w=4, embed_dims=16, num_layers=2,
                           num_levels=1, num_z_anchors=2, z_anchor_margin=1.0,
                           layer_cfg=dict(num_heads=2, tsa_points=2, sca_points=2,
                                          ffn_hidden=32, dropout=0.0, ffn_drop=0.0,
                                          gating_kernel=3,
                                          radar_norm_cfg=dict(type='GN', num_groups=4)))
    enc.init_weights()
    for name, mod in enc.named_modules():       # off the symmetric zero init
        if name.endswith(('sampling_offsets', 'attention_weights')):
            torch.nn.init.normal_(mod.weight, std=0.05)
    return enc


def test_encoder_value_is_radar_and_input_queries_in_every_layer_and_gate_before_ffn():
    enc = _encoder()
    from srcf_uav.models import RadarCameraGating, RadarGuidedBEVAttention
    assert all(type(layer.tsa) is RadarGuidedBEVAttention for layer in enc.layers)
    assert all(isinstance(layer.gating, RadarCameraGating) for layer in enc.layers)
    h, w = 32, 64
    feats = [torch.randn(2, 1, 16, h // 8, w // 8)]
    l2i = torch.tensor(camera(h, w), dtype=torch.float32)[None, None].expand(2, 1, 4, 4)
    radar = torch.randn(2, 12, 16, requires_grad=True)
    values, gates = [], []
    hooks = [layer.tsa.register_forward_hook(lambda m, a, o: values.append(a[4]))
             for layer in enc.layers]
    hooks += [layer.gating.register_forward_hook(lambda m, a, o: gates.append(a))
              for layer in enc.layers]
    out = enc(feats, l2i, (h, w), radar)
    for hk in hooks:
        hk.remove()
    assert out.shape == (2, 12, 16)
    bev_query = enc.bev_embedding.weight[None].expand(2, -1, -1)
    for v in values:                            # [radar BEV, input BEV queries], fixed
        torch.testing.assert_close(v[:, 0], radar)
        torch.testing.assert_close(v[:, 1], bev_query)
    # the gate's radar input is the layer's own adaptation of the radar BEV
    for layer, (f_c, f_r) in zip(enc.layers, gates):
        torch.testing.assert_close(
            f_r, layer.radar_adapt(radar.transpose(1, 2)).transpose(1, 2))
    out.sum().backward()
    missing = [n for n, p in enc.named_parameters()
               if p.grad is None or not p.grad.abs().sum() > 0]
    assert not missing, missing
    assert radar.grad.abs().sum() > 0
    with pytest.raises(ValueError):
        enc(feats, l2i, (h, w), None)
