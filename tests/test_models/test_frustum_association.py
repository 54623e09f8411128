"""FrustumRadarAssociation (CenterFusion's pillar + frustum matching + painting) on
hand-made geometry: the factory's pinhole camera at the origin looking north (+y), so a
platform point (x, y, z) has camera depth y and pixel (cx + f x / y, cy - f z / y)."""
import math

import numpy as np
import pytest
import torch
from _detector_factory import camera
from mmdet3d.structures import LiDARInstance3DBoxes

H_IMG, W_IMG = 64, 160          # f = 80, (cx, cy) = (80, 32)
STRIDE = 4                      # feature map 16 x 40


@pytest.fixture(scope='module')
def assoc():
    from mmdet3d.registry import MODELS

    import srcf_uav.models  # noqa: F401
    return MODELS.build(dict(type='FrustumRadarAssociation', pillar_size=(0.2, 0.2, 1.5),
                             box_ratio=0.3, depth_norm=40.0))


def _l2i():
    return torch.tensor(camera(H_IMG, W_IMG), dtype=torch.float32)[None]


def test_half_depth_extent_has_the_right_precedence():
    from srcf_uav.models.frustum_association import half_depth_extent
    d = torch.tensor([10.0, 10.5, 11.0, 10.2, 10.8, 10.1, 10.9, 10.4])
    # (max - min) / 2 = 0.5; the reference's max - min / 2.0 would give 6.0
    assert float(half_depth_extent(d)) == pytest.approx(0.5)


def test_dist_thresh_of_a_box_is_half_its_depth_extent(assoc):
    # l = 0.4 along x (yaw 0) and w = 0.3 along y = the camera's depth axis
    t = torch.tensor([[0.0, 20.0, 1.9, 0.4, 0.3, 0.2, 0.0, 0.0, 0.0],
                      [0.0, 20.0, 1.9, 0.4, 0.3, 0.2, math.pi / 2, 0.0, 0.0]])
    corners = LiDARInstance3DBoxes(t, box_dim=9).corners[None]          # (1, 2, 8, 3)
    thr = assoc.dist_thresh(corners, _l2i())
    assert torch.allclose(thr, torch.tensor([[0.15, 0.2]]), atol=1e-5)


def test_pillar_is_centred_on_the_point(assoc):
    xyz = torch.tensor([[[0.0, 20.0, 0.0]]])
    boxes, depth, valid = assoc.pillars(xyz, torch.ones(1, 1, dtype=torch.bool), _l2i())
    # corners at y = 20 -+ 0.1, z = -+0.75: v = 32 - 80 z / y, u = 80 + 80 x / y
    v_lo, v_hi = 32 - 80 * 0.75 / 19.9, 32 + 80 * 0.75 / 19.9
    u_lo, u_hi = 80 - 80 * 0.1 / 19.9, 80 + 80 * 0.1 / 19.9
    assert torch.allclose(boxes[0, 0], torch.tensor([u_lo, v_lo, u_hi, v_hi]), atol=1e-4)
    assert float(depth[0, 0]) == pytest.approx(20.0) and bool(valid[0, 0])


def _radar(points, vr):
    from srcf_uav.models.radar_encoder import RadarFeatures
    xyz = torch.tensor(points, dtype=torch.float32)[None]
    n = xyz.shape[1]
    return RadarFeatures(feats=torch.zeros(1, n, 1), xyz=xyz,
                         vr=torch.tensor(vr, dtype=torch.float32)[None],
                         conf=torch.zeros(1, n), mask=torch.ones(1, n, dtype=torch.bool))


def _object():
    """A 2D box (60, 12, 100, 52) px at depth 20.1 with a 0.15 m depth gate (its 3D box:
    w = 0.3 along y)."""
    t = torch.tensor([[0.0, 20.1, -0.1, 0.4, 0.3, 0.2, 0.0, 0.0, 0.0]])
    corners = LiDARInstance3DBoxes(t, box_dim=9).corners[None]
    return (torch.tensor([[[60.0, 12.0, 100.0, 52.0]]]), torch.tensor([[20.1]]), corners,
            torch.ones(1, 1, dtype=torch.bool))


