"""NMSFreeBBoxCoder: top-k, threshold, post-centre range, decode round trip."""
import math

import torch
from mmdet3d.registry import TASK_UTILS
from mmdet3d.structures import LiDARInstance3DBoxes

import srcf_uav.models  # noqa: F401
from srcf_uav.models.box_coding import lidar_to_query

PC_RANGE = [-36.0, -1.0, -2.0, 36.0, 36.0, 16.0]


def _coder(**kw):
    return TASK_UTILS.build(dict(type='NMSFreeBBoxCoder', pc_range=PC_RANGE, **kw))


def _boxes(n):
    g = torch.Generator().manual_seed(0)
    t = torch.rand(n, 9, generator=g)
    t[:, 0] = t[:, 0] * 40 - 20
    t[:, 1] = t[:, 1] * 30 + 2
    t[:, 2] = t[:, 2] * 10
    t[:, 3:6] = t[:, 3:6] * 0.5 + 0.2
    t[:, 6] = t[:, 6] * 2 * math.pi - math.pi
    t[:, 7:] = t[:, 7:] * 10 - 5
    return t


def test_topk_and_threshold():
    q = lidar_to_query(_boxes(6), PC_RANGE)
    logits = torch.tensor([[-3.0, 0.1], [2.0, -4.0], [0.5, 1.5], [-6.0, -6.0],
                           [4.0, 0.0], [-1.0, -2.0]])
    out = _coder(num_classes=2, max_num=3).decode(logits, q)
    assert out['scores'].tolist() == sorted(out['scores'].tolist(), reverse=True)
    assert torch.allclose(out['scores'], torch.tensor([4.0, 2.0, 1.5]).sigmoid())
    assert out['labels'].tolist() == [0, 0, 1]
    assert out['query_index'].tolist() == [4, 1, 2]
    assert isinstance(out['bboxes'], LiDARInstance3DBoxes) and out['bboxes'].box_dim == 9
    out = _coder(num_classes=2, max_num=12, score_threshold=0.5).decode(logits, q)
    assert (out['scores'] >= 0.5).all()
    assert len(out['scores']) == int((logits.sigmoid() >= 0.5).sum())
    # max_num larger than Q x C
    out = _coder(num_classes=2, max_num=100).decode(logits, q)
    assert len(out['scores']) == 12


def test_decode_round_trip():
    boxes = _boxes(5)
    q = lidar_to_query(LiDARInstance3DBoxes(boxes, box_dim=9), PC_RANGE)
    logits = torch.linspace(3, -3, 5)[:, None]
    out = _coder(max_num=5).decode(logits, q)
    assert out['query_index'].tolist() == [0, 1, 2, 3, 4]
    assert torch.allclose(out['bboxes'].tensor, boxes, atol=1e-4)


def test_bf16_head_outputs_decode_in_fp32():
    """The bf16 inference mode hands bf16 logits / boxes to the coder: scores come out
    fp32 (the metric converts them to numpy) and in the order of the logits. The two
    logits below are adjacent bf16 values whose sigmoids round to one bf16 value."""
    logits = torch.tensor([[2.015625], [2.03125], [-1.0]], dtype=torch.bfloat16)
    assert logits[0] != logits[1] and logits[0].sigmoid() == logits[1].sigmoid()
    q = lidar_to_query(_boxes(3), PC_RANGE).to(torch.bfloat16)
    out = _coder(max_num=3).decode(logits, q)
    assert out['scores'].dtype == out['bboxes'].tensor.dtype == torch.float32
    assert out['query_index'].tolist() == [1, 0, 2]
    assert torch.allclose(out['scores'], logits.float().sigmoid().flatten()[[1, 0, 2]])


def test_post_center_range_and_batch():
    boxes = _boxes(4)
    boxes[0, 0] = 30.0                 # outside x < 25
    q = lidar_to_query(boxes, PC_RANGE)
    logits = torch.zeros(2, 4, 1)
    outs = _coder(max_num=4, post_center_range=[-25, -1, -2, 25, 36, 16]).decode(
        logits, torch.stack([q, q]))
    assert len(outs) == 2
    for out in outs:
        assert len(out['scores']) == 3 and 0 not in out['query_index'].tolist()


def test_decode_known_box():
    # pc_range (-36, -1, -2, 36, 36, 16): normalised centre (0.5, 0.5, 0.5) is
    # (0, 17.5, 7) m; h = 0.2 puts the bottom at 6.9; yaw from (sin, cos) = (1, 0) is pi/2.
    q = torch.tensor([[0.5, 0.5, 0.5, math.log(0.3), math.log(0.4), math.log(0.2), 1.0, 0.0,
                       1.5, -2.0]])
    out = _coder(num_classes=1, max_num=5).decode(torch.tensor([[0.0]]), q)
    expect = torch.tensor([[0.0, 17.5, 6.9, 0.4, 0.3, 0.2, math.pi / 2, 1.5, -2.0]])
    assert torch.allclose(out['bboxes'].tensor, expect, atol=1e-5)
    assert torch.allclose(out['bboxes'].gravity_center, torch.tensor([[0.0, 17.5, 7.0]]),
                          atol=1e-5)
    assert out['scores'].tolist() == [0.5]


def test_circle_nms_drops_lower_boxes_within_the_radius_per_class():
    # four boxes of class 0: A (0, 10) 0.9, B 1.5 m from A 0.8, C 2.5 m from A 0.7,
    # D on A but class 1 (another class is not suppressed); radius 2 m keeps A, C, D
    boxes = torch.zeros(4, 9)
    boxes[:, 3:6] = 0.4
    boxes[:, :2] = torch.tensor([[0.0, 10.0], [1.5, 10.0], [0.0, 12.5], [0.0, 10.0]])
    q = lidar_to_query(boxes, PC_RANGE)
    scores = torch.tensor([0.9, 0.8, 0.7, 0.6])
    logits = torch.full((4, 2), -20.0)
    logits[[0, 1, 2], 0] = torch.logit(scores[:3])
    logits[3, 1] = torch.logit(scores[3])
    out = _coder(num_classes=2, max_num=4, circle_nms_radius=2.0).decode(logits, q)
    assert out['query_index'].tolist() == [0, 2, 3]
    assert torch.allclose(out['scores'], scores[[0, 2, 3]])
    assert out['labels'].tolist() == [0, 0, 1]
    # 1.5 m is outside a 1 m radius: all four stay; None (default) is NMS-free
    assert _coder(num_classes=2, max_num=4, circle_nms_radius=1.0).decode(
        logits, q)['query_index'].tolist() == [0, 1, 2, 3]
    assert _coder(num_classes=2, max_num=4).decode(logits, q)['query_index'].tolist() == \
        [0, 1, 2, 3]
