"""tools/visualize_results.py: Fig. 5 / Fig. 6 figures of trained detectors.

A tiny fake data root (tests/test_datasets/_info_factory.py: 480x270 frames, a drone on a
known track), the small SRCF-UAV of tests/test_models/_detector_factory.py saved as two
untrained checkpoints, and the tool's ``main`` run on them: with the real models, and
with hand-placed predictions (``predict`` replaced) to check where each colour lands.
"""
import itertools
import json
import os.path as osp
import sys

import cv2
import mmengine
import numpy as np
import pytest
import torch
from mmdet3d.structures import LiDARInstance3DBoxes
from mmengine.config import Config
from mmengine.runner import save_checkpoint
from mmengine.structures import InstanceData

from srcf_uav.visualization.uav_visualizer import (GT_COLOR, METHOD_COLORS, PRED_COLOR,
                                                   draw_uav_sample)

REPO = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))
for sub in ('test_datasets', 'test_models'):
    sys.path.insert(0, osp.join(REPO, 'tests', sub))
from _detector_factory import CPU_CONFIG, build_model, small_model_cfg  # noqa: E402
from _info_factory import (PLATFORM2CAM_ROT, _drone_track, make_fake_data_root,  # noqa: E402
                           scaled_intrinsics)

SRC_W, SRC_H = 480, 270          # fake frames
# the CPU config's test pipeline: width fitted, rows centred (cropped or padded)
NET_H, NET_W = Config.fromfile(osp.join(REPO, CPU_CONFIG)).test_img_size
BEV_RANGE, RES = (-20.0, 0.0, 20.0, 40.0), 0.05   # the dataset config's visualizer
BEV_PX = 800
NUM_SAMPLES = 3
OTHER_COLOR = METHOD_COLORS[1]   # the second method's default colour (Fig. 6's blue)
# the platform frame -> network-input pixels, independent of the tool: the source K scaled
# by NET_W / SRC_W, then the centred crop of the NET_H rows
SCALE = NET_W / SRC_W
CROP_Y = (round(SRC_H * SCALE) - NET_H) / 2


def _lidar2img_net():
    aug = np.array([[SCALE, 0, 0], [0, SCALE, -CROP_Y], [0, 0, 1]])
    m = np.eye(4)
    m[:3, :3] = aug @ scaled_intrinsics(SRC_W, SRC_H) @ PLATFORM2CAM_ROT
    m[:3, 3] = aug @ scaled_intrinsics(SRC_W, SRC_H) @ (-PLATFORM2CAM_ROT @ [0, 0, 0.1])
    return m


def _img_px(xyz):
    hom = _lidar2img_net() @ np.append(xyz, 1.0)
    return int(round(hom[1] / hom[2])), int(round(hom[0] / hom[2]))   # row, col


def _bev_px(x, y):
    return int(round((BEV_RANGE[3] - y) / RES)), int(round((x - BEV_RANGE[0]) / RES))


def _count(img, rc, color, half=14, tol=40):
    r, c = rc
    patch = img[max(r - half, 0):r + half, max(c - half, 0):c + half].astype(int)
    return int((np.abs(patch - np.array(color)).max(-1) < tol).sum())


def _read(path):
    return cv2.cvtColor(cv2.imread(path), cv2.COLOR_BGR2RGB)


def _centre(box):
    """Geometric centre of a bottom-centred (x, y, z, l, w, h, ...) box."""
    return np.array([box[0], box[1], box[2] + box[5] / 2])


@pytest.fixture(scope='module')
def setup(tmp_path_factory):
    """Data root (lighting / drone varied per sample), config, two checkpoints."""
    tmp = tmp_path_factory.mktemp('vis_results')
    info_path = make_fake_data_root(tmp / 'data', num_samples=NUM_SAMPLES, split='test',
                                    width=SRC_W, height=SRC_H)
    info = mmengine.load(info_path)
    info['data_list'][1]['lighting'] = 'night'
    info['data_list'][2]['drone_model'] = 'm350rtk'
    mmengine.dump(info, info_path)
    cfg = Config.fromfile(osp.join(REPO, CPU_CONFIG))
    cfg.model = small_model_cfg()
    cfg_path = str(tmp / 'small.py')
    cfg.dump(cfg_path)
    ckpts = []
    for seed in (0, 1):
        ckpts.append(str(tmp / f'seed{seed}.pth'))
        save_checkpoint(build_model(seed=seed).state_dict(), ckpts[-1])
    return dict(root=str(tmp / 'data'), cfg=cfg_path, ckpts=ckpts, tmp=tmp, info=info)


