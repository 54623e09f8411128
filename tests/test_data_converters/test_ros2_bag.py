"""ROS 2 bag import/export: recording -> bag (sqlite3 / mcap) -> recording is lossless for
what a bag carries, the converter gives the same info files, and bad bags fail naming the
bag, the message and the field."""
import json
import shutil
from pathlib import Path

import mmengine
import numpy as np
import pytest
from mmengine import Config

from srcf_uav.recording import Recording, RecordingError, list_recordings, read_jpeg
from srcf_uav_converters import converter_config
from srcf_uav_converters import import_bag as import_cli
from srcf_uav_converters import (key_frames, ros2_export, ros2_import, ros2_messages, simulate,
                                 uav_converter)
from srcf_uav_converters.dji_log_reader import read_flight_log

ROOT = Path(__file__).resolve().parents[2]
SIM_CONFIG = ROOT / 'configs/simulator/uav_sim_small.py'
CFG = ros2_import.load_config(options=dict(show_progress=False)).to_dict()


@pytest.fixture(scope='module')
def sim(tmp_path_factory):
    """One tiny simulated recording (4 s, 96x54 at 10 fps, 20 Hz radar) under
    ``<tmp>/orig/recordings/<name>``."""
    tmp = tmp_path_factory.mktemp('ros2')
    cfg = Config.fromfile(str(SIM_CONFIG)).to_dict()
    cfg.update(duration_s=4.0, image_size=(96, 54), camera_fps=10.0)
    res = simulate.simulate_recording(cfg, tmp / 'orig' / 'recordings', seed=0, index=0)
    return Recording(tmp / 'orig' / 'recordings' / res['name'])


def _import(bag, out, rec: Recording, cfg=None, **kw):
    return ros2_import.import_bag(bag, out, cfg or CFG, calib=rec.root / 'calib.json',
                                  meta=rec.root / 'meta.json',
                                  flight_log=rec.flight_log_path, verbose=False, **kw)


def _check_counts(summary):
    """Every message of every topic is written, used or skipped under a reason."""
    for name, t in summary['topics'].items():
        assert t['messages'] == t['written'] + t['used'] + sum(t['skipped'].values()), name


def _bag_images(bag):
    """{header stamp: (H, W, 3) RGB} of the raw Image topic of ``bag``."""
    from rosbags.highlevel import AnyReader
    out = {}
    with AnyReader([Path(bag)], default_typestore=ros2_messages._typestore(CFG)) as r:
        conns = [c for c in r.connections if c.topic == CFG['topics']['image']]
        for c, _, raw in r.messages(connections=conns):
            msg = r.deserialize(raw, c.msgtype)
            out[ros2_messages.header_stamp_ns(msg)] = ros2_messages.image_to_rgb(msg, CFG)
    return out


@pytest.mark.parametrize('storage,compressed,encoding', [
    ('sqlite3', True, None), ('mcap', True, None), ('sqlite3', False, 'bgra8'),
    ('mcap', False, 'bgr8')])
