"""Loading and augmentation transforms: geometry consistency, undistortion, radar, errors."""
import copy
import os

import cv2
import mmengine
import numpy as np
import pytest
from _info_factory import (KINECT_DIST, PLATFORM2CAM_ROT, make_fake_data_root, project,
                           scaled_intrinsics)

import srcf_uav  # noqa: F401  (registers the transforms)
from srcf_uav.datasets.transforms import (LoadUAVMultiFrameImages, LoadUAVRadarPoints,
                                          UAVImageAug3D, UndistortMapCache)
from srcf_uav.recording import RecordingError

H, W = 270, 480
SIGMA = 2.0


def _lidar2img(K):
    l2c = np.eye(4)
    l2c[:3, :3] = PLATFORM2CAM_ROT
    k4 = np.eye(4)
    k4[:3, :3] = K
    return k4 @ l2c


def _blob(h, w, uv, sigma=SIGMA):
    yy, xx = np.mgrid[0:h, 0:w]
    g = np.exp(-((xx - uv[0]) ** 2 + (yy - uv[1]) ** 2) / (2 * sigma ** 2))
    return np.repeat((g * 250)[..., None], 3, -1).astype(np.uint8)


def _centroid(img):
    g = img[..., 0].astype(np.float64)
    g = np.where(g > 0.2 * g.max(), g, 0)
    yy, xx = np.mgrid[0:g.shape[0], 0:g.shape[1]]
    return np.array([(g * xx).sum() / g.sum(), (g * yy).sum() / g.sum()])


def _results(points_3d, num_frames=4):
    """Synthetic multi-frame results: frame k shows a blob at the projection of point k."""
    K = scaled_intrinsics(W, H)
    P = _lidar2img(K)
    imgs, uvs = [], []
    for p in points_3d[:num_frames]:
        uv, _ = project(P, np.asarray([p]))
        imgs.append(_blob(H, W, uv[0]))
        uvs.append(uv[0])
    k4 = np.eye(4)
    k4[:3, :3] = K
    uv0 = uvs[0]
    return dict(
        img=imgs, cam2img=np.stack([k4] * len(imgs)), lidar2img=np.stack([P] * len(imgs)),
        gt_bboxes=np.array([[uv0[0] - 6, uv0[1] - 4, uv0[0] + 6, uv0[1] + 4]], np.float32),
        centers_2d=np.array([uv0], np.float32)), uvs


POINTS = [(2.0, 15.0, 2.0), (-3.0, 12.0, 0.5), (4.0, 20.0, -0.5), (-1.0, 9.0, 1.5)]


@pytest.mark.parametrize('flip', [False, True])
@pytest.mark.parametrize('keep_ratio', [True, False])
def test_aug_keeps_projections_consistent(flip, keep_ratio):
    np.random.seed(3)
    results, _ = _results(POINTS)
    aug = UAVImageAug3D(final_size=(128, 320), resize_ratio_range=(0.9, 1.3),
                        keep_ratio=keep_ratio, crop_x_range=(0.0, 1.0),
                        crop_y_range=(0.0, 1.0), flip_prob=1.0 if flip else 0.0)
    out = aug(copy.deepcopy(results))
    assert out['flip'] is flip
    assert len(out['img']) == 4 and all(im.shape == (128, 320, 3) for im in out['img'])
    for k, p in enumerate(POINTS):
        uv, d = project(out['lidar2img'][k], np.asarray([p]))
        # the marked content moved exactly where the updated projection puts the point
        assert np.allclose(_centroid(out['img'][k]), uv[0], atol=0.5), (k, uv)
        # cam2img stays the intrinsics of lidar2img
        l2c = np.linalg.inv(results['cam2img'][k]) @ results['lidar2img'][k]
        assert np.allclose(out['cam2img'][k] @ l2c, out['lidar2img'][k])
    uv0, _ = project(out['lidar2img'][0], np.asarray([POINTS[0]]))
    assert np.allclose(out['centers_2d'][0], uv0[0], atol=1e-3)
    x1, y1, x2, y2 = out['gt_bboxes'][0]
    assert x1 < uv0[0, 0] < x2 and y1 < uv0[0, 1] < y2
    assert np.isclose(x2 - x1, 12 * out['scale_factor'][0], rtol=1e-4)