def _argv(setup, out_dir, *extra):
    c = setup['cfg']
    return [c, setup['ckpts'][0], '--name', 'Ours', '--method', 'Other', c,
            setup['ckpts'][1], '--data-root', setup['root'], '--split', 'test',
            '--out-dir', str(out_dir), '--device', 'cpu', *extra]


def test_real_models_two_methods(setup, load_tool):
    out = setup['tmp'] / 'real'
    topk = 2
    records = load_tool('visualize_results').main(_argv(
        setup, out, '--num', '2', '--score-thr', '0', '--topk', str(topk), '--save-panels',
        '--cfg-options', 'model.pts_bbox_head.test_cfg.score_threshold=0.0'))
    assert [r['index'] for r in records] == [0, 1]
    summary = json.load(open(out / 'results.json'))
    assert [m['name'] for m in summary['methods']] == ['Ours', 'Other']
    assert [tuple(m['color']) for m in summary['methods']] == [PRED_COLOR, OTHER_COLOR]
    for rec in records:
        fig, img, bev = (_read(rec['png'].replace('.png', s))
                         for s in ('.png', '_img.png', '_bev.png'))
        assert img.shape == (NET_H, NET_W, 3) and bev.shape == (BEV_PX, BEV_PX, 3)
        assert fig.shape == (NET_H + NET_W, NET_W, 3)       # BEV scaled to the image width
        assert np.array_equal(fig[:NET_H], img)
        # the GT (the fake drone's track) is green where it projects, and in the BEV
        gt = _drone_track(rec['index'], NUM_SAMPLES)
        np.testing.assert_allclose(rec['gt_bboxes_3d'][0][:7], gt, atol=1e-5)
        assert _count(img, _img_px(_centre(gt)), GT_COLOR) > 10
        assert _count(bev, _bev_px(*gt[:2]), GT_COLOR) > 10
        # the real models' outputs: kept, sorted, at most topk; colours where they land
        for name, color in (('Ours', PRED_COLOR), ('Other', OTHER_COLOR)):
            scores = rec['preds'][name]['scores_3d']
            assert 0 < len(scores) <= topk and scores == sorted(scores, reverse=True)
            for box in rec['preds'][name]['bboxes_3d']:
                r, c = _bev_px(*box[:2])
                if 0 <= r < BEV_PX and 0 <= c < BEV_PX:
                    assert _count(bev, (r, c), color, half=4) > 0, (name, box)
    # the raw key frame is the source JPEG after the test resize / crop, in RGB order
    raw = _read(records[0]['png'].replace('.png', '_raw.png'))
    src = _read(osp.join(setup['root'],
                         setup['info']['data_list'][0]['images']['CAM_FRONT']['img_path']))
    src = cv2.resize(src, (NET_W, round(SRC_H * SCALE)), interpolation=cv2.INTER_LINEAR)
    crop = src[int(CROP_Y):int(CROP_Y) + NET_H]
    assert np.abs(raw.astype(int) - crop).mean() < 6
    assert _count(raw, _img_px(_centre(_drone_track(0, NUM_SAMPLES))), GT_COLOR) == 0


def _pred(rows, scores):
    return InstanceData(bboxes_3d=LiDARInstance3DBoxes(torch.tensor(rows, dtype=torch.float32),
                                                       box_dim=9),
                        scores_3d=torch.tensor(scores), labels_3d=torch.zeros(len(scores)))