def test_round_trip(sim, tmp_path, storage, compressed, encoding):
    bag = tmp_path / 'bag'
    counts = ros2_export.write_bag(sim.root, bag, CFG, storage=storage, compressed=compressed,
                                   image_encoding=encoding)
    n_cam, n_rad = len(sim.camera_stamps()), len(sim.radar_stamps())
    img_topic = CFG['topics']['compressed_image' if compressed else 'image']
    assert counts == {CFG['topics']['radar']: n_rad, img_topic: n_cam,
                      CFG['topics']['camera_info']: n_cam}
    assert list(bag.glob('*.mcap' if storage == 'mcap' else '*.db3'))

    summary = _import(bag, tmp_path / 'rec' / sim.name, sim)
    got = Recording(tmp_path / 'rec' / sim.name)
    # stamps
    assert np.array_equal(got.radar_stamps(), sim.radar_stamps())
    assert np.array_equal(got.camera_stamps(), sim.camera_stamps())
    assert summary['stamp_fallbacks'] == 0 and summary['skipped'] == 0
    assert summary['messages'] == n_rad + 2 * n_cam and summary['messages_per_s'] > 0
    assert summary['topics'][img_topic]['written'] == n_cam
    # camera_info: the first is written (calib.json), the others compared with it
    info = summary['topics'][CFG['topics']['camera_info']]
    assert (info['written'], info['used']) == (1, n_cam - 1)
    _check_counts(summary)
    assert summary['unused_topics'] == {}
    # radar: the columns a bag carries are exact (float32), noise takes the fill value
    n_pts = 0
    for s in sim.radar_stamps():
        a, b = sim.read_radar(s), got.read_radar(s)
        assert a.shape == b.shape
        assert np.array_equal(a[:, :5], b[:, :5])
        assert np.all(b[:, 5] == CFG['fill_values']['noise'])
        n_pts += len(a)
    assert n_pts > 0 and summary['radar']['points'] == n_pts
    # images: identical JPEG bytes; a raw Image carries the decoded pixels exactly
    if compressed:
        for s in sim.camera_stamps():
            assert got.camera_path(s).read_bytes() == sim.camera_path(s).read_bytes()
    else:
        pixels = _bag_images(bag)
        assert sorted(pixels) == list(sim.camera_stamps())
        for s in sim.camera_stamps():
            ref = read_jpeg(sim.camera_path(s))
            assert np.array_equal(pixels[s], ref)
            # re-encoded at jpeg_quality: close, not identical
            diff = np.abs(got.read_image(s).astype(int) - ref.astype(int))
            assert diff.mean() < 3.0
    # calibration and meta
    a, b = sim.calib, got.calib
    assert np.array_equal(a.camera.K, b.camera.K)
    assert (a.camera.width, a.camera.height) == (b.camera.width, b.camera.height)
    assert a.camera.distortion_model == b.camera.distortion_model == 'rational_polynomial'
    assert a.camera.distortion == b.camera.distortion
    assert np.array_equal(a.cam2platform, b.cam2platform)
    assert np.array_equal(a.radar2platform, b.radar2platform)
    assert (a.origin_lat, a.origin_lon, a.origin_alt) == (b.origin_lat, b.origin_lon,
                                                          b.origin_alt)
    for name in ('scene', 'lighting', 'drone_model', 'camera_pitch_deg', 'camera_fps',
                 'radar_hz', 'log_hz', 'clock_offset_s'):
        assert getattr(got.meta, name) == getattr(sim.meta, name)
    assert got.meta.extra['import']['topics'][img_topic]['written'] == n_cam
    assert got.meta.software['importer'] == ros2_import.IMPORTER
    assert got.flight_log_path.read_bytes() == sim.flight_log_path.read_bytes()


def _infos(root, out):
    cfg = converter_config.load_config(options=dict(
        show_progress=False, split_ratios=dict(train=1.0, val=0.0, test=0.0)))
    summary = uav_converter.convert(root, out, 'uav', cfg, verbose=False)
    return summary, mmengine.load(str(out / 'uav_infos_train.pkl'))


@pytest.mark.parametrize('storage,compressed', [('sqlite3', True), ('mcap', False)])
def test_converter_same_infos(sim, tmp_path, storage, compressed):
    """The converter gives the same samples (tokens, boxes, stacked radar files) for the
    original and the round-tripped recording."""
    bag = tmp_path / 'bag'
    ros2_export.write_bag(sim.root, bag, CFG, storage=storage, compressed=compressed)
    shutil.copytree(sim.root, tmp_path / 'a' / 'recordings' / sim.name)
    _import(bag, tmp_path / 'b' / 'recordings' / sim.name, sim)
    sa, ia = _infos(tmp_path / 'a' / 'recordings', tmp_path / 'a')
    sb, ib = _infos(tmp_path / 'b' / 'recordings', tmp_path / 'b')
    assert sa['totals'] == sb['totals'] and sa['totals']['kept'] > 0
    assert len(ia['data_list']) == sa['totals']['kept']
    assert ia == ib          # tokens, boxes, 2D boxes, paths, radar sweeps, ...
    for d in ia['data_list']:
        path = d['radar']['points_path']
        assert (tmp_path / 'a' / path).read_bytes() == (tmp_path / 'b' / path).read_bytes()


