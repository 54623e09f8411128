"""Import a ROS 2 bag (TI mmWave radar + Azure Kinect) into the raw recording layout::

    python data_converters/import_bag.py BAG --out-dir data/real/<recording> \\
        --calib calib.json --meta meta.json --flight-log flight_log.csv \\
        [--config configs/converters/ros2_ti_kinect.py] [--cfg-options key=value ...] \\
        [--overwrite] [--summary-json summary.json]

``BAG`` is a rosbag2 folder (sqlite3 or mcap). ``--calib`` gives the extrinsics
(``cam2platform``, ``radar2platform``) and the platform ``origin``; the camera intrinsics
come from the bag's camera_info. ``--meta`` gives scene, lighting, drone_model,
camera_pitch_deg (and optionally clock_offset_s, camera_fps, radar_hz, log_hz).
See docs/ros2_import.md. The result is converted like any recording with
``data_converters/create_data.py``.
"""
import argparse

from srcf_uav.recording import RecordingError
from srcf_uav_converters.ros2_import import DEFAULT_CONFIG, import_bag, load_config


def parse_args(argv=None):
    from mmengine.config import DictAction
    p = argparse.ArgumentParser(description='srcf-uav ROS 2 bag importer')
    p.add_argument('bag', help='rosbag2 folder (metadata.yaml + .db3 or .mcap)')
    p.add_argument('--out-dir', required=True, help='recording folder to write')
    p.add_argument('--calib', required=True,
                   help='JSON with cam2platform, radar2platform (4x4) and origin {lat, lon, alt}')
    p.add_argument('--meta', required=True,
                   help='JSON with scene, lighting, drone_model, camera_pitch_deg, ...')
    p.add_argument('--flight-log', required=True, help='the drone log CSV (copied in)')
    p.add_argument('--config', default=str(DEFAULT_CONFIG), help='importer config')
    p.add_argument('--cfg-options', nargs='+', action=DictAction, default=None,
                   help='override config entries, e.g. topics.radar=/radar/points')
    p.add_argument('--overwrite', action='store_true',
                   help='replace a non-empty --out-dir')
    p.add_argument('--summary-json', default=None, help='also write the summary here')
    return p.parse_args(argv)


def main(argv=None) -> dict:
    args = parse_args(argv)
    cfg = load_config(args.config, args.cfg_options)
    try:
        summary = import_bag(args.bag, args.out_dir, cfg, calib=args.calib, meta=args.meta,
                             flight_log=args.flight_log, overwrite=args.overwrite)
    except RecordingError as e:
        raise SystemExit(f'import_bag: {e}') from None
    if args.summary_json:
        import mmengine
        mmengine.dump(summary, args.summary_json, indent=1)
    return summary


def cli() -> None:
    """Console-script entry point (``main`` returns its results to Python callers)."""
    main()


if __name__ == '__main__':
    main()
