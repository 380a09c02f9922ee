#!/usr/bin/env bash
# Runs every test of the project on a fresh machine (Rust toolchain, Python 3.11 and pip present).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo test --release --workspace --all-targets