def test_legacy_four_fields_and_axes(sim, tmp_path):
    """A PointCloud2 without velocity imports with v_r = fill value, counted; the ROS axes
    are rotated into the TI frame."""
    bag = tmp_path / 'bag'
    ros2_export.write_bag(sim.root, bag, CFG, radar_layout='legacy')
    summary = _import(bag, tmp_path / 'rec', sim)
    got = Recording(tmp_path / 'rec')
    n = len(sim.radar_stamps())
    assert summary['radar']['missing_columns'] == {'v_r': n}
    assert got.meta.extra['import']['radar']['missing_columns'] == {'v_r': n}
    for s in sim.radar_stamps():
        a, b = sim.read_radar(s), got.read_radar(s)
        assert np.array_equal(a[:, [0, 1, 2, 4]], b[:, [0, 1, 2, 4]])
        assert np.all(b[:, 3] == CFG['fill_values']['v_r'])


def _cloud(ts, fields, rows, point_step, bigendian=False, row_pad=0, height=1):
    """A hand-built PointCloud2: ``fields`` [(name, offset, numpy code)], ``rows`` (N, F)."""
    PF = ts.types['sensor_msgs/msg/PointField']
    codes = {v: k for k, v in ros2_messages.POINTFIELD_DTYPES.items()}
    end = '>' if bigendian else '<'
    dt = np.dtype({'names': [f[0] for f in fields],
                   'formats': [end + f[2] for f in fields],
                   'offsets': [f[1] for f in fields], 'itemsize': point_step})
    arr = np.zeros(len(rows), dt)
    for j, f in enumerate(fields):
        arr[f[0]] = np.asarray(rows)[:, j]
    width = len(rows) // height
    rows_b = arr.tobytes()
    data = b''.join(rows_b[r * width * point_step:(r + 1) * width * point_step] + b'\0' * row_pad
                    for r in range(height))
    Header = ts.types['std_msgs/msg/Header']
    return ts.types[ros2_messages.POINTCLOUD2](
        header=Header(stamp=ros2_messages._stamp_msg(ts, 1), frame_id='r'), height=height,
        width=width, fields=[PF(name=f[0], offset=f[1], datatype=codes[f[2]], count=1)
                             for f in fields],
        is_bigendian=bigendian, point_step=point_step, row_step=width * point_step + row_pad,
        data=np.frombuffer(data, np.uint8), is_dense=True)


def test_pointcloud_fields_by_name_any_layout():
    """Fields are found by name, whatever their order, type, padding and endianness."""
    ts = ros2_messages._typestore(CFG)
    rows = [[1.0, 2.0, 5.0, 3.0, -0.5], [4.0, -1.0, 7.0, 9.0, 1.5],
            [0.5, 0.25, 2.0, 1.0, 0.0], [8.0, 3.0, 6.0, 2.5, -2.0]]
    # intensity first as float64, then z, y, x, velocity; 8 bytes of padding per point
    fields = [('intensity', 0, 'f8'), ('z', 8, 'f4'), ('y', 12, 'f4'), ('x', 16, 'f4'),
              ('doppler', 24, 'f4')]
    rows_f = [[r[3], r[2], r[1], r[0], r[4]] for r in rows]
    rot = ros2_messages.axes_matrix(CFG)
    for big in (False, True):
        msg = _cloud(ts, fields, rows_f, 36, bigendian=big, row_pad=6, height=2)
        pts, missing, dropped = ros2_messages.radar_rows(msg, CFG, rot)
        assert missing == [] and dropped == 0
        r = np.asarray(rows)
        # ROS (x forward, y left, z up) -> TI (x right = -y_ros, y boresight = x_ros, z up)
        assert np.array_equal(pts[:, 0], -r[:, 1]) and np.array_equal(pts[:, 1], r[:, 0])
        assert np.array_equal(pts[:, 2], r[:, 2])
        assert np.array_equal(pts[:, 3], r[:, 4]) and np.array_equal(pts[:, 4], r[:, 3])
    # non-finite points are dropped and counted; the TI axes option leaves points alone
    bad = [[np.nan, 0.0, 1.0, 1.0, 0.0]] + rows_f[1:]
    cfg = dict(CFG, radar_axes='ti')
    pts, _, dropped = ros2_messages.radar_rows(_cloud(ts, fields, bad, 36), cfg,
                                               ros2_messages.axes_matrix(cfg))
    assert dropped == 1 and len(pts) == 3
    assert np.array_equal(pts[:, 0], np.asarray(rows)[1:, 0])


