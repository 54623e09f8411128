"""RCMFusionHead: the CPU config's structure, the refined-box L1 and the decoding of the
refined boxes hand-checked, loss / predict / gradients end to end through SRCFUAV on the
generated batch cut to one frame, and (slow) overfitting one batch."""
import pytest
import torch
from _detector_factory import build_model, key_frame_batch, top_box_errors, train_steps
from mmengine.config import Config
from mmengine.structures import InstanceData

RCM_CPU_CONFIG = 'configs/baselines/rcm-fusion-cpu_r18_1f_192x512_1e_uav.py'


def small_rcm_cfg(dropout=None, num_query=30):
    cfg = Config.fromfile(RCM_CPU_CONFIG)
    model = cfg.model
    head = model.pts_bbox_head
    head.encoder.update(bev_h=9, bev_w=18)
    head.decoder.update(num_query=num_query, num_layers=2)
    head.num_refine = num_query
    model.radar_encoder.pillar_size = (2.0, 2.0)     # the 36 x 18 map resized to 18 x 9
    if dropout is not None:
        head.encoder.layer_cfg.update(dropout=dropout, ffn_drop=dropout)
        head.decoder.update(dropout=dropout, ffn_drop=dropout)
    return model


def _off_symmetric_init(model):
    torch.manual_seed(1)
    for name, mod in model.named_modules():
        if name.endswith(('sampling_offsets', 'attention_weights')):
            torch.nn.init.normal_(mod.weight, std=0.01)


def test_builds_from_cpu_config():
    from srcf_uav.models import (InstanceLevelFusion, RadarGuidedBEVAttention,
                                 RadarPillarBEVEncoder, RCMFusionEncoderLayer)
    model = build_model(Config.fromfile(RCM_CPU_CONFIG).model)
    head = model.pts_bbox_head
    assert type(head).__name__ == 'RCMFusionHead' and head.num_frames == 1
    assert isinstance(model.radar_encoder, RadarPillarBEVEncoder)
    assert len(head.encoder.layers) == 2
    assert all(type(lay) is RCMFusionEncoderLayer and type(lay.tsa) is
               RadarGuidedBEVAttention and lay.gating.cam_gate.kernel_size == (7, )
               for lay in head.encoder.layers)
    assert isinstance(head.refine, InstanceLevelFusion) and head.num_refine == 30
    assert head.loss_refine.loss_weight == 0.25


def _hand_out(head, gt9, q_match=5, shift=1.0):
    """Head outputs with query ``q_match`` on the GT (scored high), the others far, and the
    refined top-3 = the decoder's boxes with ``q_match`` moved ``shift`` m along x."""
    from srcf_uav.models.box_coding import lidar_to_query
    Q = 30
    torch.manual_seed(0)
    boxes = lidar_to_query(torch.tensor([[30.0, 33.0, 14.0, 2.0, 2.0, 2.0, 0.0, 0.0, 0.0]]),
                           head.pc_range).repeat(Q, 1)
    boxes[:, :2] += torch.rand(Q, 2) * 0.05
    boxes[q_match] = lidar_to_query(gt9, head.pc_range)[0]
    cls = torch.full((1, Q, 1), -5.0)
    cls[0, q_match] = 5.0
    index = torch.tensor([[q_match, 0, 1]])
    refined = boxes[index[0]].clone()[None]
    refined[0, 0, 0] += shift / (head.pc_range[3] - head.pc_range[0])
    return dict(cls_scores=[cls], bbox_preds=[boxes[None]], init=dict(proposal=None),
                refine=dict(index=index, bbox=refined,
                            has_points=torch.tensor([[True, False, False]])))


def test_refine_loss_and_decoding_of_the_refined_boxes_hand_checked():
    from mmdet3d.structures import LiDARInstance3DBoxes
    model = build_model(small_rcm_cfg())
    head = model.pts_bbox_head
    gt9 = torch.tensor([[2.0, 20.0, 3.0, 0.35, 0.3, 0.12, 0.3, 1.0, -0.5]])
    out = _hand_out(head, gt9)
    gt = InstanceData()
    gt.bboxes_3d = LiDARInstance3DBoxes(gt9, box_dim=9)
    gt.labels_3d = torch.zeros(1, dtype=torch.long)
    # the last layer matches query 5 to the GT; its refined box is 1 m off in x only:
    # 0.25 (loss weight) x 2.0 (code weight of x) x 1 m / 1 positive = 0.5
    loss = head.refine_loss(out, [gt])
    assert float(loss) == pytest.approx(0.5, abs=1e-4)
    losses = head.loss_by_feat(out, [dict()], [gt])
    assert float(losses['refine.loss_bbox']) == pytest.approx(0.5, abs=1e-4)
    assert float(losses['loss_bbox']) < 1e-4              # the decoder's box is on the GT
    # decoding: the top box is the refined one (1 m along x), not the decoder's
    head.bbox_coder.score_threshold = None
    res = head.predict_by_feat(out, [dict(box_type_3d=LiDARInstance3DBoxes)])[0]
    top = res.bboxes_3d.tensor[res.scores_3d.argmax()]
    torch.testing.assert_close(top[:3], gt9[0, :3] + torch.tensor([1.0, 0.0, 0.0]),
                               atol=1e-4, rtol=0)
    res0 = super(type(head), head).predict_by_feat(out, [dict()])[0]
    torch.testing.assert_close(res0.bboxes_3d.tensor[res0.scores_3d.argmax()][:3],
                               gt9[0, :3], atol=1e-4, rtol=0)