def test_aug_test_mode_deterministic_and_crop_outside_keeps_instances():
    results, _ = _results(POINTS)
    aug = UAVImageAug3D(final_size=(128, 320), resize_ratio_range=(0.5, 2.0),
                        flip_prob=1.0, photometric=dict(prob=1.0, brightness_delta=30),
                        test_mode=True, test_resize_ratio=1.0, test_crop_y=0.5)
    a = aug(copy.deepcopy(results))
    b = aug(copy.deepcopy(results))
    assert not a['flip']
    for x, y in zip(a['img'], b['img']):
        assert np.array_equal(x, y)
    assert np.array_equal(a['lidar2img'], b['lidar2img'])
    # a box entirely above the crop is clipped to zero height but kept (aligned with 3D)
    r = copy.deepcopy(results)
    r['gt_bboxes'] = np.array([[10, 0, 30, 5]], np.float32)
    out = UAVImageAug3D(final_size=(64, 320), test_mode=True)(r)
    assert out['gt_bboxes'].shape == (1, 4)
    assert out['gt_bboxes'][0, 1] == out['gt_bboxes'][0, 3] == 0


def test_photometric_same_for_every_frame():
    np.random.seed(0)
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 255, (H, W, 3), dtype=np.uint8)
    results, _ = _results(POINTS)
    results['img'] = [frame.copy() for _ in range(4)]
    aug = UAVImageAug3D(final_size=(H, W), photometric=dict(
        prob=1.0, brightness_delta=20, contrast_range=(0.6, 1.4),
        saturation_range=(0.6, 1.4), hue_delta=10))
    out = aug(results)
    assert out['img'][0].dtype == np.uint8
    assert not np.array_equal(out['img'][0], frame)
    for im in out['img'][1:]:
        assert np.array_equal(im, out['img'][0])


def test_undistort_maps_distorted_point_to_pinhole():
    w, h = 960, 540
    K = scaled_intrinsics(w, h)
    dist = np.asarray(KINECT_DIST)
    cache = UndistortMapCache()
    pts_cam = np.array([[0.0, 0.0, 10.0], [4.0, -2.0, 10.0], [-5.0, 2.5, 9.0],
                        [6.0, 3.0, 12.0]])
    for p in pts_cam:
        uv_d, _ = cv2.projectPoints(p[None], np.zeros(3), np.zeros(3), K, dist)
        uv_d = uv_d.reshape(2)
        uv_p = (K @ p)[:2] / p[2]
        und = cache.undistort(_blob(h, w, uv_d, sigma=1.5), K, dist)
        assert np.linalg.norm(_centroid(und) - uv_p) < 0.5, (p, uv_d, uv_p, _centroid(und))
    assert len(cache) == 1   # one calibration -> one map


def test_loader_frames_matrices_and_map_cache(tmp_path):
    info = mmengine.load(make_fake_data_root(tmp_path, num_samples=2,
                                             distortion=KINECT_DIST))
    load = LoadUAVMultiFrameImages(num_frames=4)
    for sample in info['data_list']:
        s = _absolute(sample, tmp_path)
        out = load(s)
        assert len(out['img']) == 4 and out['num_views'] == 4 and out['num_frames'] == 4
        assert out['img'][0].shape == (H, W, 3) and out['img'][0].dtype == np.uint8
        assert out['cam2img'].shape == out['lidar2cam'].shape == (4, 4, 4)
        assert np.allclose(out['lidar2img'], out['cam2img'] @ out['lidar2cam'])
        ts = out['img_timestamp']
        assert ts[0] == pytest.approx(s['images']['CAM_FRONT']['timestamp'])
        assert np.all(np.diff(ts) < 0)   # key first, then older frames
        raw = cv2.imread(s['images']['CAM_FRONT']['img_path'])
        assert np.array_equal(out['img'][0], load.map_cache.undistort(
            raw, s['images']['CAM_FRONT']['cam2img'], KINECT_DIST))
    assert len(load.map_cache) == 1
    plain = LoadUAVMultiFrameImages(num_frames=4, undistort=False, to_float32=True)(
        _absolute(info['data_list'][0], tmp_path))
    assert plain['img'][0].dtype == np.float32


