"""UAVStreamInferencer: frames pushed one at a time give the detections of
``SRCFUAV.predict`` on the test pipeline's 4-frame sample (real loader on PNG files with
lens distortion, ``UAVImageAug3D`` in test mode, ``data_preprocessor``), each frame goes
through the image encoder once, the cache resets on a gap / new recording and fills
missing history as ``LoadUAVMultiFrameImages(pad_missing='repeat')``, bad input is named.
"""
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from mmdet3d.structures import LiDARInstance3DBoxes
from mmengine.dataset import pseudo_collate
from mmengine.registry import init_default_scope

from srcf_uav.apis import StreamInputError, UAVStreamInferencer

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test_models'))
from _detector_factory import PLATFORM2CAM_ROT, build_model, small_model_cfg  # noqa: E402

SRC_HW = (108, 240)          # raw frames: width 240 -> 160 (ratio 2/3), 72 rows -> crop 64
AUG = dict(type='UAVImageAug3D', final_size=(64, 160), test_resize_ratio=1.0,
           keep_ratio=True, test_crop_x=0.5, test_crop_y=0.5, test_mode=True)
DIST = [-0.08, 0.02, 0.001, -0.001, 0.0]
DT, T0, MAX_GAP = 0.1, 1.7e9, 0.15
ORIGIN = np.array([0.06, 0.0, -0.04])
NUM_FRAMES = 8
META_KEYS = ('lidar2img', 'img_timestamp', 'img_shape', 'pad_shape', 'num_views',
             'num_frames', 'num_cams', 'box_type_3d')


def _calib():
    h, w = SRC_HW
    K = np.array([[0.5 * w, 0, 0.5 * w], [0, 0.5 * w, 0.5 * h], [0, 0, 1.]])
    l2c = np.eye(4)
    l2c[:3, :3] = PLATFORM2CAM_ROT
    k4 = np.eye(4)
    k4[:3, :3] = K
    return K, l2c, k4 @ l2c


K, L2C, L2I = _calib()


@pytest.fixture(scope='module')
def frames(tmp_path_factory):
    """NUM_FRAMES PNG files: noise + a bright square moving right (a drone)."""
    rng = np.random.default_rng(0)
    root = tmp_path_factory.mktemp('frames')
    paths = []
    for i in range(NUM_FRAMES):
        img = rng.integers(0, 80, size=(*SRC_HW, 3), dtype=np.uint8)
        u, v = 90 + 6 * i, 50
        img[v - 6:v + 6, u - 6:u + 6] = 250
        paths.append(str(root / f'{i}.png'))
        cv2.imwrite(paths[-1], img)
    return paths


@pytest.fixture(scope='module')
def model():
    # every query scored (no threshold, no NMS): a permutation would show
    cfg = small_model_cfg(test_cfg=dict(max_num=40, score_threshold=0.0))
    return build_model(cfg).eval()


@pytest.fixture(scope='module')
def radar():
    rng = np.random.default_rng(1)
    pts = np.c_[rng.normal([1.0, 15.0, 2.0], 0.3, size=(12, 3)),
                rng.uniform(-10, 0, 12), rng.uniform(0.6, 3.0, 12), np.zeros(12)]
    return pts.astype(np.float32)                  # (N, 6): x, y, z, rcs, v_r, dt


def _stamps(gap_after=None):
    s = T0 + DT * np.arange(NUM_FRAMES)
    if gap_after is not None:
        s[gap_after + 1:] += 1.0
    return s