def _write_custom_bag(path, items, storage='sqlite3'):
    """Write ``items`` [(topic, msgtype, log_ns, msg)] to a new bag."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    ts = ros2_messages._typestore(CFG)
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        conns = {}
        for topic, msgtype, log_ns, msg in items:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            w.write(conns[topic], log_ns, ts.serialize_cdr(msg, msgtype))


def _messages(rec: Recording, n_cam=3, n_rad=3):
    """[(topic, msgtype, log_ns, msg)] of the first frames/sweeps of ``rec``."""
    ts = ros2_messages._typestore(CFG)
    t, w = CFG['topics'], CFG['writer']
    rot = ros2_messages.axes_matrix(CFG)
    Header = ts.types['std_msgs/msg/Header']
    items = []
    for s in rec.radar_stamps()[:n_rad]:
        items.append((t['radar'], ros2_messages.POINTCLOUD2, int(s), ros2_messages.make_pointcloud2(
            ts, rec.read_radar(s), int(s), w['radar_layouts']['ti_ros2'], rot, 'r')))
    for s in rec.camera_stamps()[:n_cam]:
        items.append((t['camera_info'], ros2_messages.CAMERA_INFO, int(s),
                      ros2_messages.make_camera_info(ts, rec.calib.camera, int(s), 'c', CFG)))
        img = ts.types[ros2_messages.COMPRESSED_IMAGE](
            header=Header(stamp=ros2_messages._stamp_msg(ts, int(s)), frame_id='c'),
            format='rgb8; jpeg compressed bgr8',
            data=np.frombuffer(rec.camera_path(s).read_bytes(), np.uint8))
        items.append((t['compressed_image'], ros2_messages.COMPRESSED_IMAGE, int(s), img))
    return sorted(items, key=lambda x: x[2])


def test_epoch_stamps_fall_back_to_log_time(sim, tmp_path):
    """A header stamp of 0 (older drivers) uses the bag's log time, and is counted."""
    bag = tmp_path / 'bag'
    first_r, first_c = int(sim.radar_stamps()[0]), int(sim.camera_stamps()[0])
    broken = {('radar', first_r), ('image', first_c), ('radar', int(sim.radar_stamps()[5]))}
    ros2_export.write_bag(sim.root, bag, CFG, storage='mcap',
                          header_stamp_fn=lambda kind, ns: 0 if (kind, ns) in broken else ns)
    summary = _import(bag, tmp_path / 'rec', sim)
    got = Recording(tmp_path / 'rec')
    assert np.array_equal(got.radar_stamps(), sim.radar_stamps())
    assert np.array_equal(got.camera_stamps(), sim.camera_stamps())
    assert summary['stamp_fallbacks'] == 3
    assert summary['topics'][CFG['topics']['radar']]['stamp_fallbacks'] == 2
    assert summary['topics'][CFG['topics']['compressed_image']]['stamp_fallbacks'] == 1
    assert got.meta.extra['import']['stamp_fallbacks'] == 3


