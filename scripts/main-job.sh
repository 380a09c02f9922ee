#!/usr/bin/env bash
# The main job. Today: walk the default gait under the default thrust law and under zero thrust,
# compare the NMPC baseline with the simple laws over seeded starts, and run the simulator
# benchmark. Training a policy and benchmarking it against the NMPC arrive with their issue.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo run --release -p thruster-biped-core --example walk -- 100 recovery
cargo run --release -p thruster-biped-core --example walk -- 10 zero
cargo run --release -p thruster-biped-core --example nmpc_acceptance -- 10 30
cargo bench -p thruster-biped-core --bench gait_steps
