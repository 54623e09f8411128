"""SRCF-UAV: sparse radar-camera fusion for 3D UAV detection (mmdetection3d plugin).

Importing the package registers its modules with mmdet3d's registries, as the
``custom_imports`` of the configs expect.
"""
from ._compat import allow_mmengine_checkpoints

allow_mmengine_checkpoints()

from .datasets import *  # noqa: E402,F401,F403
from .evaluation import *  # noqa: E402,F401,F403
from .visualization import *  # noqa: E402,F401,F403

__version__ = '0.1.0'
