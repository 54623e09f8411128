"""UAVRadarCameraDataset: parsing, filtering, GT round trip, errors, and a real batch."""
import copy
import os
import os.path as osp

import mmengine
import numpy as np
import pytest
import torch
from _info_factory import KINECT_DIST, make_fake_data_root
from mmdet3d.registry import DATASETS, MODELS
from mmdet3d.structures import LiDARInstance3DBoxes
from mmengine.config import Config
from mmengine.dataset import pseudo_collate
from mmengine.registry import init_default_scope

import srcf_uav  # noqa: F401  (registers the dataset and transforms)
from srcf_uav.recording import RecordingError

REPO = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))
CONFIG = osp.join(REPO, 'configs', '_base_', 'datasets', 'uav_radar_camera.py')
init_default_scope('mmdet3d')


@pytest.fixture(scope='module')
def cfg():
    return Config.fromfile(CONFIG)


def _dataset(cfg, root, loader='train_dataloader', **overrides):
    ds = copy.deepcopy(cfg[loader]['dataset'])
    ds.update(data_root=str(root) + '/', ann_file='uav_infos_train.pkl', **overrides)
    return DATASETS.build(ds)


def test_length_and_filter_empty_gt(cfg, tmp_path):
    make_fake_data_root(tmp_path, num_samples=4, empty_samples=(1, 3))
    assert len(_dataset(cfg, tmp_path)) == 2
    assert len(_dataset(cfg, tmp_path, filter_empty_gt=False)) == 4
    test = _dataset(cfg, tmp_path, 'test_dataloader')
    assert len(test) == 4
    assert tuple(test.metainfo['classes']) == ('uav',)


def test_boxes_and_annotations_round_trip(cfg, tmp_path):
    info = mmengine.load(make_fake_data_root(tmp_path, num_samples=2))
    ds = _dataset(cfg, tmp_path)
    for i, raw in enumerate(info['data_list']):
        d = ds.get_data_info(i)
        inst = raw['instances']
        ann = d['ann_info']
        boxes = ann['gt_bboxes_3d']
        assert isinstance(boxes, LiDARInstance3DBoxes) and boxes.box_dim == 9
        want = np.array([x['bbox_3d'] + x['velocity'] for x in inst], np.float32)
        assert np.array_equal(boxes.tensor.numpy(), want)
        # bottom centre as in the info: the gravity centre is half a height up
        assert np.allclose(boxes.gravity_center[:, 2].numpy(), want[:, 2] + want[:, 5] / 2)
        assert np.array_equal(ann['gt_labels_3d'], [0] * len(inst))
        assert np.array_equal(ann['gt_bboxes'], np.array([x['bbox'] for x in inst], np.float32))
        assert np.array_equal(ann['gt_bboxes_labels'], [0] * len(inst))
        assert np.array_equal(ann['centers_2d'],
                              np.array([x['center_2d'] for x in inst], np.float32))
        assert np.array_equal(ann['depths'], np.array([x['depth'] for x in inst], np.float32))
        assert list(ann['drone_model']) == [x['drone_model'] for x in inst]
        # absolute paths from data_root
        assert d['img_path'] == osp.join(str(tmp_path), raw['images']['CAM_FRONT']['img_path'])
        assert osp.isfile(d['img_sweeps'][2]['CAM_FRONT']['img_path'])
        assert osp.isfile(d['radar']['points_path'])
        assert d['lidar2img'].shape == (4, 4)


def test_test_mode_without_instances(cfg, tmp_path):
    make_fake_data_root(tmp_path, num_samples=2, empty_samples=(0, 1))
    ds = _dataset(cfg, tmp_path, 'test_dataloader')
    d = ds.get_data_info(0)
    assert 'ann_info' not in d
    ev = d['eval_ann_info']
    assert ev['gt_bboxes_3d'].tensor.shape == (0, 9) and ev['gt_labels_3d'].shape == (0,)
    assert ev['gt_bboxes'].shape == (0, 4) and ev['centers_2d'].shape == (0, 2)
    out = ds[0]
    assert out['inputs']['img'].shape == (4, 3, 320, 832)
    # a training dataset keeps an empty sample when not filtering, with empty 2D/3D GT
    out = _dataset(cfg, tmp_path, filter_empty_gt=False)[0]
    assert len(out['data_samples'].gt_instances_3d) == 0


def test_missing_file_names_sample_and_field(cfg, tmp_path):
    info = mmengine.load(make_fake_data_root(tmp_path, num_samples=1))
    os.remove(tmp_path / info['data_list'][0]['radar']['points_path'])
    ds = _dataset(cfg, tmp_path)
    with pytest.raises(RecordingError) as e:
        ds[0]
    assert info['data_list'][0]['token'] in str(e.value)
    assert 'radar.points_path' in str(e.value)


def test_real_batch_through_det3d_data_preprocessor(cfg, tmp_path):
    make_fake_data_root(tmp_path, num_samples=2, distortion=KINECT_DIST)
    ds = _dataset(cfg, tmp_path)
    loader = torch.utils.data.DataLoader(ds, batch_size=2, num_workers=0,
                                         collate_fn=pseudo_collate)
    batch = next(iter(loader))
    raw0 = batch['inputs']['img'][0].clone()
    pre = MODELS.build(cfg.img_data_preprocessor)
    out = pre(batch, training=True)
    imgs = out['inputs']['imgs']
    assert imgs.shape == (2, 4, 3, 320, 832) and imgs.dtype == torch.float32
    pts = out['inputs']['points']
    assert isinstance(pts, list) and len(pts) == 2 and pts[0].shape[1] == 5
    # BGR uint8 -> RGB, ImageNet-normalised
    mean = torch.tensor(cfg.img_data_preprocessor.mean).view(3, 1, 1)
    std = torch.tensor(cfg.img_data_preprocessor.std).view(3, 1, 1)
    assert torch.allclose(imgs[0, 0], (raw0[0].flip(0).float() - mean) / std, atol=1e-4)
    sample = out['data_samples'][0]
    meta = sample.metainfo
    for key in ('cam2img', 'lidar2cam', 'lidar2img', 'img_timestamp', 'radar_origin',
                'scene', 'lighting', 'drone_model', 'token', 'sample_idx', 'img_shape',
                'ori_shape', 'pad_shape', 'num_views', 'box_type_3d'):
        assert key in meta, key
    assert meta['lidar2img'].shape == (4, 4, 4) and len(meta['img_timestamp']) == 4
    assert meta['img_shape'] == (320, 832) and meta['num_views'] == 4
    gt3d = sample.gt_instances_3d
    assert isinstance(gt3d.bboxes_3d, LiDARInstance3DBoxes) and gt3d.bboxes_3d.box_dim == 9
    assert len(gt3d.labels_3d) == len(gt3d.centers_2d) == len(gt3d.depths) == 1
    assert sample.gt_instances.bboxes.shape == (1, 4)
    # the augmented 2D centre is where the updated lidar2img projects the 3D centre
    c = gt3d.bboxes_3d.gravity_center.numpy()[0]
    hom = meta['lidar2img'][0] @ np.append(c, 1.0)
    assert np.allclose(hom[:2] / hom[2], gt3d.centers_2d.numpy()[0], atol=1e-2)
