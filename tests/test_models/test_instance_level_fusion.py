"""InstanceLevelFusion: the polar-extent association and the azimuth grid points
hand-checked, the nearest-point selection, and the refinement (boxes without points kept,
the delta in the query space, gradients)."""
import math

import pytest
import torch

PC_RANGE = [-36.0, 0.0, -2.0, 36.0, 36.0, 16.0]


def _m():
    import srcf_uav.models.instance_level_fusion as ilf
    return ilf


def _mask(points, max_range=5.0, max_azimuth=0.05, valid=None):
    """One 1 x 1 m box at (0, 20), yaw 0, the radar at the origin."""
    pts = torch.tensor(points, dtype=torch.float32)[None]
    valid = torch.ones(pts.shape[:2], dtype=torch.bool) if valid is None else \
        torch.tensor([valid])
    return _m().polar_extent_mask(torch.tensor([[[0.0, 20.0]]]), torch.ones(1, 1),
                                  torch.ones(1, 1), torch.zeros(1, 1), pts, valid,
                                  torch.zeros(1, 2), 1.05, max_range, max_azimuth)[0, 0]


def test_polar_extent_hand_checked():
    # corners (+-0.5, 19.5 / 20.5): r in [sqrt(380.5), sqrt(420.5)] = [19.5064, 20.5061],
    # margin 1.05 * 0.99969 = 1.04967 -> r in (18.4567, 21.5558); azimuth about pi/2 within
    # +-atan(0.5 / 19.5) = 0.025636, margin min(1.05 * 0.051272 * 20, 5) / 20 = 0.053836
    # capped at 0.05 -> |d| < 0.075636 (atan(1.5 / 20) = 0.07486, atan(1.55 / 20) = 0.07734)
    pts = [[0.0, 21.55], [0.0, 21.56], [0.0, 18.46], [0.0, 18.45], [1.5, 20.0],
           [-1.5, 20.0], [1.55, 20.0], [0.0, 20.0]]
    assert _mask(pts).tolist() == [True, False, True, False, True, True, False, True]
    # a looser azimuth cap (0.1): the margin 0.053836 itself -> |d| < 0.079472
    assert _mask(pts, max_azimuth=0.1)[6]
    # the range cap: 0.5 m -> r in (19.0064, 21.0061)
    assert _mask([[0.0, 21.0], [0.0, 21.1], [0.0, 19.0]], max_range=0.5).tolist() == [
        True, False, False]
    # padding is never associated
    assert _mask([[0.0, 20.0], [0.0, 20.0]], valid=[True, False]).tolist() == [True, False]


def test_azimuth_grid_points_hand_checked():
    grid = _m().azimuth_grid_points
    pts = torch.tensor([0.2, 20.1, 3.0]).view(1, 1, 1, 3)
    centre, origin = torch.tensor([[[0.0, 20.0]]]), torch.zeros(1, 2)
    # |v| = 4 -> clamp(4 / 2, 1, 5) = 2 m half-span, step 2 / 3, along the tangent (-1, 0)
    g = grid(pts, centre, torch.tensor([[[4.0, 0.0]]]), origin, 7, 0.5, (1.0, 5.0))
    assert g.shape == (1, 1, 1, 7, 3)
    want_x = [0.2 - j * 2.0 / 3.0 for j in range(-3, 4)]     # 2.2, 1.533, ... -1.8
    torch.testing.assert_close(g[0, 0, 0, :, 0], torch.tensor(want_x))
    torch.testing.assert_close(g[0, 0, 0, :, 1:], torch.tensor([[20.1, 3.0]] * 7),
                               atol=1e-5, rtol=0)
    # slow: clamped to 1 m (step 1 / 3); fast: clamped to 5 m (step 5 / 3)
    g1 = grid(pts, centre, torch.tensor([[[0.5, 0.0]]]), origin, 7, 0.5, (1.0, 5.0))
    g5 = grid(pts, centre, torch.tensor([[[0.0, 12.0]]]), origin, 7, 0.5, (1.0, 5.0))
    assert g1[0, 0, 0, 0, 0].item() == pytest.approx(0.2 + 1.0)
    assert g5[0, 0, 0, 6, 0].item() == pytest.approx(0.2 - 5.0)
    # a box at 45 degrees: the tangent (-1, 1) / sqrt(2)
    g45 = grid(pts, torch.tensor([[[20.0, 20.0]]]), torch.tensor([[[4.0, 0.0]]]), origin,
               7, 0.5, (1.0, 5.0))
    d = 2.0 / math.sqrt(2.0)
    torch.testing.assert_close(g45[0, 0, 0, 6], torch.tensor([0.2 - d, 20.1 + d, 3.0]))


