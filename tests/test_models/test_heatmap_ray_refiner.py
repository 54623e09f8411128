"""HeatmapRayRefiner: the bearing of a detection snaps to the nearby heatmap peak's ray at
the same camera distance; no peak / behind the camera / beyond the window: unchanged."""
import pytest
import torch
from mmdet3d.registry import TASK_UTILS

from srcf_uav.models.ray_utils import project_points, rays_from_lidar2img
from test_query_init import IMG_HW, make_lidar2img

STRIDE = 8
HW = (IMG_HW[0] // STRIDE, IMG_HW[1] // STRIDE)      # 20 x 52 cells


def _refiner(**kw):
    return TASK_UTILS.build(dict(type='HeatmapRayRefiner', **kw))


def _peak(cell_yx, value=0.8, offset_uv=(0.25, 0.75)):
    hm = torch.zeros(1, *HW)
    hm[0, cell_yx[0], cell_yx[1]] = value
    off = torch.zeros(2, *HW)
    off[0, cell_yx[0], cell_yx[1]], off[1, cell_yx[0], cell_yx[1]] = offset_uv
    return hm, off


def test_snaps_onto_the_peak_ray_keeping_the_camera_distance():
    l2i = torch.as_tensor(make_lidar2img(), dtype=torch.float64)
    centre = torch.tensor([[1.0, 15.0, 3.0]])
    uv, depth = project_points(centre.double()[None], l2i[None])
    cy, cx = int(uv[0, 0, 1] // STRIDE), int(uv[0, 0, 0] // STRIDE)
    peak = (cy + 1, cx - 2)                            # 2 cells left, 1 down
    hm, off = _peak(peak)
    new, moved, _ = _refiner(window=2, score_thr=0.5)(centre, hm, off, l2i, IMG_HW)
    assert moved.tolist() == [True]
    # by hand: the peak pixel = (cell + offset) * stride, its ray, the old camera distance
    pix = torch.tensor([[(peak[1] + 0.25) * STRIDE, (peak[0] + 0.75) * STRIDE]],
                       dtype=torch.float64)
    o, d = rays_from_lidar2img(pix, l2i)
    cam_dist = (centre.double() - o).norm()
    expect = o + cam_dist * d / d.norm()
    torch.testing.assert_close(new.double(), expect, atol=1e-5, rtol=0)
    uv2, _ = project_points(new.double()[None], l2i[None])
    torch.testing.assert_close(uv2[0], pix, atol=1e-3, rtol=0)      # on the peak pixel
    assert float((new.double() - o).norm()) == pytest.approx(float(cam_dist), abs=1e-5)
    # max_shift: a longer move is not made, a shorter one is
    shift = float((new - centre).norm())
    for cap, want in ((shift * 0.9, False), (shift * 1.1, True)):
        _, moved, _ = _refiner(window=2, score_thr=0.5, max_shift=cap)(centre, hm, off,
                                                                       l2i, IMG_HW)
        assert moved.tolist() == [want], cap


def test_left_alone_without_a_peak_in_the_window_or_behind_the_camera():
    l2i = torch.as_tensor(make_lidar2img(), dtype=torch.float64)
    centre = torch.tensor([[1.0, 15.0, 3.0], [0.0, -5.0, 1.0]])    # the second is behind
    uv, _ = project_points(centre.double()[:1][None], l2i[None])
    cy, cx = int(uv[0, 0, 1] // STRIDE), int(uv[0, 0, 0] // STRIDE)
    far, _ = _peak((cy, cx + 3))                                   # 3 cells: beyond r = 2
    for hm, thr in ((far, 0.5), (_peak((cy, cx), value=0.3)[0], 0.5)):
        new, moved, _ = _refiner(window=2, score_thr=thr)(centre, hm, torch.zeros(2, *HW),
                                                          l2i, IMG_HW)
        assert moved.tolist() == [False, False]
        assert torch.equal(new, centre)
    new, moved, peak = _refiner(window=3, score_thr=0.5)(centre, far, torch.zeros(2, *HW),
                                                         l2i, IMG_HW)
    assert moved.tolist() == [True, False]                         # r = 3 reaches it
    assert peak.tolist() == pytest.approx([0.8, 0.0])              # behind the camera: 0
    assert torch.equal(new[1], centre[1])
    empty, moved, peak = _refiner()(torch.zeros(0, 3), far, torch.zeros(2, *HW), l2i, IMG_HW)
    assert empty.shape == (0, 3) and moved.numel() == 0 and peak.numel() == 0
    with pytest.raises(ValueError, match='window'):
        _refiner(window=-1)


def test_rescore_mixes_the_score_with_the_heatmap_peak():
    l2i = torch.as_tensor(make_lidar2img(), dtype=torch.float64)
    centre = torch.tensor([[1.0, 15.0, 3.0], [0.0, -5.0, 1.0]])    # the second is behind
    uv, _ = project_points(centre.double()[:1][None], l2i[None])
    cy, cx = int(uv[0, 0, 1] // STRIDE), int(uv[0, 0, 0] // STRIDE)
    hm, off = _peak((cy + 1, cx), value=0.64)
    scores = torch.tensor([0.25, 0.5])
    _, _, peak = _refiner(window=2, score_thr=0.5)(centre, hm, off, l2i, IMG_HW)
    assert peak.tolist() == pytest.approx([0.64, 0.0])
    # by hand, w = 0.5: sqrt(0.25 * 0.64) = 0.4; behind the camera: 0
    assert _refiner(score_weight=0.5).rescore(scores, peak).tolist() == pytest.approx(
        [0.4, 0.0])
    assert torch.equal(_refiner().rescore(scores, peak), scores)            # w = 0: kept
    assert _refiner(score_weight=1.0).rescore(scores, peak).tolist() == pytest.approx(
        [0.64, 0.0])
    with pytest.raises(ValueError, match='score_weight'):
        _refiner(score_weight=1.5)


def test_head_predict_moves_the_boxes_by_the_refiner():
    from _detector_factory import build_model, make_batch, small_model_cfg
    cfg = small_model_cfg()
    cfg.pts_bbox_head.test_cfg.update(score_threshold=0.0,
                                      ray_refine=dict(window=3, score_thr=0.0))
    model = build_model(cfg).eval()
    head = model.pts_bbox_head
    inputs, samples = make_batch(seed=0)
    head.ray_refiner.score_weight = 0.0               # the moves alone first
    with torch.no_grad():
        feats, radar, metas = model.extract_feat(inputs, samples)
        out = head(feats, radar, metas)
        b = head.predict_by_feat(out, metas)
        refiner, head.ray_refiner = head.ray_refiner, None
        a = head.predict_by_feat(out, metas)              # the same boxes, not refined
        head.ray_refiner = refiner
    for i, (ra, rb) in enumerate(zip(a, b)):
        assert len(ra.bboxes_3d) == len(rb.bboxes_3d) > 0
        prop = out['init']['proposal']
        expect, moved, _ = head.ray_refiner(ra.bboxes_3d.gravity_center, prop['heatmap'][i],
                                            prop['offset'][i], metas[i]['lidar2img'][0],
                                            metas[i]['img_shape'])
        assert moved.any()
        torch.testing.assert_close(rb.bboxes_3d.gravity_center, expect, atol=1e-4, rtol=0)
        torch.testing.assert_close(rb.bboxes_3d.dims, ra.bboxes_3d.dims)   # size kept
        assert torch.equal(rb.scores_3d, ra.scores_3d)
    # score_weight: the same boxes, each score mixed with its own window's heatmap peak
    head.ray_refiner.score_weight = 0.5
    with torch.no_grad():
        c = head.predict_by_feat(out, metas)
    for i, (ra, rb, rc) in enumerate(zip(a, b, c)):
        prop = out['init']['proposal']
        _, _, peak = head.ray_refiner(ra.bboxes_3d.gravity_center, prop['heatmap'][i],
                                      prop['offset'][i], metas[i]['lidar2img'][0],
                                      metas[i]['img_shape'])
        torch.testing.assert_close(rc.bboxes_3d.tensor, rb.bboxes_3d.tensor)
        torch.testing.assert_close(rc.scores_3d, (ra.scores_3d * peak).sqrt())
        assert not torch.equal(rc.scores_3d, ra.scores_3d)
    with pytest.raises(ValueError, match='no proposal heatmap'):
        head.predict_by_feat(dict(cls_scores=out['cls_scores'], bbox_preds=out['bbox_preds']),
                             metas)
    cfg.pts_bbox_head.query_init.update(num_proposal=0, proposal_head=None)
    with pytest.raises(ValueError, match='ray_refine needs'):
        build_model(cfg)
