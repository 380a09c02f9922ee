"""Two builds of the project, measured in one run: the core's gait steps/s (the `gait_steps`
bench binary of each build) and the native vector env's steps/s at 256 envs (each build's wheel in
its own virtual environment), interleaved A, B, A, B, ... so that a change of the machine's load
hits both alike. Prints the medians and the ratios B / A.

    python scripts/bench_before_after.py \\
        --bench-a before/gait_steps --python-a venv-before/bin/python \\
        --bench-b target/release/deps/gait_steps-... --python-b venv-after/bin/python [--rounds 5]

The vector env workload: 256 sub-envs under the default thrust law's actions, recorded once per
build from a seeded reset and replayed (the law's root finding is not timed), autoreset on, for
about `--seconds` per timed run.
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess

VEC_SNIPPET = r"""
import sys, time
import numpy as np
from thruster_biped import ThrusterBipedVectorEnv
n, seconds = 256, float(sys.argv[1])
envs = ThrusterBipedVectorEnv(num_envs=n)
envs.reset(seed=0)
actions = []
for _ in range(200):
    a = envs._sim.default_law_actions()
    actions.append(a)
    envs.step(a)
envs.reset(seed=0)
calls, t0 = 0, time.perf_counter()
while time.perf_counter() - t0 < seconds:
    envs.step(actions[calls % len(actions)])
    calls += 1
print(calls * n / (time.perf_counter() - t0))
"""


def gait_steps_per_second(bench: str) -> float:
    out = subprocess.run([bench], capture_output=True, text=True, check=True).stdout
    m = re.search(r"gait steps per second \(median of repeats\): (\d+)", out)
    if m is None:
        raise RuntimeError(f"{bench} printed no gait steps per second:\n{out}")
    return float(m.group(1))


def vec_steps_per_second(python: str, seconds: float) -> float:
    out = subprocess.run([python, "-c", VEC_SNIPPET, str(seconds)], capture_output=True, text=True, check=True).stdout
    return float(out.strip().splitlines()[-1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--bench-a", required=True, help="gait_steps bench binary of build A (before)")
    p.add_argument("--bench-b", required=True, help="gait_steps bench binary of build B (after)")
    p.add_argument("--python-a", required=True, help="python of a venv with build A's wheel")
    p.add_argument("--python-b", required=True, help="python of a venv with build B's wheel")
    p.add_argument("--rounds", type=int, default=5, help="interleaved rounds (default 5)")
    p.add_argument("--seconds", type=float, default=3.0, help="length of one vector env run [s] (default 3)")
    args = p.parse_args()
    gait = {"A": [], "B": []}
    vec = {"A": [], "B": []}
    for r in range(args.rounds):
        for build, bench, python in (("A", args.bench_a, args.python_a), ("B", args.bench_b, args.python_b)):
            gait[build].append(gait_steps_per_second(bench))
            vec[build].append(vec_steps_per_second(python, args.seconds))
        print(f"round {r + 1}: gait A {gait['A'][-1]:.0f} B {gait['B'][-1]:.0f}; vec A {vec['A'][-1]:.0f} B {vec['B'][-1]:.0f}")
    print("\n| figure | A (median) | B (median) | B / A |\n|---|---|---|---|")
    for name, d in (("gait steps/s (core, one thread)", gait), ("vector env steps/s (256 envs)", vec)):
        a, b = statistics.median(d["A"]), statistics.median(d["B"])
        print(f"| {name} | {a:,.0f} | {b:,.0f} | {b / a:.3f} |")


if __name__ == "__main__":
    main()