class _Radar:
    def __init__(self, xyz, mask):
        self.xyz, self.mask = xyz, mask
        self.conf = torch.full(mask.shape, -5.0)
        self.vr = torch.ones(mask.shape)


def _setup(num_points=2):
    from srcf_uav.models import InstanceLevelFusion
    from srcf_uav.models.box_coding import lidar_to_query
    torch.manual_seed(0)
    ilf = InstanceLevelFusion(PC_RANGE, embed_dims=16, img_channels=8,
                              num_points=num_points, grid_size=3, point_channels=8,
                              radii=(1.0, 2.0), num_neighbours=2, sa_channels=8,
                              fuse_channels=16)
    # box 0 at (0, 20, 3) with three radar points near it; box 1 at (10, 30): none
    boxes9 = torch.tensor([[0.0, 20.0, 2.8, 0.4, 0.4, 0.4, 0.0, 1.0, 0.0],
                           [10.0, 30.0, 2.8, 0.4, 0.4, 0.4, 0.0, 0.0, 0.0]])
    boxes = lidar_to_query(boxes9, PC_RANGE)[None]                     # (1, 2, 10)
    xyz = torch.tensor([[[0.05, 20.05, 3.0], [0.1, 19.9, 3.1], [-0.15, 20.2, 2.9],
                         [-20.0, 5.0, 1.0], [0.0, 0.0, 0.0]]])
    mask = torch.tensor([[True, True, True, True, False]])
    return ilf, boxes, _Radar(xyz, mask)


def _camera(h, w):
    K = torch.tensor([[0.5 * w, 0, 0.5 * w], [0, 0.5 * w, 0.5 * h], [0, 0, 1.0]])
    l2c = torch.eye(4)
    l2c[:3, :3] = torch.tensor([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
    k4 = torch.eye(4)
    k4[:3, :3] = K
    return (k4 @ l2c)[None]


def test_associate_keeps_the_nearest_points_of_the_box():
    ilf, boxes, radar = _setup(num_points=2)
    idx, valid = ilf.associate(boxes, radar, torch.zeros(1, 3))
    assert idx.shape == (1, 2, 2)
    # box 0: points 0, 1, 2 inside; the 2 nearest to (0, 20) in BEV are 0 (0.07 m), 1
    assert sorted(idx[0, 0].tolist()) == [0, 1] and valid[0, 0].all()
    assert not valid[0, 1].any()                                     # box 1: none


def test_refinement_keeps_empty_boxes_and_moves_the_rest_by_the_delta():
    from srcf_uav.models.instance_level_fusion import REFINED
    ilf, boxes, radar = _setup(num_points=3)
    feat = torch.randn(1, 2, 16, requires_grad=True)
    img = torch.randn(1, 8, 8, 16, requires_grad=True)
    out = ilf(boxes, feat, radar, img, _camera(32, 64), (32, 64), torch.zeros(1, 3))
    assert out['bbox'].shape == (1, 2, 10) and out['delta'].shape == (1, 2, 7)
    assert out['has_points'].tolist() == [[True, False]]
    torch.testing.assert_close(out['bbox'][0, 1], boxes[0, 1])      # no point: kept
    diff = out['bbox'][0, 0] - boxes[0, 0]
    delta = out['delta'][0, 0]
    # x, y in metres into the normalised centre (72 m, 36 m), the rest as they are
    torch.testing.assert_close(diff[list(REFINED)], torch.cat(
        [delta[:1] / 72.0, delta[1:2] / 36.0, delta[2:]]), atol=1e-6, rtol=1e-5)
    untouched = [i for i in range(10) if i not in REFINED]             # cz, sin, cos
    assert diff[untouched].abs().max() == 0
    out['bbox'][0, 0].sum().backward()
    missing = [n for n, p in ilf.named_parameters() if p.grad is None or
               not p.grad.abs().sum() > 0]
    assert not missing, missing
    assert feat.grad[0, 0].abs().sum() > 0 and img.grad.abs().sum() > 0
    # the image term: another image, another delta
    with torch.no_grad():
        out2 = ilf(boxes, feat, radar, img + 1.0, _camera(32, 64), (32, 64),
                   torch.zeros(1, 3))
    assert not torch.allclose(out2['delta'][0, 0], out['delta'][0, 0])


def test_refinement_without_any_radar_point_returns_the_boxes():
    ilf, boxes, radar = _setup()
    radar.mask[:] = False
    out = ilf(boxes, torch.randn(1, 2, 16), radar, torch.randn(1, 8, 8, 16),
              _camera(32, 64), (32, 64), torch.zeros(1, 3))
    assert not out['has_points'].any()
    torch.testing.assert_close(out['bbox'], boxes)
