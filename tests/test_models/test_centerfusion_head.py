"""CenterFusionHead: hand-checked decoding, target / decoding round trip (also for a
flipped image), and loss / predict end to end through SRCFUAV on the generated batches."""
import copy
import math

import numpy as np
import pytest
import torch
from _detector_factory import (build_model, camera, key_frame_batch, make_batch, top_box_errors,
                               train_steps)
from mmdet3d.structures import LiDARInstance3DBoxes
from mmengine.config import Config
from mmengine.structures import InstanceData

CF_CPU = 'configs/baselines/centerfusion-cpu_r18_1f_192x512_1e_uav.py'
H_IMG, W_IMG = 64, 160            # factory camera: f = 80, (cx, cy) = (80, 32)
FH, FW = 16, 40                   # stride 4


def _head(**kw):
    from mmdet3d.registry import MODELS

    import srcf_uav.models  # noqa: F401
    cfg = dict(type='CenterFusionHead', num_classes=1, in_channels=8, head_channels=8,
               sec_head_channels=8, test_cfg=dict(topk=5, score_threshold=None))
    cfg.update(kw)
    return MODELS.build(cfg)


def _metas(l2i, batch=1):
    return [dict(lidar2img=torch.as_tensor(l2i, dtype=torch.float32)[None],
                 radar_origin=torch.zeros(3), batch_input_shape=(H_IMG, W_IMG),
                 box_type_3d=LiDARInstance3DBoxes) for _ in range(batch)]


def _maps(head, cells):
    """Hand-made primary / secondary maps: ``cells`` = list of (y, x, dict of values)."""
    prim = {k: torch.zeros(1, c, FH, FW) for k, c in head.primary_channels.items()}
    sec = {k: torch.zeros(1, c, FH, FW) for k, c in head.secondary_channels.items()}
    prim['heatmap'][:] = -10.0
    for y, x, vals in cells:
        for k, v in vals.items():
            (prim if k in prim else sec)[k][0, :, y, x] = torch.as_tensor(v)
    return prim, sec


def _depth_logit(d):
    return -math.log(d)        # sigmoid(-ln d) = 1 / (1 + d) -> 1 / sigmoid - 1 = d


def _rot(head, alpha):
    """Multibin channels of ``alpha`` (its first bin confident, residual to its centre)."""
    r = torch.zeros(head.num_bins, 4)
    for k, c in enumerate(head.rot_bin_centres):
        res = math.remainder(alpha - c, 2 * math.pi)
        if abs(res) < head.rot_bin_half_width:
            r[k] = torch.tensor([-5.0, 5.0, math.sin(res), math.cos(res)])
            break
    return r.flatten()


def _decode(head, prim, sec, l2i):
    head.forward_primary = lambda x: prim
    head.forward_secondary = lambda x, pc: sec
    feats = [torch.zeros(1, 1, 8, FH, FW)]
    return head(feats, None, _metas(l2i))


def test_decoding_a_hand_made_peak_unprojects_to_the_pinhole_point():
    head = _head()
    l2i = camera(H_IMG, W_IMG)
    prim, sec = _maps(head, [(8, 20, dict(heatmap=[10.0], offset=[0.5, 0.5], wh=[3., 2.],
                                          amodal=[0.25, -0.5], dims=[0.4, 0.3, 0.2],
                                          depth=[_depth_logit(5.0)],
                                          depth_sec=[_depth_logit(20.0)],
                                          rot_sec=_rot(head, math.pi / 2),
                                          velocity=[1.0, -2.0]))])
    out = _decode(head, prim, sec, l2i)
    dets = out['dets']
    # amodal centre (20.25, 7.5) cells = (81, 30) px at depth 20 (dep_sec, not dep's 5):
    # x = (81 - 80) / 80 * 20 = 0.25, y = 20, z = -(30 - 32) / 80 * 20 = 0.5 (bottom 0.4)
    phi = math.atan2(20.0, 0.25)
    yaw = math.remainder(phi + math.pi / 2, 2 * math.pi)
    expected = torch.tensor([0.25, 20.0, 0.4, 0.4, 0.3, 0.2, yaw, 1.0, -2.0])
    # (depth_eps = 1e-6 in 1 / (sigmoid + eps) - 1 moves 20 m by 0.4 mm)
    assert torch.allclose(dets['bboxes'][0, 0], expected, atol=1e-3), dets['bboxes'][0, 0]
    assert float(dets['scores'][0, 0]) == pytest.approx(torch.sigmoid(torch.tensor(10.)))
    # 2D box: centre (20.5, 8.5) x 4, size (3, 2) x 4
    assert torch.allclose(dets['boxes2d'][0, 0], torch.tensor([76., 30., 88., 38.]))
    res = head.predict_by_feat(out, _metas(l2i))[0]
    assert isinstance(res.bboxes_3d, LiDARInstance3DBoxes) and res.bboxes_3d.box_dim == 9
    assert torch.allclose(res.bboxes_3d.gravity_center[0], torch.tensor([0.25, 20., 0.5]),
                          atol=1e-3)