def _absolute(sample, root):
    s = copy.deepcopy(sample)
    for cams in [s['images']] + s['img_sweeps']:
        for item in cams.values():
            item['img_path'] = os.path.join(str(root), item['img_path'])
    s['radar']['points_path'] = os.path.join(str(root), s['radar']['points_path'])
    return s


def test_missing_history_error_and_repeat(tmp_path):
    info = mmengine.load(make_fake_data_root(tmp_path, num_samples=1, num_history=2))
    s = _absolute(info['data_list'][0], tmp_path)
    with pytest.raises(RecordingError) as e:
        LoadUAVMultiFrameImages(num_frames=4)(copy.deepcopy(s))
    assert s['token'] in str(e.value) and 'img_sweeps' in str(e.value)
    assert e.value.field == 'img_sweeps' and e.value.sample == s['token']
    out = LoadUAVMultiFrameImages(num_frames=4, pad_missing='repeat')(copy.deepcopy(s))
    assert len(out['img']) == 4
    assert out['filename'][3] == out['filename'][2]
    assert out['img_timestamp'][3] == out['img_timestamp'][2]


def test_missing_image_names_file_sample_field(tmp_path):
    info = mmengine.load(make_fake_data_root(tmp_path, num_samples=1))
    s = _absolute(info['data_list'][0], tmp_path)
    gone = s['img_sweeps'][1]['CAM_FRONT']['img_path']
    os.remove(gone)
    with pytest.raises(RecordingError) as e:
        LoadUAVMultiFrameImages(num_frames=4)(s)
    msg = str(e.value)
    assert gone in msg and s['token'] in msg and 'img_sweeps[1].CAM_FRONT.img_path' in msg


@pytest.mark.parametrize('use_dim', [5, 6])
def test_radar_points_dims(tmp_path, use_dim):
    info = mmengine.load(make_fake_data_root(tmp_path, num_samples=1, points_per_sweep=5))
    s = _absolute(info['data_list'][0], tmp_path)
    raw = np.fromfile(s['radar']['points_path'], '<f4').reshape(-1, 6)
    out = LoadUAVRadarPoints(use_dim=use_dim)(s)
    pts = out['points']
    assert type(pts).__name__ == 'LiDARPoints'
    assert pts.tensor.shape == (20, use_dim)
    assert np.array_equal(pts.tensor.numpy(), raw[:, :use_dim])
    assert pts.attribute_dims['rcs'] == 3 and pts.attribute_dims['v_r'] == 4
    assert ('dt' in pts.attribute_dims) == (use_dim == 6)
    assert out['radar_fields'][:5] == ('x', 'y', 'z', 'rcs', 'v_r')
    assert np.allclose(out['radar_origin'], np.asarray(s['radar']['radar2lidar'])[:3, 3])


def test_zero_radar_points(tmp_path):
    info = mmengine.load(make_fake_data_root(tmp_path, num_samples=1))
    s = _absolute(info['data_list'][0], tmp_path)
    open(s['radar']['points_path'], 'wb').close()
    out = LoadUAVRadarPoints(use_dim=5)(s)
    assert out['points'].tensor.shape == (0, 5)


@pytest.mark.parametrize('damage', ['truncated', 'nan', 'missing'])
def test_bad_radar_file_names_file_sample_field(tmp_path, damage):
    info = mmengine.load(make_fake_data_root(tmp_path, num_samples=1))
    s = _absolute(info['data_list'][0], tmp_path)
    path = s['radar']['points_path']
    raw = np.fromfile(path, '<f4')
    if damage == 'truncated':
        raw[:-2].tofile(path)
    elif damage == 'nan':
        raw[6 + 3] = np.nan   # row 1, channel 3 (rcs)
        raw.tofile(path)
    else:
        os.remove(path)
    with pytest.raises(RecordingError) as e:
        LoadUAVRadarPoints(use_dim=5)(s)
    msg = str(e.value)
    assert path in msg and s['token'] in msg and 'radar.points_path' in msg
    if damage == 'nan':
        assert 'rcs' in msg and 'row 1' in msg


