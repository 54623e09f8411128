"""Create the srcf-uav info files, mmdet3d style::

    python data_converters/create_data.py uav --root-path data/sim --out-dir data/uav \\
        --extra-tag uav [--config configs/converters/uav_default.py] \\
        [--cfg-options key=value ...] [--strict]

``--out-dir`` is the dataset's ``data_root``: image/radar paths in the infos are relative
to it (``os.path.relpath`` when the recordings live elsewhere). ``--strict`` raises the first
RecordingError (reasons in the config's ``strict_reasons``) instead of counting it.
"""
import argparse

from srcf_uav_converters.converter_config import DEFAULT_CONFIG, load_config
from srcf_uav_converters.uav_converter import convert


def uav_data_prep(root_path, out_dir, extra_tag='uav', config=None, cfg_options=None,
                  strict=False):
    """Convert every recording under ``root_path``; returns the summary dict."""
    cfg = load_config(config, cfg_options)
    return convert(root_path, out_dir, extra_tag, cfg, strict=strict)


def parse_args(argv=None):
    from mmengine.config import DictAction
    p = argparse.ArgumentParser(description='srcf-uav data converter')
    p.add_argument('dataset', choices=['uav'], help='dataset name')
    p.add_argument('--root-path', required=True, help='folder of recordings (or one)')
    p.add_argument('--out-dir', required=True, help='output folder = data_root')
    p.add_argument('--extra-tag', default='uav', help='info file prefix')
    p.add_argument('--config', default=str(DEFAULT_CONFIG), help='converter config')
    p.add_argument('--cfg-options', nargs='+', action=DictAction, default=None,
                   help='override config entries, key=value')
    p.add_argument('--strict', action='store_true',
                   help='raise the first RecordingError instead of skipping')
    return p.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    if args.dataset == 'uav':
        uav_data_prep(args.root_path, args.out_dir, args.extra_tag, args.config,
                      args.cfg_options, args.strict)


def cli() -> None:
    """Console-script entry point (``main`` returns its results to Python callers)."""
    main()


if __name__ == '__main__':
    main()
