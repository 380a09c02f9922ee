#!/usr/bin/env bash
# Builds the package (Rust extension thruster_biped._core + envs/thruster_biped) as a wheel and
# installs it with the extras named (pyproject.toml's [project.optional-dependencies], the one
# place where the project's Python dependencies are declared) into the current Python, not in
# editable mode:
#   bash scripts/install.sh test            # what the test command needs
#   bash scripts/install.sh sweep           # what the main job needs
# Works on a fresh machine with a Rust toolchain, Python >= 3.10 and pip; everything else comes
# from PyPI. PYTHON=... chooses the interpreter (default python3); honours CARGO_TARGET_DIR.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3}"
extras="${1:?usage: scripts/install.sh EXTRA[,EXTRA...]}"
export PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_ROOT_USER_ACTION=ignore
"$PYTHON" -m pip install --quiet "maturin>=1.9.4,<2"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
# The extras' requirements (read from pyproject.toml) download and install while the wheel builds:
# pip waits on the network, cargo on the cores.
mapfile -t requirements < <("$PYTHON" scripts/requirements.py "$extras")
if (( ${#requirements[@]} )); then
    "$PYTHON" -m pip install --quiet "${requirements[@]}" > "$work/pip.log" 2>&1 &
else
    true &
fi
pip_pid=$!
if ! "$PYTHON" -m maturin build --release --interpreter "$PYTHON" --out "$work"; then
    wait "$pip_pid" || true
    exit 1
fi
if ! wait "$pip_pid"; then
    cat "$work/pip.log" >&2
    echo "install.sh: installing the requirements of [$extras] failed" >&2
    exit 1
fi
wheels=("$work"/thruster_biped-*.whl)
if [[ ${#wheels[@]} -ne 1 || ! -f "${wheels[0]}" ]]; then
    echo "install.sh: expected exactly one wheel in $work, found: ${wheels[*]}" >&2
    exit 1
fi
# The wheel with its extras as its own metadata declares them (satisfied by now: this checks that
# the two agree), then the package itself again with --force-reinstall (its version number does not
# change between builds).
"$PYTHON" -m pip install --quiet "${wheels[0]}[$extras]"
"$PYTHON" -m pip install --quiet --force-reinstall --no-deps "${wheels[0]}"
# Import the installed package, never the source tree (envs/ has no compiled _core).
(cd / && "$PYTHON" -c "import thruster_biped; print('thruster_biped', thruster_biped.__version__, 'from', thruster_biped.__file__)")