@pytest.mark.parametrize('flip', [False, True])
def test_deferred_undistortion_fused_into_aug(flip):
    """Loader(undistort='deferred') + aug == undistort + aug: a point seen through the
    distorted lens lands where the updated lidar2img projects it."""
    w, h = 960, 540
    K = scaled_intrinsics(w, h)
    dist = np.asarray(KINECT_DIST)
    P = _lidar2img(K)
    k4 = np.eye(4)
    k4[:3, :3] = K
    imgs = []
    for p in POINTS:
        pc = (P @ np.append(p, 1.0))[:3]    # camera-frame point scaled by K: undo K
        uv_d, _ = cv2.projectPoints((np.linalg.inv(K) @ pc)[None], np.zeros(3), np.zeros(3),
                                    K, dist)
        imgs.append(_blob(h, w, uv_d.reshape(2), sigma=3.0))
    base = dict(img=imgs, cam2img=np.stack([k4] * 4), lidar2img=np.stack([P] * 4))
    aug = UAVImageAug3D(final_size=(320, 832), resize_ratio_range=(0.95, 1.2),
                        crop_x_range=(0.0, 1.0), crop_y_range=(0.0, 1.0),
                        flip_prob=1.0 if flip else 0.0)
    np.random.seed(5)
    fused = aug(dict(copy.deepcopy(base), img_undistort_params=[(K, dist)] * 4))
    np.random.seed(5)
    cache = UndistortMapCache()
    eager = aug(dict(copy.deepcopy(base), img=[cache.undistort(im, K, dist) for im in imgs]))
    assert fused['img_undistort_params'] is None
    assert np.array_equal(fused['lidar2img'], eager['lidar2img'])
    for k, p in enumerate(POINTS):
        uv, _ = project(fused['lidar2img'][k], np.asarray([p]))
        assert np.linalg.norm(_centroid(fused['img'][k]) - uv[0]) < 0.5, k
        diff = np.abs(fused['img'][k].astype(int) - eager['img'][k].astype(int))
        assert diff.max() <= 40 and diff.mean() < 0.5


def test_radar_channel_count_must_match_the_info(tmp_path):
    info = mmengine.load(make_fake_data_root(tmp_path, num_samples=1, points_per_sweep=6))
    s = _absolute(info['data_list'][0], tmp_path)
    s['radar']['num_pts_feats'] = 4       # 24 rows x 6 = 36 rows x 4: reshapes silently
    with pytest.raises(RecordingError) as e:
        LoadUAVRadarPoints(use_dim=5)(s)
    assert e.value.field == 'radar.num_pts_feats' and e.value.sample == s['token']


def test_truncated_jpeg_and_missing_info_field_name_the_sample(tmp_path):
    """cv2 decodes a truncated JPEG with a warning only; the loader refuses it, and a
    missing info field is named with the sample, not a bare KeyError."""
    info_path = make_fake_data_root(tmp_path, num_samples=1)
    info = mmengine.load(info_path)['data_list'][0]
    for cams in [info['images']] + info['img_sweeps']:
        for item in cams.values():
            item['img_path'] = str(tmp_path / item['img_path'])
    t = LoadUAVMultiFrameImages(num_frames=4, undistort=False)
    path = info['img_sweeps'][1]['CAM_FRONT']['img_path']
    data = open(path, 'rb').read()
    open(path, 'wb').write(data[:len(data) * 2 // 3])
    with pytest.raises(RecordingError, match='truncated') as e:
        t(copy.deepcopy(info))
    assert e.value.field == 'img_sweeps[1].CAM_FRONT.img_path'
    assert e.value.sample == info['token']
    open(path, 'wb').write(data)
    t(copy.deepcopy(info))   # intact again: loads
    del info['img_sweeps'][0]['CAM_FRONT']['cam2img']
    with pytest.raises(RecordingError) as e:
        t(copy.deepcopy(info))
    assert e.value.field == 'img_sweeps[0].CAM_FRONT.cam2img'
    assert e.value.sample == info['token']
