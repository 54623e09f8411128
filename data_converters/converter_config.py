"""The converter's config and the names its keys refer to.

:func:`load_config` reads ``configs/converters/uav_default.py`` (or another file) with
overrides; :data:`REASONS` and :data:`RECORDING_REASON` are the skip reasons a candidate or a
recording is counted under (``strict_reasons`` names some of them), :data:`SPLITS` the splits
of ``split_ratios``, :data:`SPLIT_MODES` the values of ``split_mode``. Shared by the converter
(:mod:`~srcf_uav_converters.uav_converter`), its summary
(:mod:`~srcf_uav_converters.conversion_summary`) and clock alignment
(:mod:`~srcf_uav_converters.clock_align`, which reads the ``clock_align`` dict).
"""
from typing import Optional

from . import config_utils

# Skip reasons of a key-frame candidate, in the order they are checked.
REASONS = ('missing_image', 'missing_history', 'missing_radar', 'no_valid_pose',
           'split_guard', 'drone_outside_fov', 'bad_image', 'bad_radar')
RECORDING_REASON = 'bad_recording'   # counted per recording, not per candidate
SPLITS = ('train', 'val', 'test')
# split_mode values: whole recordings per split, or contiguous time blocks within each
SPLIT_MODES = ('recording', 'block')
DEFAULT_CONFIG = config_utils.config_path('converters', 'uav_default.py')


# ============================================================================ config
def load_config(path=None, options: Optional[dict] = None):
    """The converter config (``configs/converters/uav_default.py`` unless ``path``) with
    ``options`` (``{'key': value}``, dotted keys allowed) merged in."""
    return config_utils.load_config(DEFAULT_CONFIG, path, options)


__all__ = ['DEFAULT_CONFIG', 'REASONS', 'RECORDING_REASON', 'SPLITS', 'SPLIT_MODES',
           'load_config']
