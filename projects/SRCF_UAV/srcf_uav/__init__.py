"""SRCF-UAV: sparse radar-camera fusion for 3D UAV detection (mmdetection3d plugin).

Importing the package registers all its modules (datasets, transforms, models, metric,
visualiser) with mmdet3d's registries, so a config needs only
``custom_imports = dict(imports=['srcf_uav'])``. ``srcf_uav.recording`` is the raw
recording format, which the converters (``srcf_uav_converters``) build on.
"""
from ._compat import allow_mmengine_checkpoints
from .engine import enable_cpu_distributed

allow_mmengine_checkpoints()
enable_cpu_distributed()

from . import apis  # noqa: E402,F401
from .datasets import *  # noqa: E402,F401,F403
from .engine import *  # noqa: E402,F401,F403
from .evaluation import *  # noqa: E402,F401,F403
from .models import *  # noqa: E402,F401,F403
from .visualization import *  # noqa: E402,F401,F403

__version__ = '0.1.0'
