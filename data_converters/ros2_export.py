"""Export a recording to a ROS 2 bag: the reverse of :mod:`~srcf_uav_converters.ros2_import`.

:func:`write_bag` writes a recording as a bag with the drivers' topics and layouts
(config ``topics`` and ``writer``), used by the tests and for users who want to replay a
recording in ROS 2.
"""
from collections import defaultdict
from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np

from srcf_uav.recording import Recording, read_jpeg

from . import config_utils
from .ros2_import import DEFAULT_CONFIG
from .ros2_messages import (COMPRESSED_IMAGE, MSGTYPES, _stamp_msg, _typestore, axes_matrix,
                            make_camera_info, make_pointcloud2, rgb_to_image)


def write_bag(recording_dir, bag_path, cfg=None, storage: str = 'sqlite3',
              compressed: bool = True, radar_layout=None, image_encoding: Optional[str] = None,
              include: Sequence[str] = ('radar', 'image', 'camera_info'),
              header_stamp_fn: Optional[Callable[[str, int], int]] = None) -> dict:
    """Write a recording as a ROS 2 bag with the drivers' topics (config ``topics``).

    Args:
        recording_dir: a recording folder (raw layout).
        bag_path: the bag folder to create (must not exist).
        storage: ``'sqlite3'`` or ``'mcap'``.
        compressed: CompressedImage with the JPEG bytes unchanged (else a raw Image in
            ``image_encoding``, default ``writer.image_encoding``).
        radar_layout: a key of ``writer.radar_layouts`` (``'ti_ros2'``: x, y, z, intensity,
            velocity; ``'legacy'``: no velocity) or a list of those field names; the radar
            ``noise`` column is not carried (the driver does not publish it).
        include: which of radar / image / camera_info to write (camera_info is published
            with each image, with its stamp).
        header_stamp_fn: ``(kind, stamp_ns) -> header stamp ns`` (kind: radar, image,
            camera_info), e.g. to write broken stamps; the log time stays the recording's
            stamp.

    Returns ``{topic: message count}``.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    cfg = config_utils.cfg_dict(cfg, DEFAULT_CONFIG)
    wcfg = cfg['writer']
    ts = _typestore(cfg)
    rec = Recording(recording_dir)
    rot = axes_matrix(cfg)
    layout = radar_layout or wcfg['radar_layout']
    fields = list(wcfg['radar_layouts'][layout] if isinstance(layout, str) else layout)
    encoding = image_encoding or wcfg['image_encoding']
    plugins = {'sqlite3': StoragePlugin.SQLITE3, 'mcap': StoragePlugin.MCAP}
    if storage not in plugins:
        raise ValueError(f'write_bag: storage {storage!r} is not one of {sorted(plugins)}')
    stamp_of = header_stamp_fn or (lambda kind, ns: ns)
    img_role = 'compressed_image' if compressed else 'image'

    events = []   # (log ns, order, kind, stamp)
    if 'radar' in include:
        events += [(int(s), 0, 'radar', int(s)) for s in rec.radar_stamps()]
    for s in rec.camera_stamps():
        if 'camera_info' in include:
            events.append((int(s), 1, 'camera_info', int(s)))
        if 'image' in include:
            events.append((int(s), 2, 'image', int(s)))
    events.sort()
    counts = defaultdict(int)
    with Writer(Path(bag_path), version=int(wcfg['bag_version']),
                storage_plugin=plugins[storage]) as w:
        conns = {}
        for kind, role in (('radar', 'radar'), ('image', img_role),
                           ('camera_info', 'camera_info')):
            if kind in include:
                conns[kind] = w.add_connection(cfg['topics'][role], MSGTYPES[role],
                                               typestore=ts)
        for log_ns, _, kind, stamp in events:
            hs = stamp_of(kind, stamp)
            if kind == 'radar':
                msg = make_pointcloud2(ts, rec.read_radar(stamp), hs, fields, rot,
                                       wcfg['radar_frame_id'])
            elif kind == 'camera_info':
                msg = make_camera_info(ts, rec.calib.camera, hs, wcfg['camera_frame_id'], cfg)
            elif compressed:
                Header = ts.types['std_msgs/msg/Header']
                msg = ts.types[COMPRESSED_IMAGE](
                    header=Header(stamp=_stamp_msg(ts, hs), frame_id=wcfg['camera_frame_id']),
                    format=wcfg['compressed_format'],
                    data=np.frombuffer(rec.camera_path(stamp).read_bytes(), np.uint8))
            else:
                msg = rgb_to_image(ts, read_jpeg(rec.camera_path(stamp)), hs, encoding, cfg,
                                   wcfg['camera_frame_id'])
            c = conns[kind]
            w.write(c, log_ns, ts.serialize_cdr(msg, c.msgtype))
            counts[c.topic] += 1
    return dict(counts)


__all__ = ['write_bag']
