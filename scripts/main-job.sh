#!/usr/bin/env bash
# The main job. Today: walk the default gait under the default thrust law and under zero thrust,
# then run the simulator benchmark. Training and the NMPC benchmark arrive with their issues.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo run --release -p thruster-biped-core --example walk -- 100 recovery
cargo run --release -p thruster-biped-core --example walk -- 10 zero
cargo bench -p thruster-biped-core --bench gait_steps
