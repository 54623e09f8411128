"""Distributed training on CPU processes (gloo), for a CPU-only torch.

mmengine 0.10.7 assumes CUDA in two places of ``--launcher pytorch``:
``_init_dist_pytorch`` calls ``torch.cuda.set_device(local_rank)`` unconditionally (a
CPU-only torch has no ``torch._C._cuda_setDevice``), and the runner wraps the model with
``device_ids=[local_rank]``, which torch's DDP rejects for a module on the CPU. The compat
step: without CUDA, ``set_device`` becomes a no-op (there is no device to select), and
``UAVDistributedDataParallel`` drops ``device_ids`` for a CPU module. Both do nothing
where CUDA exists, so the paper's multi-GPU setting (2 x 8, nccl) runs unchanged.

``find_unused_parameters=True`` in the configs' ``model_wrapper_cfg``: a batch whose
proposal loss is skipped, a batch without radar, or the w/o-DVA-fusion ablation (radar
encoder and radar self-attention run but get no gradient) leave parameters unused.
"""
from typing import Optional, Sequence

import torch
from mmengine.model import MMDistributedDataParallel

from mmdet3d.registry import MODEL_WRAPPERS


def _no_cuda_set_device(device) -> None:
    """``torch.cuda.set_device`` without CUDA: nothing to select (CPU processes)."""


def enable_cpu_distributed() -> bool:
    """Make ``torch.cuda.set_device`` a no-op when CUDA is unavailable; returns whether
    it did. Idempotent; called by ``import srcf_uav``."""
    if torch.cuda.is_available():
        return False
    torch.cuda.set_device = _no_cuda_set_device
    return True


@MODEL_WRAPPERS.register_module()
class UAVDistributedDataParallel(MMDistributedDataParallel):
    """mmengine's ``MMDistributedDataParallel`` that also wraps a CPU module: the
    ``device_ids`` the runner passes are dropped when the module's parameters are on the
    CPU (torch's DDP then replicates nothing and all-reduces over gloo)."""

    def __init__(self, module: torch.nn.Module, detect_anomalous_params: bool = False,
                 device_ids: Optional[Sequence[int]] = None, **kwargs) -> None:
        on_cpu = all(p.device.type == 'cpu' for p in module.parameters())
        if on_cpu:
            device_ids = None
            kwargs.pop('output_device', None)
        super().__init__(module, detect_anomalous_params=detect_anomalous_params,
                         device_ids=device_ids, **kwargs)