def test_bad_messages_are_skipped_and_counted(sim, tmp_path):
    """A truncated JPEG, a duplicate stamp and an unknown encoding are skipped, each under
    its reason with an example naming the bag and the message; the rest imports."""
    ts = ros2_messages._typestore(CFG)
    items = _messages(sim, n_cam=4)
    t = CFG['topics']
    imgs = [i for i, it in enumerate(items) if it[0] == t['compressed_image']]
    truncated = items[imgs[1]][3]
    truncated.data = truncated.data[:len(truncated.data) // 2]
    dup = items[imgs[2]]
    Header = ts.types['std_msgs/msg/Header']
    late = max(it[2] for it in items) + 10
    items.append((t['compressed_image'], ros2_messages.COMPRESSED_IMAGE, dup[2] + 1,
                  ts.types[ros2_messages.COMPRESSED_IMAGE](
                      header=Header(stamp=ros2_messages._stamp_msg(ts, dup[2]), frame_id='c'),
                      format='jpeg', data=dup[3].data)))
    items.append((t['compressed_image'], ros2_messages.COMPRESSED_IMAGE, late,
                  ts.types[ros2_messages.COMPRESSED_IMAGE](
                      header=Header(stamp=ros2_messages._stamp_msg(ts, late), frame_id='c'),
                      format='png', data=dup[3].data)))
    bag = tmp_path / 'bag'
    _write_custom_bag(bag, sorted(items, key=lambda x: x[2]))
    summary = _import(bag, tmp_path / 'rec', sim)
    topic = summary['topics'][t['compressed_image']]
    assert topic['messages'] == 6 and topic['written'] == 3
    assert topic['skipped'] == {'bad_jpeg': 1, 'duplicate_stamp': 1, 'unsupported_format': 1}
    assert summary['skipped'] == 3
    ex = summary['examples']['bad_jpeg'][0]
    assert str(bag) in ex and f'{t["compressed_image"]} #1' in ex and 'FF D9' in ex
    assert 'CompressedImage.format' in summary['examples']['unsupported_format'][0]
    got = Recording(tmp_path / 'rec')
    assert len(got.camera_stamps()) == 3 and len(got.radar_stamps()) == 3
    assert 'bad_jpeg 1' in ros2_import.format_summary(summary)


@pytest.mark.parametrize('missing', ['radar', 'camera_info'])
def test_missing_topic(sim, tmp_path, missing):
    """A bag without the radar or the camera_info topic fails naming the bag and the topic;
    nothing is left behind."""
    bag = tmp_path / 'bag'
    ros2_export.write_bag(sim.root, bag, CFG,
                          include=[k for k in ('radar', 'image', 'camera_info') if k != missing])
    with pytest.raises(RecordingError) as e:
        _import(bag, tmp_path / 'rec', sim)
    assert e.value.path == str(bag) and e.value.field == f'topics.{missing}'
    assert CFG['topics'][missing] in e.value.message
    assert not (tmp_path / 'rec').exists()


def test_pointcloud_without_xyz(sim, tmp_path):
    bag = tmp_path / 'bag'
    ros2_export.write_bag(sim.root, bag, CFG, radar_layout=['y', 'z', 'intensity', 'velocity'])
    with pytest.raises(RecordingError) as e:
        _import(bag, tmp_path / 'rec', sim)
    assert e.value.path == str(bag) and e.value.field == 'PointCloud2.fields[x]'
    assert e.value.sample.startswith(f'{CFG["topics"]["radar"]} #0')
    assert "'y', 'z', 'intensity', 'velocity'" in e.value.message
    assert not (tmp_path / 'rec').exists()


def test_camera_from_calib_if_missing(sim, tmp_path):
    """Without camera_info the calib JSON's camera block may stand in when the config
    allows it."""
    bag = tmp_path / 'bag'
    ros2_export.write_bag(sim.root, bag, CFG, include=('radar', 'image'))
    cfg = dict(CFG, camera_from_calib_if_missing=True)
    _import(bag, tmp_path / 'rec', sim, cfg=cfg)
    assert Recording(tmp_path / 'rec').calib.camera == sim.calib.camera


def test_bad_camera_info_and_meta(sim, tmp_path):
    items = _messages(sim)
    for it in items:
        if it[0] == CFG['topics']['camera_info']:
            it[3].d = np.zeros(5)        # rational_polynomial needs 8
    bag = tmp_path / 'bag'
    _write_custom_bag(bag, items, storage='mcap')
    with pytest.raises(RecordingError) as e:
        _import(bag, tmp_path / 'rec', sim)
    assert e.value.field == 'CameraInfo.d' and '8 coefficients, got 5' in e.value.message
    assert e.value.sample.startswith(f'{CFG["topics"]["camera_info"]} #0')
    # plumb_bob with 5 coefficients is fine
    for it in items:
        if it[0] == CFG['topics']['camera_info']:
            it[3].distortion_model = 'plumb_bob'
    bag2 = tmp_path / 'bag2'
    _write_custom_bag(bag2, items)
    _import(bag2, tmp_path / 'rec', sim)
    cam = Recording(tmp_path / 'rec').calib.camera
    assert cam.distortion_model == 'plumb_bob' and cam.distortion == [0.0] * 5
    # the user's meta must say what the bag cannot: scene, lighting, drone, pitch
    meta = json.loads((sim.root / 'meta.json').read_text())
    del meta['lighting']
    (tmp_path / 'meta.json').write_text(json.dumps(meta))
    with pytest.raises(RecordingError) as e:
        ros2_import.import_bag(bag2, tmp_path / 'rec2', CFG, calib=sim.root / 'calib.json',
                               meta=tmp_path / 'meta.json', flight_log=sim.flight_log_path,
                               verbose=False)
    assert e.value.path == str(tmp_path / 'meta.json') and e.value.field == 'lighting'


def test_jpeg_checks(sim):
    jpg = sim.camera_path(sim.camera_stamps()[0]).read_bytes()
    data, size, trimmed = ros2_messages.check_jpeg_bytes(jpg + b'\0' * 64, CFG)
    assert data == jpg and size == (96, 54) and trimmed == 64
    for bad, text in ((jpg + b'junk', 'end marker'), (b'\0' + jpg, 'start marker'),
                      (jpg[:2] + b'\0' * 100 + jpg[-2:], 'corrupt')):
        with pytest.raises(ros2_messages._Skip, match=text) as e:
            ros2_messages.check_jpeg_bytes(bad, CFG)
        assert e.value.reason == 'bad_jpeg'


def test_cli(sim, tmp_path):
    """The CLI with a custom radar topic (--cfg-options), an existing output refused."""
    cfg = dict(CFG, topics=dict(CFG['topics'], radar='/radar/points'))
    bag = tmp_path / 'bag'
    ros2_export.write_bag(sim.root, bag, cfg, storage='mcap')
    out = tmp_path / 'recs' / sim.name
    args = [str(bag), '--out-dir', str(out), '--calib', str(sim.root / 'calib.json'),
            '--meta', str(sim.root / 'meta.json'), '--flight-log', str(sim.flight_log_path),
            '--cfg-options', 'topics.radar=/radar/points', 'show_progress=False',
            '--summary-json', str(tmp_path / 'summary.json')]
    summary = import_cli.main(args)
    assert summary['topics']['/radar/points']['written'] == len(sim.radar_stamps())
    assert mmengine.load(str(tmp_path / 'summary.json'))['messages'] == summary['messages']
    assert list_recordings(tmp_path / 'recs') == [out]
    with pytest.raises(SystemExit, match='not empty'):
        import_cli.main(args)
    import_cli.main(args + ['--overwrite'])
    with pytest.raises(SystemExit, match='topics.radar'):
        import_cli.main(args[:-4] + ['show_progress=False', '--overwrite'])


def test_other_topics_are_counted_as_unused(sim, tmp_path):
    """Topics the config does not import (std_msgs/String, sensor_msgs/Imu, the
    non-preferred raw image topic) are counted per topic under unused_topic; a vector
    PointField (count > 1) is read as its first element and counted."""
    ts = ros2_messages._typestore(CFG)
    t = CFG['topics']
    items = _messages(sim)
    n_rad = sum(it[0] == t['radar'] for it in items)
    for it in items:
        if it[0] == t['radar']:
            for f in it[3].fields:
                if f.name == 'intensity':
                    f.count = 2
    Header = ts.types['std_msgs/msg/Header']
    Vec, Quat = ts.types['geometry_msgs/msg/Vector3'], ts.types['geometry_msgs/msg/Quaternion']
    t0 = items[0][2]
    for k in range(2):
        items.append(('/chatter', 'std_msgs/msg/String', t0 + k, ts.types[
            'std_msgs/msg/String'](data=f'hello {k}')))
    for k in range(3):
        items.append(('/imu', 'sensor_msgs/msg/Imu', t0 + k, ts.types['sensor_msgs/msg/Imu'](
            header=Header(stamp=ros2_messages._stamp_msg(ts, t0 + k), frame_id='imu'),
            orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0), orientation_covariance=np.zeros(9),
            angular_velocity=Vec(x=0.0, y=0.0, z=0.0), angular_velocity_covariance=np.zeros(9),
            linear_acceleration=Vec(x=0.0, y=0.0, z=9.81),
            linear_acceleration_covariance=np.zeros(9))))
    cam = sim.calib.camera
    items.append((t['image'], ros2_messages.IMAGE, t0, ros2_messages.rgb_to_image(
        ts, np.zeros((cam.height, cam.width, 3), np.uint8), t0, 'rgb8', CFG, 'c')))
    bag = tmp_path / 'bag'
    _write_custom_bag(bag, sorted(items, key=lambda x: x[2]))
    summary = _import(bag, tmp_path / 'rec', sim)
    assert summary['unused_topics'] == {'/chatter': 2, '/imu': 3, t['image']: 1}
    chatter = summary['topics']['/chatter']
    assert chatter['msgtype'] == 'std_msgs/msg/String' and chatter['role'] == 'unused'
    assert (chatter['messages'], chatter['written']) == (2, 0)
    assert chatter['skipped'] == {'unused_topic': 2}
    assert summary['topics'][t['image']]['role'] == 'image'
    assert summary['skipped'] == 6
    _check_counts(summary)
    # 'messages' counts what was read: 3 radar, 3 images, 3 camera_info
    assert summary['messages'] == 9
    assert any('/imu' in ex and 'sensor_msgs/msg/Imu' in ex
               for ex in summary['examples']['unused_topic'])
    assert "'/chatter': 2" in ros2_import.format_summary(summary)
    assert summary['radar']['vector_fields'] == {'intensity': n_rad}
    got = Recording(tmp_path / 'rec')
    assert got.meta.extra['import']['unused_topics'] == summary['unused_topics']
    assert len(got.camera_stamps()) == 3 and len(got.radar_stamps()) == n_rad