@pytest.mark.parametrize('flip', [False, True])
def test_targets_decode_back_to_the_gt_box(flip):
    """The targets of a GT box written into the maps at its cell decode to the GT box
    (centre, size, yaw, velocity), also for a horizontally flipped image (f_x < 0)."""
    head = _head()
    l2i = camera(H_IMG, W_IMG)
    if flip:
        A = np.eye(4)
        A[0, 0], A[0, 2] = -1.0, W_IMG     # u' = W - u (UAVImageAug3D's A4: column 2)
        l2i = A @ l2i
    gt = InstanceData()
    box = torch.tensor([[1.5, 18.0, 2.0, 0.5, 0.3, 0.2, 2.5, 0.7, -1.2]])
    gt.bboxes_3d = LiDARInstance3DBoxes(box, box_dim=9)
    gt.labels_3d = torch.zeros(1, dtype=torch.long)
    feat = torch.zeros(1, 8, FH, FW)
    geo = head._geometry(_metas(l2i), feat)
    tg = head.get_targets([gt], None, geo, feat.device)   # 2D box from the 3D corners
    assert tg['mask'].tolist() == [[True]]
    ind = int(tg['ind'][0, 0])
    y, x = divmod(ind, FW)
    assert tg['heatmap'][0, 0, y, x] == 1.0
    vals = dict(heatmap=[10.0], offset=tg['offset'][0, 0], wh=tg['wh'][0, 0],
                amodal=tg['amodal'][0, 0], dims=tg['dims'][0, 0],
                depth=[_depth_logit(float(tg['depth'][0, 0]))],
                depth_sec=[_depth_logit(float(tg['depth'][0, 0]))],
                rot_sec=_rot(head, float(tg['alpha'][0, 0])), velocity=tg['velocity'][0, 0])
    out = _decode(head, *_maps(head, [(y, x, vals)]), l2i)
    got = out['dets']['bboxes'][0, 0]
    assert torch.allclose(got[:6], box[0, :6], atol=1e-3), (got, box)
    assert abs(math.remainder(float(got[6] - box[0, 6]), 2 * math.pi)) < 1e-3
    assert torch.allclose(got[7:], box[0, 7:], atol=1e-5)
    if flip:   # the observation angle is mirrored with the image
        tg0 = head.get_targets([gt], None, head._geometry(_metas(camera(H_IMG, W_IMG)),
                                                          feat), feat.device)
        assert float(tg['alpha'][0, 0]) == pytest.approx(-float(tg0['alpha'][0, 0]),
                                                         abs=1e-4)


def test_multibin_targets_follow_centernet():
    """alpha = 0: bin 1 (centre -pi/2, residual pi/2) and bin 2 (centre pi/2, -pi/2) both
    hold it (|res| < 2 pi / 3); alpha = 1.0: bin 2 only (CenterNet's rule: bin 1 holds
    alpha < pi / 6 or > 5 pi / 6, bin 2 alpha > -pi / 6 or < -5 pi / 6)."""
    head = _head()
    rot = torch.zeros(1, 2, 8, requires_grad=True)
    mask = torch.tensor([[True, True]])
    alpha = torch.tensor([[0.0, 1.0]])
    head._multibin_loss(rot, alpha, mask, 2.0).backward()
    g = rot.grad[0]
    # cross-entropy gradient at zero logits: (0.5 - onehot) / 2 on the in-bin logit
    assert g[0, 1] < 0 and g[0, 5] < 0           # alpha 0 in both bins
    assert g[1, 1] > 0 and g[1, 5] < 0           # alpha 1.0 in bin 2 only
    assert g[1, 2] == 0 and g[1, 3] == 0         # no residual loss outside the bin
    assert g[1, 6] != 0 and g[0, 2] != 0


