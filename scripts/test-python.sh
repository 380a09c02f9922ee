#!/usr/bin/env bash
# Builds the Python package (Rust extension thruster_biped._core + envs/thruster_biped) as a wheel,
# installs it (not in editable mode) and runs the Python tests. Works on a fresh machine with a
# Rust toolchain, Python >= 3.10 and pip; everything else comes from PyPI.
#   PYTHON=python3.11 bash scripts/test-python.sh [extra pytest args]
# Honours CARGO_TARGET_DIR (default: the workspace's target/).
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3}"
export PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_ROOT_USER_ACTION=ignore
PIP=("$PYTHON" -m pip)

# rl_zoo3 (>= 2.8 reads env_kwargs from a hyperparameter file) for the test that RL Zoo trains
# with train/hyperparams/ppo.yml; moviepy (it brings ffmpeg) for the video recorders' tests;
# ray[tune] and rliable: train/sweep.py and its tests; pandas < 3: rliable's arch < 8 fails to
# import under pandas 3.
"${PIP[@]}" install --quiet "maturin>=1.9.4,<2" "numpy>=1.24" "gymnasium>=1.0" "pytest>=7" "stable-baselines3>=2.3" matplotlib \
    "rl_zoo3>=2.8" moviepy "ray[tune]>=2.41" "rliable>=1.2" "pandas<3"

wheel_dir="$(mktemp -d)"
trap 'rm -rf "$wheel_dir"' EXIT
"$PYTHON" -m maturin build --release --interpreter "$PYTHON" --out "$wheel_dir"
wheels=("$wheel_dir"/thruster_biped-*.whl)
if [[ ${#wheels[@]} -ne 1 || ! -f "${wheels[0]}" ]]; then
    echo "test-python.sh: expected exactly one wheel in $wheel_dir, found: ${wheels[*]}" >&2
    exit 1
fi
# --force-reinstall: the version number does not change between builds; --no-deps: installed above.
"${PIP[@]}" install --quiet --force-reinstall --no-deps "${wheels[0]}"

# Import the installed package, never the source tree (envs/ has no compiled _core).
"$PYTHON" -c "import thruster_biped, sys; print('thruster_biped', thruster_biped.__version__, 'from', thruster_biped.__file__)"
# With xvfb-run on the machine, the tests get a virtual display and exercise render_mode="human";
# without it they check its headless error instead.
runner=()
if command -v xvfb-run >/dev/null; then runner=(xvfb-run -a); fi
"${runner[@]}" "$PYTHON" -m pytest tests/python -p no:cacheprovider "$@"