def test_loss_predict_and_gradients_end_to_end():
    cfg = small_rcm_cfg()
    cfg.img_backbone.zero_init_residual = False
    model = build_model(cfg)
    _off_symmetric_init(model)
    inputs, samples = key_frame_batch(seed=0)
    model.train()
    out_holder = {}
    h = model.pts_bbox_head.refine.register_forward_hook(
        lambda m, a, o: out_holder.update(o))
    losses = model(inputs, samples, mode='loss')
    h.remove()
    assert set(losses) == {'d0.loss_cls', 'd0.loss_bbox', 'loss_cls', 'loss_bbox',
                           'refine.loss_bbox'}
    total = sum(losses.values())
    assert torch.isfinite(total)
    total.backward()
    # everything but the refinement (reached through the refined boxes only, when a
    # matched box has radar points) gets gradients from the decoder's losses
    missing = [n for n, p in model.named_parameters() if p.requires_grad and
               not n.startswith('pts_bbox_head.refine.') and
               (p.grad is None or not p.grad.abs().sum() > 0)]
    assert not missing, missing
    assert out_holder['bbox'].shape == (2, 30, 10)
    model.eval()
    with torch.no_grad():
        preds = model(inputs, samples, mode='predict')
        cls_scores, bbox_preds = model(inputs, samples, mode='tensor')
    assert len(preds) == 2 and preds[0].pred_instances_3d.bboxes_3d.tensor.shape[-1] == 9
    assert cls_scores[-1].shape == (2, 30, 1) and bbox_preds[-1].shape == (2, 30, 10)


def test_radar_bev_reaches_the_bev():
    model = build_model(small_rcm_cfg())
    inputs, samples = key_frame_batch(seed=2, empty_radar=())
    model.eval()
    with torch.no_grad():
        mlvl, radar, metas = model.extract_feat(inputs, samples)
        assert radar.bev.shape[-2:] == (18, 36)
        b1 = model.pts_bbox_head(mlvl, radar, metas)['bev']
        b2 = model.pts_bbox_head(mlvl, radar.replace(bev=radar.bev + 1.0), metas)['bev']
    assert b1.shape == (2, 9 * 18, 128) and not torch.allclose(b1, b2)


# ----------------------------------------------------------------------------- slow
@pytest.mark.slow
def test_overfit_one_batch():
    """SRCFUAV + RCM-Fusion head (one frame, 9 x 18 BEV, 2 encoder / 2 decoder layers, 30
    queries, all refined) on 2 tiny samples (32 x 96, one drone and its 8 radar points
    each): from seed 0, 80 AdamW steps bring the top-scored (refined) box of each sample
    from 27.2 / 26.0 m to within 1 m of its GT centre (measured 0.28 / 0.15 m; both top
    boxes then have radar points, i.e. are refined), the loss to 0.07 x its start (< 0.3
    asserted) and the refinement's L1 from 6.5 to 0.35 (< 0.5 x asserted). 25-45 s on 2
    shared cores."""
    model = build_model(small_rcm_cfg(dropout=0.0), seed=0)
    model.pts_bbox_head.bbox_coder.score_threshold = None
    inputs, samples = key_frame_batch(seed=1, h=32, w=96, empty_radar=())
    refine = []
    hist = train_steps(model, inputs, samples, steps=80, lr=1e-3, decay_at=0.7,
                       on_step=lambda losses: refine.append(
                           float(losses['refine.loss_bbox'].detach())))
    errs = top_box_errors(model, inputs, samples)
    assert max(errs) < 1.0, (errs, hist[::10])
    assert min(hist[-5:]) < 0.3 * hist[0], hist[::10]
    assert max(refine[:10]) > 0 and min(refine[-5:]) < 0.5 * max(refine[:10]), refine[::10]
