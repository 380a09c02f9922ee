#!/usr/bin/env bash
# The main job on a fresh machine (Rust toolchain, Python >= 3.10 and pip): install the package
# with the sweep extra (scripts/install.sh), then train/study.py's two lanes side by side:
#   A. the paper's channels: PPO over 3 training seeds against the NMPCs (IQM, 95 % intervals);
#   B. robustness: the pair robot's learned policy against its reference alone and the same
#      robot's full NMPC under pushes and model mismatch.
# Prints the summary table and writes runs/main/ (results.json: the bundle, figures/, the lanes'
# logs and outputs). `bash scripts/reproduce.sh` is the complete study.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3}"
OUT="${OUT:-runs/main}"
started="$(date +%s.%N)"
if [[ -e "$OUT" ]] && [[ -n "$(ls -A "$OUT")" ]]; then
    echo "main-job.sh: $OUT is not empty (move it, or OUT=another/folder)" >&2
    exit 1
fi
echo "== installing: the package and its [sweep] extra (Stable-Baselines3, torch, Ray Tune, rliable) =="
PYTHON="$PYTHON" bash scripts/install.sh sweep
"$PYTHON" train/study.py --out "$OUT" --started "$started"
