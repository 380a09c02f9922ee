#!/usr/bin/env bash
# The main job on a fresh machine: install the package; train a PPO policy in the paper's channels
# (thrust and hip torques, residual actions around the built-in reference: train/train.py's
# defaults) and benchmark it against the NMPC of the same channels, the default thrust law and zero
# thrust on held-out seeds; then the same for the thrust-only channel against the thrust NMPC. Prints
# both tables and writes runs/main/{full,thrust}/benchmark/ (benchmark.png, results.json/csv).
#   TIMESTEPS=600000 SEEDS=50 bash scripts/main-job.sh
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3}"
TIMESTEPS="${TIMESTEPS:-600000}"
SEEDS="${SEEDS:-50}"
export PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_ROOT_USER_ACTION=ignore
"$PYTHON" -m pip install --quiet "maturin>=1.9.4,<2" "numpy>=1.24" "gymnasium>=1.0" "stable-baselines3>=2.3" matplotlib tensorboard tqdm rich
wheel_dir="$(mktemp -d)"
trap 'rm -rf "$wheel_dir"' EXIT
"$PYTHON" -m maturin build --release --interpreter "$PYTHON" --out "$wheel_dir"
"$PYTHON" -m pip install --quiet --force-reinstall --no-deps "$wheel_dir"/thruster_biped-*.whl

echo "== the paper's channels: thrust and hip torques =="
"$PYTHON" train/train.py --algo ppo --timesteps "$TIMESTEPS" --out runs/main/full
"$PYTHON" train/benchmark.py --policies runs/main/full/final_model.zip nmpc-full default zero \
    --seeds "$SEEDS" --gait-steps 20 --out runs/main/full/benchmark

echo "== thrust only =="
"$PYTHON" train/train.py --algo ppo --action-mode thrust --timesteps "$TIMESTEPS" --out runs/main/thrust
"$PYTHON" train/benchmark.py --policies runs/main/thrust/final_model.zip nmpc default \
    --seeds "$SEEDS" --gait-steps 20 --out runs/main/thrust/benchmark
echo "plots and tables: runs/main/full/benchmark/ and runs/main/thrust/benchmark/"
