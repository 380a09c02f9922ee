#!/usr/bin/env bash
# Runs every test of the project on a fresh machine (Rust toolchain, Python 3.11 and pip present):
# the format and lint checks (rustfmt, clippy with warnings as errors), the Rust workspace's tests (examples and benches are compiled, benches not run: speed is measured
# by the benchmark scripts, not in tests), then the Python package built as a wheel and its pytest suite.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo fmt --all -- --check
cargo clippy --workspace --all-targets -- -D warnings
cargo test --release --workspace
cargo bench --workspace --no-run
bash scripts/test-python.sh
