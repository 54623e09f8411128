"""Image + BEV drawing, the registered visualiser, and tools/browse_dataset.py."""
import os
import os.path as osp
import sys

import cv2
import numpy as np
from mmengine.registry import init_default_scope

import srcf_uav  # noqa: F401
from mmdet3d.registry import VISUALIZERS
from mmdet3d.structures import LiDARInstance3DBoxes
from srcf_uav.visualization import draw_uav_sample
from srcf_uav.visualization.uav_visualizer import GT_COLOR, METHOD_COLORS, PRED_COLOR

REPO = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))
sys.path.insert(0, osp.join(REPO, 'tests', 'test_datasets'))
from _info_factory import PLATFORM2CAM_ROT, make_fake_data_root, scaled_intrinsics  # noqa

init_default_scope('mmdet3d')
H, W = 270, 480
BEV_RANGE = (-10.0, 0.0, 10.0, 20.0)
RES = 0.05


def _lidar2img():
    l2c = np.eye(4)
    l2c[:3, :3] = PLATFORM2CAM_ROT
    k4 = np.eye(4)
    k4[:3, :3] = scaled_intrinsics(W, H)
    return k4 @ l2c


def _count(img, color, tol=40):
    return int((np.abs(img.astype(int) - np.array(color)).max(-1) < tol).sum())


def _bev_px(x, y):
    """(row, col) of a platform point in the BEV (north up)."""
    return int(round((BEV_RANGE[3] - y) / RES)), int(round((x - BEV_RANGE[0]) / RES))


GT = np.array([[1.0, 10.0, 0.5, 1.2, 1.0, 0.5, 0.3, 2.0, 1.0]])
PRED = np.array([[-4.0, 12.0, 1.0, 1.2, 1.0, 0.5, -0.5, 0.0, 0.0]])


def test_draw_image_and_bev():
    img = np.full((H, W, 3), 90, np.uint8)
    radar = np.array([[5.0, 15.0, 0.0, 1.0, 0.0], [-6.0, 5.0, 0.0, 1.0, 3.0]], np.float32)
    out, bev = draw_uav_sample(img, _lidar2img(), LiDARInstance3DBoxes(GT, box_dim=9), PRED,
                               radar, bev_range=BEV_RANGE, bev_resolution=RES)
    assert out.shape == (H, W, 3) and bev.shape == (400, 400, 3)
    assert np.array_equal(img, np.full((H, W, 3), 90, np.uint8))   # input untouched
    # the GT box edges are green around its projection, the prediction red around its own
    P = _lidar2img()
    for box, color in ((GT[0], GT_COLOR), (PRED[0], PRED_COLOR)):
        hom = P @ np.array([box[0], box[1], box[2] + box[5] / 2, 1.0])
        u, v = (hom[:2] / hom[2]).round().astype(int)
        patch = out[max(v - 40, 0):v + 40, max(u - 40, 0):u + 40]
        assert _count(patch, color) > 20, color
    # BEV: boxes at their place, radar points drawn (static grey, moving cyan)
    for box, color in ((GT[0], GT_COLOR), (PRED[0], PRED_COLOR)):
        r, c = _bev_px(box[0], box[1])
        assert _count(bev[r - 20:r + 20, c - 20:c + 20], color) > 20
    r, c = _bev_px(5.0, 15.0)
    assert (bev[r - 1:r + 2, c - 1:c + 2] > 150).all()
    r, c = _bev_px(-6.0, 5.0)
    assert _count(bev[r - 2:r + 3, c - 2:c + 3], (0, 220, 255)) > 0


def test_several_methods_in_one_bev():
    methods = {'SRCF-UAV': PRED, 'BEVFormer': PRED + [1, 1, 0, 0, 0, 0, 0, 0, 0],
               'RCM': PRED + [2, -1, 0, 0, 0, 0, 0, 0, 0]}
    _, bev = draw_uav_sample(None, None, GT, methods=methods, bev_range=BEV_RANGE,
                             bev_resolution=RES)
    for color in (GT_COLOR,) + METHOD_COLORS[:3]:
        assert _count(bev, color, tol=10) > 20, color


def test_visualizer_add_datasample_and_empty(tmp_path):
    from mmdet3d.structures import Det3DDataSample
    from mmengine.structures import InstanceData
    import torch
    vis = VISUALIZERS.build(dict(type='UAVLocalVisualizer', name='test_uav_vis',
                                 bev_range=BEV_RANGE, bev_resolution=RES))
    sample = Det3DDataSample(metainfo=dict(lidar2img=np.stack([_lidar2img()] * 4)))
    sample.gt_instances_3d = InstanceData(bboxes_3d=LiDARInstance3DBoxes(GT, box_dim=9))
    sample.pred_instances_3d = InstanceData(
        bboxes_3d=LiDARInstance3DBoxes(np.concatenate([PRED, GT]), box_dim=9),
        scores_3d=torch.tensor([0.9, 0.1]))
    imgs = torch.full((4, 3, H, W), 60, dtype=torch.uint8)
    out = str(tmp_path / 'fig.png')
    fig = vis.add_datasample('s', dict(img=imgs, points=torch.zeros(0, 5)), sample,
                             out_file=out, pred_score_thr=0.5)
    assert osp.isfile(out) and fig.shape[1] == W and fig.shape[0] == H + 400 * W // 400
    assert _count(fig, PRED_COLOR) > 20 and _count(fig, GT_COLOR) > 20
    # no boxes, no points: still a figure
    _, bev = draw_uav_sample(None, None, np.zeros((0, 9)), radar_points=np.zeros((0, 5)))
    assert bev.ndim == 3


def test_browse_dataset_writes_pngs(tmp_path, load_tool):
    root = tmp_path / 'data'
    make_fake_data_root(root, num_samples=2)
    out_dir = tmp_path / 'browse'
    cfg = osp.join(REPO, 'configs', '_base_', 'datasets', 'uav_radar_camera.py')
    written = load_tool('browse_dataset').main([
        cfg, '--split', 'train', '--out-dir', str(out_dir), '--num', '2', '--cfg-options',
        f'train_dataloader.dataset.data_root={root}/'])
    assert len(written) == 4 and sorted(os.listdir(out_dir)) == sorted(
        osp.basename(p) for p in written)
    img = cv2.cvtColor(cv2.imread(next(p for p in written if p.endswith('_img.png'))),
                       cv2.COLOR_BGR2RGB)
    bev = cv2.cvtColor(cv2.imread(next(p for p in written if p.endswith('_bev.png'))),
                       cv2.COLOR_BGR2RGB)
    assert img.shape == (320, 832, 3) and img.std() > 10      # a real picture
    assert _count(img, GT_COLOR) > 10                        # the GT box drawn on it
    assert _count(bev, GT_COLOR) > 10                        # and in the BEV
    assert (bev.max(-1) > 150).sum() > 20                    # radar points drawn
