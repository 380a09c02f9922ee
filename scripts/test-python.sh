#!/usr/bin/env bash
# Builds and installs the Python package with its test extra (scripts/install.sh test: the
# dependencies declared in pyproject.toml), then runs the Python tests. Works on a fresh machine
# with a Rust toolchain, Python >= 3.10 and pip; everything else comes from PyPI (and, for the
# browser tests, Debian's packages: scripts/install-system-deps.sh).
#   PYTHON=python3.11 bash scripts/test-python.sh [extra pytest args]
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3}"
PYTHON="$PYTHON" bash scripts/install.sh test
# With xvfb-run on the machine, the tests get a virtual display and exercise render_mode="human";
# without it they check its headless error instead.
runner=()
if command -v xvfb-run >/dev/null; then runner=(xvfb-run -a); fi
"${runner[@]}" "$PYTHON" -m pytest tests/python -p no:cacheprovider "$@"
