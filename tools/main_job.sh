#!/usr/bin/env bash
# The main job: install (idempotent), simulate a small radar-camera UAV dataset (train, val
# and test recordings from separate seeds, sizes from the simulator config's split_sizes),
# convert it to mmdet3d info files with the recording split (each recording whole in its
# tagged split; prints the converter's summary table), write browse images, train
# the CPU-sized SRCF-UAV config with mim, test it with UAVMetric (`mim test`), do the same
# for the SparseBEV baseline at the same size and budget, then print the paper's Table I /
# Table V for both and write Figs. 5/6-style visualisations.
#   bash tools/main_job.sh [work_dir]        (default: work_dirs/main_job)
# Environment: SIM_CONFIG, SEED, TRAIN_CONFIG, BASELINE_CONFIG override the simulator
# config, the train seed (val and test use SEED + SPLIT_SEED_STEP and + 2 x that) and the two
# model configs; SIM_WORKERS the simulator processes; BASELINE=0 skips the baseline;
# STOP_AFTER_CONVERT=1 stops after step 2 (data only).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$here/tools/install.sh"
venv="${SRCF_UAV_VENV:-$HOME/.cache/srcf-uav/venv}"
py="$venv/bin/python"
cd "$here"
work="${1:-work_dirs/main_job}"
sim_cfg="${SIM_CONFIG:-configs/simulator/uav_sim_small.py}"
seed="${SEED:-0}"
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-2}" MPLBACKEND=Agg
mkdir -p "$work"
start=$(date +%s)

seed_step="${SPLIT_SEED_STEP:-1000}"     # train / val / test seeds apart (independent flights)
rm -rf "$work/data/recordings"
i=0
for split in train val test; do
  split_seed=$(( seed + i * seed_step ))
  i=$(( i + 1 ))
  echo "== 1/6 simulate $split ($sim_cfg, seed $split_seed) -> $work/data/recordings"
  t0=$(date +%s)
  OMP_NUM_THREADS=1 "$py" data_converters/simulate.py --config "$sim_cfg" \
    --out-dir "$work/data/recordings" --seed "$split_seed" --split "$split" \
    --workers "${SIM_WORKERS:-2}"
  echo "== simulate $split: $(( $(date +%s) - t0 )) s"
done

echo "== 2/6 convert -> $work/data (info files, recording split)"
t0=$(date +%s)
"$py" data_converters/create_data.py uav --root-path "$work/data/recordings" \
  --out-dir "$work/data" --extra-tag uav --config configs/converters/uav_small.py
echo "== convert: $(( $(date +%s) - t0 )) s"
if [ "${STOP_AFTER_CONVERT:-0}" != 0 ]; then
  echo "== stopped after convert (STOP_AFTER_CONVERT) in $(( $(date +%s) - start )) s"
  exit 0
fi

echo "== 3/6 browse images -> $work/browse"
"$py" tools/browse_dataset.py configs/_base_/datasets/uav_radar_camera.py --split val \
  --out-dir "$work/browse" --num 8 --data-root "$work/data/"
"$py" tools/dataset_stats.py "$work"/data/uav_infos_*.pkl

train_cfg="${TRAIN_CONFIG:-configs/srcf_uav/srcf-uav-cpu_r18_4f_192x512_1e_uav.py}"
base_cfg="${BASELINE_CONFIG:-configs/baselines/sparsebev-cpu_r18_4f_192x512_1e_uav.py}"
data_opts=("train_dataloader.dataset.data_root=$work/data/"
           "val_dataloader.dataset.data_root=$work/data/"
           "test_dataloader.dataset.data_root=$work/data/")

ckpt_of() { ls -t "$work/$1"/train/epoch_*.pth | head -1; }

# train_and_test NAME CONFIG: `mim train` then `mim test` on the test split (UAVMetric
# prints Table I's row and the breakdowns, and writes uav_metric.json in the test dir)
train_and_test() {
  local name="$1" cfg="$2"
  echo "== train $name ($cfg) -> $work/$name/train"
  local t0
  t0=$(date +%s)
  "$venv/bin/mim" train mmdet3d "$cfg" --launcher none --work-dir "$work/$name/train" \
    --cfg-options "${data_opts[@]}"
  echo "== train $name: $(( $(date +%s) - t0 )) s"
  local ckpt
  ckpt="$(ckpt_of "$name")"
  echo "== test $name ($ckpt) -> $work/$name/test"
  t0=$(date +%s)
  "$venv/bin/mim" test mmdet3d "$cfg" --checkpoint "$ckpt" --launcher none \
    --work-dir "$work/$name/test" --cfg-options "${data_opts[@]}"
  echo "== test $name: $(( $(date +%s) - t0 )) s"
}

echo "== 4/6 SRCF-UAV"
train_and_test srcf_uav "$train_cfg"
reports=("$work/srcf_uav/test")
vis_methods=()
if [ "${BASELINE:-1}" != 0 ]; then
  echo "== 5/6 SparseBEV baseline (same size and budget)"
  train_and_test sparsebev "$base_cfg"
  reports+=("$work/sparsebev/test")
  vis_methods=(--method SparseBEV "$base_cfg" "$(ckpt_of sparsebev)")
else
  echo "== 5/6 SparseBEV baseline skipped (BASELINE=0)"
fi

echo "== 6/6 results and visualisations -> $work/results.md, $work/vis"
t0=$(date +%s)
"$py" tools/results_table.py "${reports[@]}" --breakdown --markdown "$work/results.md"
# Figs. 5 / 6: key image (GT green, SRCF-UAV red) over the BEV with radar points and every
# method; the CPU models' scores are low after one epoch, hence the low threshold + top-k
"$py" tools/visualize_results.py "$train_cfg" "$(ckpt_of srcf_uav)" --name SRCF-UAV \
  "${vis_methods[@]}" --data-root "$work/data/" --split test --num "${VIS_NUM:-8}" --spread \
  --score-thr "${VIS_SCORE_THR:-0.05}" --topk "${VIS_TOPK:-1}" --out-dir "$work/vis"

echo "== results and visualisations: $(( $(date +%s) - t0 )) s"
echo "== main job done in $(( $(date +%s) - start )) s (after install); outputs in $work"