def _run(assoc, radar):
    boxes, depth, corners, valid = _object()
    return assoc(radar, _l2i(), torch.zeros(1, 3), boxes, depth, corners, valid,
                 (H_IMG // STRIDE, W_IMG // STRIDE), (STRIDE, STRIDE))


def test_gated_point_is_painted_into_the_central_region(assoc):
    # the object (feature units): box (15, 3) - (25, 13), centre (20, 8), size 10 x 10;
    # 0.3 x box: half-size 1.5 -> columns floor(18.5)..floor(21.5) = 18..21, rows 6..9
    radar = _radar([[1.0, 20.0, 0.0], [-1.0, 20.12, 0.0], [0.0, 20.5, 0.0]],
                   [2.0, -3.0, 5.0])
    out = _run(assoc, radar)
    assert bool(out['matched'][0, 0]) and int(out['index'][0, 0]) == 0   # nearest in gate
    assert float(out['dist_thresh'][0, 0]) == pytest.approx(0.15, abs=1e-5)
    pc = out['pc_map'][0]
    region = torch.zeros(16, 40, dtype=torch.bool)
    region[6:10, 18:22] = True
    assert torch.equal(pc.abs().sum(0) > 0, region)
    n = math.hypot(1.0, 20.0)
    expected = torch.tensor([20.0 / 40.0, 2.0 * 1.0 / n, 2.0 * 20.0 / n])
    assert torch.allclose(pc[:, 6, 18], expected, atol=1e-5)
    assert torch.allclose(pc[:, region].T, expected.expand(16, 3), atol=1e-5)


def test_point_outside_the_depth_gate_or_box_is_not_painted(assoc):
    # in the box but 0.4 m behind the object (gate 0.15 m); in the gate but its pillar
    # right of the box (u >= 80 + 80 * 5.9 / 20.2 = 103.4 > 100)
    out = _run(assoc, _radar([[0.0, 20.5, 0.0], [6.0, 20.1, 0.0]], [2.0, 2.0]))
    assert not bool(out['matched'][0, 0])
    assert float(out['pc_map'].abs().sum()) == 0.0


def test_no_radar_gives_an_empty_map(assoc):
    out = _run(assoc, None)
    assert out['pc_map'].shape == (1, 3, 16, 40) and float(out['pc_map'].abs().sum()) == 0


def test_nearer_object_wins_where_regions_overlap(assoc):
    boxes = torch.tensor([[[60.0, 12.0, 100.0, 52.0], [60.0, 12.0, 100.0, 52.0]]])
    depth = torch.tensor([[20.0, 10.0]])
    values = torch.tensor([[[1.0, 1.0, 1.0], [2.0, 2.0, 2.0]]])
    pc = assoc.paint(boxes, depth, torch.ones(1, 2, dtype=torch.bool), values, (16, 40),
                     (STRIDE, STRIDE))
    assert float(pc[0, 0, 8, 20]) == 2.0


def test_padding_and_batches(assoc):
    """A padded point never matches; shapes over a batch of 2 with 3 objects."""
    from srcf_uav.models.radar_encoder import RadarFeatures
    xyz = torch.tensor([[[1.0, 20.0, 0.0], [0.0, 20.1, 0.0]]]).repeat(2, 1, 1)
    mask = torch.tensor([[True, False], [False, False]])
    radar = RadarFeatures(feats=torch.zeros(2, 2, 1), xyz=xyz, vr=torch.ones(2, 2),
                          conf=torch.zeros(2, 2), mask=mask)
    boxes, depth, corners, valid = _object()
    out = assoc(radar, _l2i().repeat(2, 1, 1), torch.zeros(2, 3),
                boxes.repeat(2, 3, 1), depth.repeat(2, 3), corners.repeat(2, 3, 1, 1),
                torch.tensor([[True, True, False], [True, True, True]]), (16, 40),
                (STRIDE, STRIDE))
    assert out['pc_map'].shape == (2, 3, 16, 40)
    assert out['matched'].tolist() == [[True, True, False], [False, False, False]]
    assert np.all(out['index'][0, :2].numpy() == 0)


def test_radar_points_encoder_pads_the_raw_points():
    from mmdet3d.registry import MODELS

    import srcf_uav.models  # noqa: F401
    enc = MODELS.build(dict(type='RadarPointsEncoder', in_channels=5))
    assert sum(p.numel() for p in enc.parameters()) == 0
    pts = [torch.tensor([[1.0, 2.0, 3.0, -5.0, 0.7], [4.0, 5.0, 6.0, -1.0, -0.2]]),
           torch.zeros(0, 5)]
    r = enc(pts)
    assert r.mask.tolist() == [[True, True], [False, False]]
    assert torch.equal(r.xyz[0, 1], torch.tensor([4.0, 5.0, 6.0]))
    assert r.vr[0].tolist() == pytest.approx([0.7, -0.2]) and r.conf[0, 0] == -5.0
    assert r.feats.shape == (2, 2, 5) and float(r.feats[1].abs().sum()) == 0.0
    with pytest.raises(ValueError):
        enc([torch.zeros(3, 4)])