def _cf_model(circle_nms=False, **head_kw):
    cfg = Config.fromfile(CF_CPU)
    m = copy.deepcopy(cfg.model)
    m.img_backbone.zero_init_residual = False  # gradient in the residual branches at step 0
    m.pts_bbox_head.test_cfg.score_threshold = None
    if not circle_nms:     # mmdet3d's circle_nms is numba: ~4 s to compile on first use
        m.pts_bbox_head.test_cfg.circle_nms_radius = None
    m.pts_bbox_head.update(head_kw)
    return build_model(m)


def test_loss_predict_and_gradients_through_srcfuav():
    model = _cf_model()
    inputs, samples = key_frame_batch(seed=0, empty_radar=(1,))
    assert inputs['imgs'].shape[1] == 1
    head = model.pts_bbox_head
    seen = []
    h = head.association.register_forward_hook(lambda m, i, o: seen.append(o))
    model.train()
    losses = model.loss(inputs, samples)
    names = {'loss_heatmap', 'loss_offset', 'loss_wh', 'loss_depth', 'loss_rot', 'loss_dims',
             'loss_amodal', 'loss_depth_sec', 'loss_rot_sec', 'loss_velocity'}
    assert set(losses) == names and all(torch.isfinite(v) for v in losses.values())
    # training associates with the GT: sample 0's drone has radar points, sample 1 none
    assert seen[0]['matched'][:, 0].tolist() == [True, False]
    assert seen[0]['pc_map'][0].abs().sum() > 0 and seen[0]['pc_map'][1].abs().sum() == 0
    sum(losses.values()).backward()
    # every weight of the head and the backbone learns (FPN outputs of levels 1-3 unused)
    missing = [n for n, p in model.named_parameters()
               if n.endswith('weight') and 'fpn_convs' not in n
               and (p.grad is None or not p.grad.abs().sum() > 0)]
    assert not missing, missing
    model.eval()
    seen.clear()
    with torch.no_grad():
        out = model.predict(inputs, samples)
        cls_scores, bbox_preds = model._forward(inputs, samples)
    h.remove()
    # inference associates with the top-K primary detections
    assert seen[-1]['matched'].shape == (2, head.test_cfg['topk'])
    for o in out:
        p = o.pred_instances_3d
        assert p.bboxes_3d.tensor.shape == (100, 9) and p.scores_3d.shape == (100,)
        assert bool((p.scores_3d[:-1] >= p.scores_3d[1:]).all())
    assert cls_scores[0].shape == (2, 1, 16, 40) and bbox_preds[0].shape[:2] == (2, 29)


def test_a_sample_without_2d_gt_still_has_targets():
    head = _cf_model().pts_bbox_head
    inputs, samples = make_batch(seed=4)
    l2i = torch.tensor(np.stack(samples[0].metainfo['lidar2img']), dtype=torch.float32)
    metas = [dict(lidar2img=l2i, radar_origin=torch.zeros(3), batch_input_shape=(64, 160))
             for _ in samples]
    feat = torch.zeros(2, 1, 128, 16, 40)
    geo = head._geometry(metas, feat[:, 0])
    gt3d = [s.gt_instances_3d for s in samples]
    with_2d = head.get_targets(gt3d, [s.gt_instances for s in samples], geo, 'cpu')
    mixed = head.get_targets(gt3d, [samples[0].gt_instances, None], geo, 'cpu')
    assert mixed['mask'].tolist() == with_2d['mask'].tolist() == [[True], [True]]
    assert torch.equal(mixed['ind'][0], with_2d['ind'][0])
    # sample 1: the 2D box from the projected 3D corners (the factory's is a square)
    assert torch.allclose(mixed['depth'], with_2d['depth'])
    losses = head.loss([feat.requires_grad_()], None, metas, gt3d,
                       [samples[0].gt_instances, None])
    assert all(torch.isfinite(v) for v in losses.values())


@pytest.mark.slow
def test_overfit_one_batch():
    """One batch of 2 samples (32 x 96, one drone each, radar on one), 100 AdamW steps:
    the loss falls > 5x and the top box of each sample lands within 1 m of its GT centre
    (measured: total 17.9 -> 0.38, centre errors 0.03 / 0.17 m; ~50 s on one thread)."""
    torch.manual_seed(0)
    model = _cf_model(circle_nms=True, depth_init=20.0)   # the configs' NMS and depth prior
    inputs, samples = key_frame_batch(seed=1, h=32, w=96, empty_radar=(1,))
    hist = train_steps(model, inputs, samples, steps=100, lr=1e-3, decay_at=0.7)
    assert min(hist[-5:]) < hist[0] / 5, (hist[0], hist[-5:])
    errs = top_box_errors(model, inputs, samples)
    assert max(errs) < 1.0, (errs, hist[0], hist[-5:])