def reference(model, paths, radar, idx, stamps, undistort='deferred'):
    """``model.predict`` on the test pipeline's sample: key frame ``idx[0]``, history
    ``idx[1:]`` (fewer than 3 -> the loader's pad_missing='repeat')."""
    from mmcv.transforms import Compose
    from mmdet3d.registry import TRANSFORMS
    init_default_scope('mmdet3d')
    pipe = Compose([TRANSFORMS.build(t) for t in (
        dict(type='LoadUAVMultiFrameImages', num_frames=4, undistort=undistort,
             pad_missing='repeat'), AUG,
        dict(type='Pack3DDetInputs', keys=['img'], meta_keys=META_KEYS))])

    def item(i):
        return {'CAM_FRONT': dict(img_path=paths[i], cam2img=K, lidar2cam=L2C,
                                  timestamp=float(stamps[i]), distortion=DIST)}
    packed = pipe(dict(token='t', images=item(idx[0]), img_sweeps=[item(i) for i in idx[1:]],
                       box_type_3d=LiDARInstance3DBoxes))
    packed['data_samples'].set_metainfo(dict(radar_origin=ORIGIN.astype(np.float32)))
    data = model.data_preprocessor(pseudo_collate([packed]), False)
    data['inputs']['points'] = [torch.from_numpy(radar[:, :5])]
    with torch.no_grad():
        return model.predict(data['inputs'], data['data_samples'])[0]


def make_inferencer(model, **kw):
    kw = dict(dict(img_aug=AUG, max_gap_s=MAX_GAP, num_frames=4, radar_use_dim=5,
                   radar_origin=ORIGIN), **kw)
    return UAVStreamInferencer(model, **kw)


def push(inf, paths, radar, i, stamps, is_key, recording='A'):
    return inf.push(cv2.imread(paths[i]), stamps[i], L2I, recording=recording,
                    radar_points=radar if is_key else None, is_key=is_key, cam2img=K,
                    distortion=DIST)


