#!/usr/bin/env bash
# Table III on a CUDA device: every method's tiny config (SRCF-UAV and the five baselines),
# batch 1, 500 timed forwards after 20 warm-up, in fp32 and under fp16 and bf16 autocast,
# each with its per-module breakdown (tools/benchmark_latency.py; one process per config).
#   bash tools/gpu_table_iii.sh [OUT_DIR]      (default: work_dirs/gpu_table_iii)
# Environment: DATA_ROOT (converted data; default: a small recording simulated on the
# fly), NUM_SAMPLES (500), WARMUP (20), PRECISIONS ("fp32 fp16 bf16"), PYTHON.
# Needs a CUDA build of torch and of mmcv: on a GPU, BEVFormer's and RCM-Fusion's
# deformable attention run mmcv's CUDA kernel (tools/install.sh builds mmcv for the CPU).
# A precision or config that fails is listed as FAILED (the other rows are still timed and
# written) and the script then exits non-zero. Prints the table and writes
# OUT_DIR/table_iii_cuda.{txt,json}.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
py="${PYTHON:-${SRCF_UAV_VENV:-$HOME/.cache/srcf-uav/venv}/bin/python}"
out="${1:-work_dirs/gpu_table_iii}"
configs=(
  configs/srcf_uav/srcf-uav-tiny_r50_4f_320x832_36e_uav.py
  configs/baselines/sparsebev-tiny_r50_4f_320x832_36e_uav.py
  configs/baselines/bevformer-tiny_r50_3f_320x832_36e_uav.py
  configs/baselines/centerfusion-tiny_r50_1f_320x832_36e_uav.py
  configs/baselines/rcm-fusion-tiny_r50_1f_320x832_36e_uav.py
  configs/baselines/racformer-tiny_r50_4f_320x832_36e_uav.py
)
"$py" - <<'PY'
import sys
import torch
if not torch.cuda.is_available():
    sys.exit('gpu_table_iii: torch sees no CUDA device (torch %s)' % torch.__version__)
from mmcv.ops.multi_scale_deform_attn import MultiScaleDeformableAttnFunction
# one deformable-attention call on the GPU: (value (B, keys, heads, C/heads), level
# shapes, level starts, locations (B, Q, heads, levels, points, 2), weights, im2col step)
try:
    MultiScaleDeformableAttnFunction.apply(
        torch.rand(1, 4, 1, 8, device='cuda'), torch.tensor([[2, 2]], device='cuda'),
        torch.tensor([0], device='cuda'), torch.rand(1, 2, 1, 1, 1, 2, device='cuda'),
        torch.ones(1, 2, 1, 1, 1, device='cuda'), 64)
except Exception as e:
    sys.exit(f'gpu_table_iii: mmcv deformable attention fails on CUDA ({e}); '
             'build mmcv with CUDA (MMCV_WITH_OPS=1 FORCE_CUDA=1)')
print('device:', torch.cuda.get_device_name(0), '| torch', torch.__version__,
      '| CUDA', torch.version.cuda)
PY
mkdir -p "$out"
data_opt=()
if [ -n "${DATA_ROOT:-}" ]; then data_opt=(--data-root "$DATA_ROOT"); fi
# shellcheck disable=SC2086
"$py" tools/benchmark_latency.py "${configs[@]}" --device cuda \
  --num-samples "${NUM_SAMPLES:-500}" --warmup "${WARMUP:-20}" \
  --precision ${PRECISIONS:-fp32 fp16 bf16} ${data_opt[@]+"${data_opt[@]}"} \
  --json "$out/table_iii_cuda.json" | tee "$out/table_iii_cuda.txt"
