#!/usr/bin/env bash
# Runs every test of the project on a fresh machine (Rust toolchain, Python 3.11 and pip present;
# run it inside a virtual environment, as .ci/run does): the format and lint checks (rustfmt,
# clippy with warnings as errors), the Rust workspace's tests (examples and benches are compiled,
# benches not run: speed is measured by the benchmark scripts, not in tests), Debian's headless
# Chromium, then the Python package built as a wheel, installed with its test extra, and its
# pytest suite.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo fmt --all -- --check
cargo clippy --workspace --all-targets -- -D warnings
cargo test --release --workspace
cargo bench --workspace --no-run
bash scripts/install-system-deps.sh   # Debian's headless Chromium for the browser tests
bash scripts/test-python.sh