def test_vector_fields():
    ts = ros2_messages._typestore(CFG)
    msg = _cloud(ts, [('x', 0, 'f4'), ('y', 4, 'f4'), ('z', 8, 'f4'), ('intensity', 12, 'f4')],
                 [[1.0, 2.0, 3.0, 4.0]], 16)
    names, _ = ros2_messages.pointcloud2_fields(msg, CFG)
    assert ros2_messages.vector_fields(msg, names) == []
    msg.fields[3].count = 3
    assert ros2_messages.vector_fields(msg, names) == ['intensity']


RED = (255, 0, 0)
# literal bytes of one pure-red pixel per encoding (written independently of the config)
RED_PIXEL = {'rgb8': [255, 0, 0], 'bgr8': [0, 0, 255], 'rgba8': [255, 0, 0, 255],
             'bgra8': [0, 0, 255, 255]}


def _red_image(ts, encoding, width, height, stamp):
    px = np.asarray(RED_PIXEL[encoding], np.uint8)
    Header = ts.types['std_msgs/msg/Header']
    return ts.types[ros2_messages.IMAGE](
        header=Header(stamp=ros2_messages._stamp_msg(ts, stamp), frame_id='c'), height=height,
        width=width, encoding=encoding, is_bigendian=0, step=width * len(px),
        data=np.tile(px, width * height))


