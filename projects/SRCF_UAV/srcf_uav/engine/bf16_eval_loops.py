"""``UAVValLoop`` / ``UAVTestLoop``: mmengine's loops whose ``fp16=True`` (autocast; bf16 on a
CPU) falls back to fp32 on a CPU without native bf16 units, as ``UAVBf16OptimWrapper``
does for training.

Without AVX-512 bf16 / AMX, oneDNN emulates bf16: measured on such a 2-core machine, the
CPU config's test took 24 s per sample under ``test_cfg.fp16=True`` against 0.6 s in
fp32. The loops log the fallback once and run fp32; on a GPU, or a CPU with the units,
they are mmengine's loops unchanged.
"""
import logging

import torch
from mmengine.logging import print_log
from mmengine.runner import TestLoop, ValLoop

from mmdet3d.registry import LOOPS

from .bf16_optim_wrapper import BF16_CPU_FLAGS, cpu_has_bf16

__all__ = ['UAVValLoop', 'UAVTestLoop', 'native_half_precision']


def native_half_precision() -> bool:
    """Whether autocast runs natively here: a CUDA device, or a CPU with bf16 units."""
    return torch.cuda.is_available() or cpu_has_bf16()


def _checked_fp16(fp16: bool, loop: str) -> bool:
    if fp16 and not native_half_precision():
        print_log(f'{loop}: fp16=True, but this CPU has no native bf16 units '
                  f'({" / ".join(BF16_CPU_FLAGS)}) and no GPU is present: bf16 would be '
                  'emulated, many times slower; running fp32', logger='current',
                  level=logging.WARNING)
        return False
    return fp16


@LOOPS.register_module()
class UAVValLoop(ValLoop):
    """``ValLoop`` with the fp32 fallback of the module docstring."""

    def __init__(self, runner, dataloader, evaluator, fp16: bool = False) -> None:
        super().__init__(runner, dataloader, evaluator, _checked_fp16(fp16, 'UAVValLoop'))


@LOOPS.register_module()
class UAVTestLoop(TestLoop):
    """``TestLoop`` with the fp32 fallback of the module docstring."""

    def __init__(self, runner, dataloader, evaluator, fp16: bool = False) -> None:
        super().__init__(runner, dataloader, evaluator, _checked_fp16(fp16, 'UAVTestLoop'))
