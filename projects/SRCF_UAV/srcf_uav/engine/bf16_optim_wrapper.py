"""``UAVBf16OptimWrapper``: bf16 autocast training on the CPU (and on a GPU).

mmengine 0.10.7's ``AmpOptimWrapper`` asserts a CUDA / NPU / MLU device, so it cannot train
on a CPU although ``torch.autocast('cpu', dtype=torch.bfloat16)`` runs there (AMX /
avx512_bf16 units). bf16 has fp32's exponent range, so no loss scaling is needed: the
wrapper is ``OptimWrapper`` plus the autocast context. Where the CPU has no bf16 units
(no ``avx512_bf16`` / ``amx_bf16`` flag) autocast would be emulated and slower than fp32,
so the wrapper falls back to fp32 and says so once (``fallback='fp32'``), or raises
(``fallback='error'``).
"""
import platform
from contextlib import contextmanager
from functools import lru_cache

import torch
import torch.nn as nn
from mmdet3d.registry import OPTIM_WRAPPERS
from mmengine.logging import print_log
from mmengine.optim import OptimWrapper
from mmengine.runner.amp import autocast

# /proc/cpuinfo flags of the x86 units that run bf16 natively
BF16_CPU_FLAGS = ('avx512_bf16', 'amx_bf16')


@lru_cache(maxsize=None)
def cpu_has_bf16() -> bool:
    """Whether this CPU runs bf16 matrix products natively (Linux x86 flags)."""
    if platform.system() != 'Linux':
        return False
    try:
        with open('/proc/cpuinfo') as f:
            flags = next((line for line in f if line.startswith('flags')), '')
    except OSError:
        return False
    return any(flag in flags.split() for flag in BF16_CPU_FLAGS)


@OPTIM_WRAPPERS.register_module()
class UAVBf16OptimWrapper(OptimWrapper):
    """``OptimWrapper`` whose forward runs under bf16 autocast.

    Args:
        fallback (str): where bf16 is not native, ``'fp32'`` (train in fp32, log once) or
            ``'error'``.
        **kwargs: ``OptimWrapper``'s arguments (``optimizer``, ``clip_grad``, ...).
    """

    def __init__(self, *args, fallback: str = 'fp32', **kwargs) -> None:
        super().__init__(*args, **kwargs)
        assert fallback in ('fp32', 'error'), f'fallback {fallback!r}: fp32 or error'
        self.fallback = fallback
        self._autocast_args = None        # autocast's device_type / enabled, found once

    def _autocast_kwargs(self, model: nn.Module) -> dict:
        """``device_type`` of the model and ``enabled``: whether bf16 is native there."""
        if self._autocast_args is None:
            param = next(model.parameters(), None)
            device = 'cpu' if param is None else param.device.type
            native = cpu_has_bf16() if device == 'cpu' else (
                device == 'cuda' and torch.cuda.is_bf16_supported())
            if not native:
                msg = f'bf16 autocast is not native on this {device} (no ' \
                      f'{"/".join(BF16_CPU_FLAGS)} units or a GPU without bf16)'
                if self.fallback == 'error':
                    raise RuntimeError(msg)
                print_log(f'{msg}: training in fp32', logger='current')
            self._autocast_args = dict(device_type=device, enabled=native)
        return self._autocast_args

    @contextmanager
    def optim_context(self, model: nn.Module):
        kwargs = self._autocast_kwargs(model)
        with super().optim_context(model), autocast(dtype=torch.bfloat16, **kwargs):
            yield