def test_raw_image_channel_order(sim, tmp_path):
    """Hand-built pure-red frames in rgb8 / bgr8 / rgba8 / bgra8 import as red."""
    ts = ros2_messages._typestore(CFG)
    cam = sim.calib.camera
    t = CFG['topics']
    for enc in RED_PIXEL:
        rgb = ros2_messages.image_to_rgb(_red_image(ts, enc, cam.width, cam.height, 1), CFG)
        assert rgb.shape == (cam.height, cam.width, 3)
        assert np.all(rgb == RED), enc
    items = [it for it in _messages(sim, n_cam=len(RED_PIXEL))
             if it[0] != t['compressed_image']]
    stamps = [int(s) for s in sim.camera_stamps()[:len(RED_PIXEL)]]
    for enc, s in zip(RED_PIXEL, stamps):
        items.append((t['image'], ros2_messages.IMAGE, s,
                      _red_image(ts, enc, cam.width, cam.height, s)))
    bag = tmp_path / 'bag'
    _write_custom_bag(bag, sorted(items, key=lambda x: x[2]))
    summary = _import(bag, tmp_path / 'rec', sim)
    assert summary['image_topic'] == t['image']
    assert summary['topics'][t['image']]['written'] == len(RED_PIXEL)
    got = Recording(tmp_path / 'rec')
    for enc, s in zip(RED_PIXEL, stamps):
        mean = got.read_image(s).reshape(-1, 3).mean(0)      # through JPEG: approximately
        assert mean[0] > 240 and mean[1] < 15 and mean[2] < 15, (enc, mean)


