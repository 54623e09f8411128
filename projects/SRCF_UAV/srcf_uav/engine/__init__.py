"""Training-engine pieces mmengine 0.10.7 lacks: distributed training on CPU processes,
a loop that resumes mid-epoch exactly, a runner whose checkpoint errors name the file, bf16
autocast training on a CPU, val / test loops whose bf16 falls back to fp32 where the CPU
would emulate it (registered in mmdet3d's MODEL_WRAPPERS, LOOPS, RUNNERS and
OPTIM_WRAPPERS)."""
from .bf16_eval_loops import UAVTestLoop, UAVValLoop, native_half_precision
from .bf16_optim_wrapper import UAVBf16OptimWrapper, cpu_has_bf16
from .cpu_distributed import UAVDistributedDataParallel, enable_cpu_distributed
from .resumable_loop import UAVEpochBasedTrainLoop, batch_seed
from .uav_runner import CheckpointError, UAVRunner

__all__ = ['UAVBf16OptimWrapper', 'cpu_has_bf16', 'UAVValLoop', 'UAVTestLoop',
           'native_half_precision', 'UAVDistributedDataParallel',
           'enable_cpu_distributed', 'UAVEpochBasedTrainLoop', 'batch_seed', 'UAVRunner',
           'CheckpointError']
