#!/usr/bin/env bash
# The main job on a fresh machine: install the package, train a PPO thrust policy for a short
# budget, benchmark it against the NMPC, the default thrust law and zero thrust on held-out seeds,
# print the table and write the plots (runs/main/benchmark/benchmark.png, results.json/csv).
#   TIMESTEPS=600000 SEEDS=50 bash scripts/main-job.sh
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3}"
export PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_ROOT_USER_ACTION=ignore
"$PYTHON" -m pip install --quiet "maturin>=1.9.4,<2" "numpy>=1.24" "gymnasium>=1.0" "stable-baselines3>=2.3" matplotlib tensorboard tqdm rich
wheel_dir="$(mktemp -d)"
trap 'rm -rf "$wheel_dir"' EXIT
"$PYTHON" -m maturin build --release --interpreter "$PYTHON" --out "$wheel_dir"
"$PYTHON" -m pip install --quiet --force-reinstall --no-deps "$wheel_dir"/thruster_biped-*.whl
"$PYTHON" train/train.py --algo ppo --timesteps "${TIMESTEPS:-600000}" --num-envs 16 --out runs/main
"$PYTHON" train/benchmark.py --policies runs/main/final_model.zip nmpc default zero \
    --seeds "${SEEDS:-50}" --gait-steps 20 --out runs/main/benchmark
echo "plots and tables: runs/main/benchmark/"
