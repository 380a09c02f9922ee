#!/usr/bin/env bash
# The main job on a fresh machine: install the package, then three blocks.
#  1. The paper's channels: train a PPO policy on the thrust and the hip torques (train/train.py's
#     defaults: residual actions around the built-in reference) and benchmark it against the NMPC of
#     the same channels (the paper's window-only one and the one that plans across the impact), the
#     default thrust law and zero thrust on held-out seeds.
#  2. The thrust-only channel, the same against the thrust NMPCs.
#  3. Robustness: train a PPO policy under model mismatch and pushes (--scenario robust) and run
#     every scenario of train/scenarios.py for both learned policies and every baseline.
# Prints the tables and writes runs/main/{full,thrust,robust}/benchmark/ (benchmark.png,
# results.json/csv; the robustness block also curve_*.png).
#   TIMESTEPS=600000 SEEDS=50 ROBUST_SEEDS=40 bash scripts/main-job.sh
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3}"
TIMESTEPS="${TIMESTEPS:-600000}"
SEEDS="${SEEDS:-50}"
ROBUST_SEEDS="${ROBUST_SEEDS:-40}"
export PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_ROOT_USER_ACTION=ignore
"$PYTHON" -m pip install --quiet "maturin>=1.9.4,<2" "numpy>=1.24" "gymnasium>=1.0" "stable-baselines3>=2.3" matplotlib tensorboard tqdm rich
wheel_dir="$(mktemp -d)"
trap 'rm -rf "$wheel_dir"' EXIT
"$PYTHON" -m maturin build --release --interpreter "$PYTHON" --out "$wheel_dir"
"$PYTHON" -m pip install --quiet --force-reinstall --no-deps "$wheel_dir"/thruster_biped-*.whl

echo "== the paper's channels: thrust and hip torques =="
"$PYTHON" train/train.py --algo ppo --timesteps "$TIMESTEPS" --out runs/main/full
"$PYTHON" train/benchmark.py --policies runs/main/full/final_model.zip nmpc-full nmpc-full-impact default zero \
    --seeds "$SEEDS" --gait-steps 20 --out runs/main/full/benchmark

echo "== thrust only =="
"$PYTHON" train/train.py --algo ppo --action-mode thrust --timesteps "$TIMESTEPS" --out runs/main/thrust
"$PYTHON" train/benchmark.py --policies runs/main/thrust/final_model.zip nmpc nmpc-impact default \
    --seeds "$SEEDS" --gait-steps 20 --out runs/main/thrust/benchmark

echo "== robustness: every scenario =="
"$PYTHON" train/train.py --algo ppo --scenario robust --timesteps "$TIMESTEPS" --out runs/main/robust
"$PYTHON" train/benchmark.py --scenario all --seeds "$ROBUST_SEEDS" --gait-steps 20 --out runs/main/robust/benchmark \
    --policies zero default nmpc nmpc-full nmpc-full-impact runs/main/full/final_model.zip runs/main/robust/final_model.zip
echo "plots and tables: runs/main/{full,thrust,robust}/benchmark/"