def assert_same(stream, ref, atol=1e-4):
    a, b = stream.pred_instances_3d, ref.pred_instances_3d
    assert len(b.scores_3d) == 40
    torch.testing.assert_close(a.scores_3d, b.scores_3d, atol=atol, rtol=0)
    # box values up to ~40 (m, rad, m/s): one frame's and four frames' convolutions take
    # different BLAS / oneDNN paths, so fp32 rounding differs by a relative ~5e-5 (seen on
    # a CPU without AMX: 1.5e-4 on a yaw of 3.1 rad)
    torch.testing.assert_close(a.bboxes_3d.tensor, b.bboxes_3d.tensor, atol=atol, rtol=1e-4)
    assert torch.equal(a.labels_3d, b.labels_3d)
    assert a.bboxes_3d.box_dim == 9
    np.testing.assert_allclose(stream.metainfo['lidar2img'], ref.metainfo['lidar2img'],
                               rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(stream.metainfo['img_timestamp'],
                                  ref.metainfo['img_timestamp'])


@pytest.mark.parametrize('undistort', ['deferred', True])
def test_key_frames_equal_full_predict(model, frames, radar, undistort):
    inf = make_inferencer(model, undistort=undistort)
    s = _stamps()
    outs = [push(inf, frames, radar, i, s, is_key=i >= 3) for i in range(5)]
    assert outs[:3] == [None] * 3
    assert inf.cached_stamps == list(s[2:5])              # the last 3 frames
    for key in (3, 4):
        ref = reference(model, frames, radar, [key, key - 1, key - 2, key - 3], s, undistort)
        assert_same(outs[key], ref)


def test_history_stride_picks_every_second_frame(model, frames, radar):
    inf = make_inferencer(model, history_stride=2)
    s = _stamps()
    for i in range(6):
        push(inf, frames, radar, i, s, is_key=False)
    assert inf.history() == [s[4], s[2], s[0]]         # 2, 4, 6 frames before the key
    out = push(inf, frames, radar, 6, s, is_key=True)
    assert len(inf.cached_stamps) == 6
    assert_same(out, reference(model, frames, radar, [6, 4, 2, 0], s))


def test_each_frame_encoded_once(model, frames, radar, monkeypatch):
    inf = make_inferencer(model)
    calls, views = [], []
    enc, head_predict = model._encode_images, model.pts_bbox_head.predict
    monkeypatch.setattr(model, '_encode_images', lambda x: calls.append(x.shape) or enc(x))
    monkeypatch.setattr(model.pts_bbox_head, 'predict',
                        lambda f, r, m: views.append(f[0].shape[:2]) or head_predict(f, r, m))
    s = _stamps()
    outs = [push(inf, frames, radar, i, s, is_key=i % 3 == 2) for i in range(NUM_FRAMES)]
    assert len(calls) == NUM_FRAMES and all(c == (1, 3, 64, 160) for c in calls)
    assert views == [(1, 4), (1, 4)]                     # keys 2 and 5, 4 views each
    assert [o is not None for o in outs] == [i % 3 == 2 for i in range(NUM_FRAMES)]


def test_reset_on_gap_and_new_recording_fills_as_the_loader(model, frames, radar):
    inf = make_inferencer(model)
    s = _stamps(gap_after=2)                             # frame 3 comes 1.1 s after 2
    for i in range(3):
        push(inf, frames, radar, i, s, is_key=False)
    assert len(inf.cached_stamps) == 3
    out3 = push(inf, frames, radar, 3, s, is_key=True)   # after the gap: no history
    assert inf.cached_stamps == [s[3]]
    assert_same(out3, reference(model, frames, radar, [3], s))         # key x 4
    np.testing.assert_array_equal(out3.metainfo['img_timestamp'], [s[3]] * 4)
    out4 = push(inf, frames, radar, 4, s, is_key=True)   # one history frame, repeated
    assert_same(out4, reference(model, frames, radar, [4, 3], s))
    np.testing.assert_array_equal(out4.metainfo['img_timestamp'], [s[4]] + [s[3]] * 3)
    # a new recording (stamps continue): cache emptied
    push(inf, frames, radar, 5, s, is_key=False, recording='B')
    assert inf.cached_stamps == [s[5]]
    # an earlier stamp is fine in another recording
    inf.push(cv2.imread(frames[0]), s[0], L2I, recording='C', cam2img=K, distortion=DIST)
    assert inf.cached_stamps == [s[0]]


def test_pad_missing_none_waits_for_full_history(model, frames, radar):
    inf = make_inferencer(model, pad_missing=None)
    s = _stamps()
    outs = [push(inf, frames, radar, i, s, is_key=True) for i in range(4)]
    assert outs[:3] == [None] * 3 and outs[3] is not None


def test_bad_input_names_the_field(model, frames, radar):
    inf = make_inferencer(model)
    s = _stamps()
    img = cv2.imread(frames[0])
    push(inf, frames, radar, 0, s, is_key=False)
    before = inf.cached_stamps
    cases = [
        (dict(image=img[..., 0]), 'image'),                       # (H, W)
        (dict(image=img[..., :2]), 'image'),                      # 2 channels
        (dict(image=img.astype(np.int16)), 'image'),
        (dict(lidar2img=None), 'lidar2img'),
        (dict(lidar2img=L2I[:3]), 'lidar2img'),
        (dict(cam2img=None), 'cam2img'),                          # distortion without K
        (dict(radar_points=radar[:, :3], is_key=True), 'radar_points'),
        (dict(radar_points=np.full((2, 6), np.nan, np.float32), is_key=True),
         'radar_points'),
        (dict(stamp_s=s[0]), 'stamp_s'),                          # not after the last
        (dict(stamp_s='soon'), 'stamp_s'),
    ]
    for bad, field in cases:
        kw = dict(image=img, stamp_s=s[1], lidar2img=L2I, recording='A', cam2img=K,
                  distortion=DIST)
        kw.update(bad)
        with pytest.raises(StreamInputError, match=f'^{field}: ') as e:
            inf.push(**kw)
        assert e.value.field == field
        assert inf.cached_stamps == before                    # state unchanged


def test_from_config_reads_the_test_pipeline(model):
    from _detector_factory import CPU_CONFIG
    from mmengine.config import Config
    cfg = Config.fromfile(CPU_CONFIG)
    aug = next(t for t in cfg.test_dataloader.dataset.pipeline if t.type == 'UAVImageAug3D')
    inf = UAVStreamInferencer.from_config(cfg, model=model, max_gap_s=0.05)
    assert inf.num_frames == 4 and inf.undistort == 'deferred' and inf.max_gap_s == 0.05
    assert inf.img_aug.final_size == tuple(aug.final_size) and inf.img_aug.test_mode
    assert inf.radar_use_dim == [0, 1, 2, 3, 4]
    with pytest.raises(ValueError, match='test-mode UAVImageAug3D'):
        UAVStreamInferencer(model, img_aug=object(), max_gap_s=0.1)
