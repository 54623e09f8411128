"""RadarCameraGating: the gating formula hand-checked on a tiny input with set weights,
shapes and gradients at the configs' kernel."""
import math

import torch


def _gating(C, k):
    from srcf_uav.models import RadarCameraGating
    return RadarCameraGating(C, k)


def _sig(x):
    return 1.0 / (1.0 + math.exp(-x))


def test_gating_formula_hand_checked():
    g = _gating(1, 3)
    with torch.no_grad():
        g.cam_gate.weight.copy_(torch.tensor([[[0.0, 1.0, 0.0]]]))     # identity
        g.cam_gate.bias.zero_()
        g.radar_gate.weight.copy_(torch.tensor([[[1.0, 0.0, 0.0]]]))   # the token before
        g.radar_gate.bias.fill_(-1.0)
    f_c = torch.tensor([1.0, 2.0, 3.0]).view(1, 3, 1)                # (B, Q, C)
    f_r = torch.tensor([0.5, 0.0, -1.0]).view(1, 3, 1)
    out = g(f_c, f_r)
    # s = F_c + F_r = (1.5, 2, 2); cam gate sigma(s); radar gate sigma(s[i-1] - 1), zero pad
    want = [1.0 * _sig(1.5) + 0.5 * _sig(0.0 - 1.0),
            2.0 * _sig(2.0) + 0.0 * _sig(1.5 - 1.0),
            3.0 * _sig(2.0) - 1.0 * _sig(2.0 - 1.0)]
    torch.testing.assert_close(out.view(-1), torch.tensor(want))
    assert abs(want[2] - 1.911332) < 1e-5


def test_gating_kernel_7_mixes_neighbour_tokens_and_gets_gradients():
    torch.manual_seed(0)
    g = _gating(8, 7)
    f_c = torch.randn(2, 20, 8, requires_grad=True)
    f_r = torch.randn(2, 20, 8, requires_grad=True)
    out = g(f_c, f_r)
    assert out.shape == (2, 20, 8)
    out.sum().backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in g.parameters())
    # token 10 sees tokens 7..13 (k = 7), not token 14
    f_r2 = f_r.detach().clone()
    f_r2[:, 14] += 1.0
    with torch.no_grad():
        d = (g(f_c, f_r2) - g(f_c, f_r.detach())).abs().sum(-1)[0]
    assert d[10] == 0 and d[11] > 0 and d[14] > 0
