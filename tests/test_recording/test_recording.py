import json

import numpy as np
import pytest

from srcf_uav.recording import (Calibration, CameraCalib, Recording, RecordingError, RecordingMeta,
                                RecordingWriter, check_jpeg, read_jpeg, read_radar_file)


def _meta(**kw):
    d = dict(scene='playground', lighting='sunny', drone_model='mavic3e', camera_pitch_deg=0.0,
             camera_fps=10.0, radar_hz=20.0, log_hz=5.0, clock_offset_s=0.25)
    d.update(kw)
    return RecordingMeta(**d)


def _calib():
    cam = CameraCalib(64, 48, 50.0, 51.0, 31.5, 23.5, 'rational_polynomial', [0.1] + [0.0] * 7)
    c2p = np.array([[1, 0, 0, 0.1], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1]], float)
    return Calibration(cam, c2p, np.eye(4), 48.1, 11.5, 520.0)


def _write(tmp_path):
    w = RecordingWriter(tmp_path / 'rec0', _meta(), _calib())
    rgb = np.zeros((48, 64, 3), np.uint8)
    rgb[10:20, 30:40] = (255, 0, 0)
    w.write_image(2_000_000_000, rgb)
    w.write_image(1_000_000_000, rgb)
    pts = np.arange(12, dtype=np.float32).reshape(2, 6)
    w.write_radar(1_500_000_000, pts)
    w.write_radar(1_550_000_000, np.zeros((0, 6), np.float32))
    return tmp_path / 'rec0', rgb, pts


def test_round_trip(tmp_path):
    root, rgb, pts = _write(tmp_path)
    rec = Recording(root)
    assert rec.meta == _meta()
    assert rec.calib.camera == _calib().camera
    np.testing.assert_array_equal(rec.calib.cam2platform, _calib().cam2platform)
    np.testing.assert_array_equal(rec.camera_stamps(), [1_000_000_000, 2_000_000_000])
    np.testing.assert_array_equal(rec.read_radar(1_500_000_000), pts)
    assert rec.read_radar(1_550_000_000).shape == (0, 6)
    img = rec.read_image(1_000_000_000)
    assert img.shape == (48, 64, 3)
    # JPEG is lossy: the red patch is still red
    assert img[15, 35, 0] > 200 and img[15, 35, 1] < 60


def test_scaled_intrinsics_keep_pixel_centres():
    cam = _calib().camera
    half = cam.scaled(32, 24)
    # the image centre maps to the image centre at any resolution
    assert half.cx == pytest.approx((31.5 + 0.5) / 2 - 0.5)
    assert half.fx == pytest.approx(25.0)


@pytest.mark.parametrize('mutate,field', [
    (lambda d: d.pop('camera'), 'camera'),
    (lambda d: d['camera'].pop('fx'), 'camera.fx'),
    (lambda d: d['camera'].update(fy='x'), 'camera.fy'),
    (lambda d: d['camera'].update(distortion=[0.1, 0.2]), 'camera.distortion'),
    (lambda d: d.update(cam2platform=[[1, 0], [0, 1]]), 'cam2platform'),
    (lambda d: d.update(radar2platform=(np.eye(4) * 2).tolist()), 'radar2platform'),
    (lambda d: d['origin'].pop('lat'), 'origin.lat'),
])
def test_bad_calibration_names_file_and_field(tmp_path, mutate, field):
    root, _, _ = _write(tmp_path)
    d = json.loads((root / 'calib.json').read_text())
    mutate(d)
    (root / 'calib.json').write_text(json.dumps(d))
    with pytest.raises(RecordingError) as e:
        Recording(root)
    assert e.value.field == field
    assert 'calib.json' in str(e.value) and field in str(e.value)


def test_missing_and_malformed_json(tmp_path):
    root, _, _ = _write(tmp_path)
    (root / 'calib.json').write_text('{not json')
    with pytest.raises(RecordingError, match='calib.json.*malformed JSON'):
        Recording(root)
    (root / 'calib.json').unlink()
    with pytest.raises(RecordingError, match='calib.json.*missing'):
        Recording(root)


def test_bad_meta(tmp_path):
    root, _, _ = _write(tmp_path)
    d = json.loads((root / 'meta.json').read_text())
    d['lighting'] = 'rain'
    (root / 'meta.json').write_text(json.dumps(d))
    with pytest.raises(RecordingError, match='meta.json: field lighting'):
        Recording(root)


def test_radar_truncated_and_nan(tmp_path):
    p = tmp_path / '5.bin'
    p.write_bytes(np.zeros((3, 6), '<f4').tobytes()[:-4])
    with pytest.raises(RecordingError, match='truncated') as e:
        read_radar_file(p, sample='s1')
    assert e.value.sample == 's1' and str(p) in str(e.value)
    bad = np.zeros((3, 6), '<f4')
    bad[1, 4] = np.nan
    p.write_bytes(bad.tobytes())
    with pytest.raises(RecordingError) as e:
        read_radar_file(p, sample='s1')
    assert e.value.field == 'snr' and 'row 1' in str(e.value)


def test_corrupt_and_missing_jpeg(tmp_path):
    root, _, _ = _write(tmp_path)
    p = root / 'camera' / '1000000000.jpg'
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(RecordingError, match='corrupt JPEG'):
        check_jpeg(p, sample='s2')
    with pytest.raises(RecordingError, match='corrupt JPEG'):
        read_jpeg(p)
    with pytest.raises(RecordingError, match='image missing'):
        check_jpeg(root / 'camera' / '7.jpg')


def test_bad_file_name(tmp_path):
    root, _, _ = _write(tmp_path)
    (root / 'radar' / 'frame_01.bin').write_bytes(b'')
    with pytest.raises(RecordingError, match='file name'):
        Recording(root).radar_stamps()


@pytest.mark.parametrize('name,value', [('software', 'sim'), ('extra', [1, 2])])
def test_meta_objects_must_be_objects(tmp_path, name, value):
    root, _, _ = _write(tmp_path)
    d = json.loads((root / 'meta.json').read_text())
    d[name] = value
    (root / 'meta.json').write_text(json.dumps(d))
    with pytest.raises(RecordingError) as e:
        Recording(root)
    assert e.value.field == name and 'meta.json' in str(e.value)


def test_distortion_model_not_a_string(tmp_path):
    root, _, _ = _write(tmp_path)
    d = json.loads((root / 'calib.json').read_text())
    d['camera']['distortion_model'] = ['rational_polynomial']
    (root / 'calib.json').write_text(json.dumps(d))
    with pytest.raises(RecordingError) as e:
        Recording(root)
    assert e.value.field == 'camera.distortion_model'


def test_duplicate_stamp_file_names(tmp_path):
    root, _, _ = _write(tmp_path)
    original = (root / 'camera' / '1000000000.jpg').read_bytes()
    (root / 'camera' / '01000000000.jpg').write_bytes(original)
    with pytest.raises(RecordingError, match='duplicate stamp 1000000000') as e:
        Recording(root).camera_stamps()
    assert e.value.field == 'file name'


def test_jpeg_size_against_calibration(tmp_path):
    root, _, _ = _write(tmp_path)
    p = root / 'camera' / '1000000000.jpg'
    check_jpeg(p, size=(64, 48))
    with pytest.raises(RecordingError, match='image is 64x48.*32x24') as e:
        check_jpeg(p, sample='s3', size=(32, 24))
    assert e.value.sample == 's3' and e.value.path == str(p)