def test_rates_estimated_when_meta_lacks_them(sim, tmp_path):
    bag = tmp_path / 'bag'
    ros2_export.write_bag(sim.root, bag, CFG)
    meta = json.loads((sim.root / 'meta.json').read_text())
    rates = ('camera_fps', 'radar_hz', 'log_hz')
    for name in rates:
        del meta[name]
    summary = ros2_import.import_bag(bag, tmp_path / 'rec', CFG, calib=sim.root / 'calib.json',
                                     meta=meta, flight_log=sim.flight_log_path, verbose=False)
    assert summary['estimated_meta'] == list(rates)
    got = Recording(tmp_path / 'rec')
    # 1 / the median stamp interval: the simulator jitters its stamps around the nominal rate
    stamps = {'camera_fps': sim.camera_stamps(), 'radar_hz': sim.radar_stamps(),
              'log_hz': np.round(read_flight_log(sim.flight_log_path).t * key_frames.NS)}
    for name in rates:
        assert getattr(got.meta, name) == pytest.approx(getattr(sim.meta, name), rel=0.01)
        assert getattr(got.meta, name) == pytest.approx(
            key_frames.NS / np.median(np.diff(stamps[name])))
    assert got.meta.extra['import']['estimated_meta'] == list(rates)
    assert 'estimated from stamps' in ros2_import.format_summary(summary)
    # too few stamps to estimate: an error naming the field
    with pytest.raises(RecordingError) as e:
        ros2_import.import_bag(bag, tmp_path / 'rec2', CFG,
                               calib=sim.root / 'calib.json', meta=meta,
                               flight_log=_one_row_log(sim, tmp_path), verbose=False)
    assert e.value.field == 'log_hz' and 'too few stamps' in e.value.message
    assert not (tmp_path / 'rec2').exists()


def _one_row_log(sim, tmp_path):
    lines = sim.flight_log_path.read_text().splitlines()
    p = tmp_path / 'one_row.csv'
    p.write_text('\n'.join(lines[:2]) + '\n')
    return p


def test_bare_mcap_file(sim, tmp_path):
    """The .mcap file itself (without its metadata.yaml) imports like the bag folder."""
    bag = tmp_path / 'bag'
    ros2_export.write_bag(sim.root, bag, CFG, storage='mcap')
    alone = tmp_path / 'alone.mcap'
    shutil.copyfile(next(bag.glob('*.mcap')), alone)
    summary = _import(alone, tmp_path / 'rec', sim)
    got = Recording(tmp_path / 'rec')
    assert np.array_equal(got.radar_stamps(), sim.radar_stamps())
    assert np.array_equal(got.camera_stamps(), sim.camera_stamps())
    assert summary['bag'] == str(alone) and summary['skipped'] == 0