def test_hand_placed_predictions(setup, monkeypatch, load_tool):
    """Main method red on the image and in the BEV, the other method only in the BEV, a
    box under the score threshold nowhere."""
    ours = [2.0, 20.0, 1.5, 0.6, 0.6, 0.3, 0.0, 0.0, 0.0]
    weak = [6.0, 10.0, 1.0, 0.6, 0.6, 0.3, 0.0, 0.0, 0.0]   # score below --score-thr
    other = [-7.0, 26.0, 2.0, 0.6, 0.6, 0.3, 0.0, 0.0, 0.0]
    tool = load_tool('visualize_results')
    preds = itertools.cycle([_pred([weak, ours], [0.2, 0.9]), _pred([other], [0.8])])
    monkeypatch.setattr(tool, 'predict', lambda model, item: next(preds))
    out = setup['tmp'] / 'placed'
    rec, = tool.main(_argv(setup, out, '--sample-idx', '0', '--score-thr', '0.5',
                           '--save-panels', '--color', 'Other=255,215,0'))
    img, bev = (_read(rec['png'].replace('.png', s)) for s in ('_img.png', '_bev.png'))
    yellow = (255, 215, 0)
    assert _count(img, _img_px(_centre(ours)), PRED_COLOR) > 10
    assert _count(bev, _bev_px(*ours[:2]), PRED_COLOR) > 10
    assert _count(bev, _bev_px(*other[:2]), yellow) > 10
    assert _count(img, _img_px(_centre(other)), yellow) == 0    # not on the image
    assert _count(img, _img_px(_centre(weak)), PRED_COLOR) == 0
    assert _count(bev, _bev_px(*weak[:2]), PRED_COLOR) == 0
    assert rec['preds']['Ours']['scores_3d'] == pytest.approx([0.9])
    # the legend, top left, names both methods in their colours
    legend = bev[:BEV_PX // 8, :BEV_PX // 4]
    for color in (GT_COLOR, PRED_COLOR, yellow):
        assert _count(legend, (0, 0), color, half=BEV_PX) > 10


def test_sample_selection(setup, monkeypatch, load_tool):
    tool = load_tool('visualize_results')
    monkeypatch.setattr(tool, 'predict', lambda model, item: _pred(np.zeros((0, 9)), []))
    monkeypatch.setattr(tool, 'build_detector', lambda cfg, ckpt, device: None)
    out = setup['tmp'] / 'select'

    def indices(*extra):
        return [r['index'] for r in tool.main(_argv(setup, out, *extra))]

    assert indices('--lighting', 'night') == [1]
    assert indices('--drone', 'mavic3e', '--lighting', 'sunny') == [0]
    assert indices('--sample-idx', '2', '0', '--num', '1') == [2]
    assert indices('--lighting', 'sunny', 'night', '--num', '2') == [0, 1]
    # --spread: evenly over all matches, first and last included
    assert indices('--num', '2', '--spread') == [0, NUM_SAMPLES - 1]
    assert osp.isfile(out / f'00001_{setup["info"]["data_list"][1]["token"]}.png')
    with pytest.raises(SystemExit, match='no sample'):
        indices('--lighting', 'dusk')
    with pytest.raises(SystemExit, match='out of range'):
        indices('--sample-idx', str(NUM_SAMPLES))
    with pytest.raises(SystemExit, match='distinct'):
        tool.main([setup['cfg'], setup['ckpts'][0], '--method', 'SRCF-UAV', setup['cfg'],
                   setup['ckpts'][1], '--out-dir', str(out)])


def test_image_methods_subset():
    """draw_uav_sample(image_methods=...) keeps the other methods off the image only."""
    h, w = 270, 480
    l2i = np.eye(4)
    l2i[:3, :3] = scaled_intrinsics(w, h) @ PLATFORM2CAM_ROT
    boxes = {'a': np.array([[-2.0, 15.0, 1.0, 1.0, 1.0, 0.5, 0, 0, 0]]),
             'b': np.array([[3.0, 15.0, 1.0, 1.0, 1.0, 0.5, 0, 0, 0]])}
    colors = {'a': PRED_COLOR, 'b': OTHER_COLOR}
    img, bev = draw_uav_sample(np.zeros((h, w, 3), np.uint8), l2i, None, methods=boxes,
                               method_colors=colors, image_methods=['a'],
                               bev_range=BEV_RANGE, bev_resolution=RES)
    img_all, _ = draw_uav_sample(np.zeros((h, w, 3), np.uint8), l2i, None, methods=boxes,
                                 method_colors=colors, bev_range=BEV_RANGE,
                                 bev_resolution=RES)
    full = (0, 0)
    assert _count(img, full, PRED_COLOR, half=w) > 10
    assert _count(img, full, OTHER_COLOR, half=w) == 0
    assert _count(img_all, full, OTHER_COLOR, half=w) > 10
    for name in boxes:
        assert _count(bev, _bev_px(*boxes[name][0, :2]), colors[name]) > 10
