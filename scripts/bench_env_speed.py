"""Env steps per second: ThrusterBiped-v0 (single env from Python, native vector env at 1, 64 and
256 envs) beside Gymnasium's Hopper-v5, measured in the same run on the same machine.

    python scripts/bench_env_speed.py [--seconds 3] [--repeats 5] [--gait] [--json results/env-speed.json]

``--json`` writes a results bundle (train/bundle.py: the commit, the machine, the package
versions and every figure); scripts/make_docs.py turns the committed one into docs/benchmarks.md's
table.

With ``--gait`` it also measures the vector env with thrust through the whole gait and the
two-thruster preset (``thrust_phases="gait", thrusters="pair"``): there one env step is one 2 ms
control interval in single support too, so a gait step takes about 17 times as many env steps.

Each figure is the median over `--repeats` timed runs of about `--seconds` each. Two workloads
for ThrusterBiped, both through the public `step` (observation, reward and info included):

- *walking*: the default thrust law's actions, recorded beforehand (untimed) and replayed from
  the same seeded reset, so the robot walks its episodes to truncation like a trained policy's
  (the law's root finding is not timed);
- *random*: uniform random actions in [-0.3, 0.1] around that thrust level, open loop; the robot
  slows down and stalls within a few gait steps, like an untrained policy's (its single supports
  last longer, so this workload is heavier per step).

With residual actions (``action_mode="full", residual=Residual()``, the paper-channel training
recipe's action map) the default law's root finding runs inside the step, once a window: *walking*
is zero corrections (the default law itself) and *random* corrections uniform in [-0.1, 0.1].

Hopper-v5 takes uniform random actions in its action space. Episodes that end are reset inside
the timed loop (the vector env autoresets). Needs `gymnasium[mujoco]` for Hopper.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import thruster_biped


def timed(run_steps, seconds: float, repeats: int) -> float:
    """Median steps per second of `run_steps(n) -> steps_done` over `repeats` runs."""
    # Calibrate the number of calls to about `seconds`.
    n, elapsed = 16, 0.0
    while elapsed < 0.2:
        n *= 2
        t0 = time.perf_counter()
        run_steps(n)
        elapsed = time.perf_counter() - t0
    n = max(1, int(n * seconds / elapsed))
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        steps = run_steps(n)
        rates.append(steps / (time.perf_counter() - t0))
    return statistics.median(rates)


# Vector steps recorded for the walking workload (100 gait steps per sub-env, episodes of 20).
RECORDED_STEPS = 1000


def single_env(env_id: str, action_fn):
    env = gym.make(env_id)
    env.reset(seed=0)
    rng = np.random.default_rng(0)

    def run(n: int) -> int:
        for _ in range(n):
            _, _, terminated, truncated, _ = env.step(action_fn(rng, env))
            if terminated or truncated:
                env.reset()
        return n

    return run


def single_env_walking():
    """The single env replaying recorded default-law actions from `reset(seed=0)`."""
    env = gym.make(thruster_biped.ENV_ID)
    sim = env.unwrapped._sim
    env.reset(seed=0)
    recorded = []
    for _ in range(RECORDED_STEPS):
        a = sim.default_law_action().astype(np.float32)
        recorded.append(a)
        _, _, terminated, truncated, _ = env.step(a)
        if terminated:
            raise RuntimeError("the default law should walk every episode of the benchmark")
        if truncated:
            env.reset()

    def run(n: int) -> int:
        done = 0
        while done < n:
            env.reset(seed=0)
            for a in recorded[: n - done]:
                _, _, terminated, truncated, _ = env.step(a)
                if truncated:
                    env.reset()
            done += min(n - done, len(recorded))
        return n

    return run


GAIT_KWARGS = {"thrust_phases": "gait", "thrusters": "pair"}


def vector_env_walking(num_envs: int, **kwargs):
    """The vector env replaying recorded default-law actions from `reset(seed=0)` (in single
    support, with ``thrust_phases="gait"``, the law's thrusters-off)."""
    envs = gym.make_vec(thruster_biped.ENV_ID, num_envs=num_envs, **kwargs)
    envs.reset(seed=0)
    recorded = []
    for _ in range(RECORDED_STEPS):
        a = envs.unwrapped._sim.default_law_actions().astype(np.float32)
        recorded.append(a)
        _, _, terminated, _, _ = envs.step(a)
        if terminated.any():
            raise RuntimeError("the default law should walk every episode of the benchmark")

    def run(n: int) -> int:
        done = 0
        while done < n:
            envs.reset(seed=0)
            for a in recorded[: n - done]:
                envs.step(a)
            done += min(n - done, len(recorded))
        return n * num_envs

    return run


def vector_env_random(num_envs: int, center: float = -0.1, spread: float = 0.2, **kwargs):
    """The vector env under open-loop actions uniform in [center - spread, center + spread]."""
    envs = gym.make_vec(thruster_biped.ENV_ID, num_envs=num_envs, **kwargs)
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    shape = (num_envs, envs.single_action_space.shape[0])
    actions = [(center + spread * rng.uniform(-1, 1, shape)).astype(np.float32) for _ in range(64)]

    def run(n: int) -> int:
        for k in range(n):
            envs.step(actions[k % 64])
        return n * num_envs

    return run


#: The paper-channel training recipe's action map: corrections around the default thrust law
#: (whose root finding runs once a window, timed here) and the built-in hip torques.
RESIDUAL_KWARGS = {"action_mode": "full", "residual": thruster_biped.Residual()}


def thruster_action(rng, env):
    return np.array([-0.1 + 0.2 * rng.uniform(-1, 1)], np.float32)


def hopper_action(rng, env):
    return rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=3.0, help="length of one timed run [s] (default 3)")
    parser.add_argument("--repeats", type=int, default=5, help="timed runs per figure; the median is kept (default 5)")
    parser.add_argument("--json", type=Path, help="also write the results bundle to this file")
    parser.add_argument("--gait", action="store_true", help='also the vector env with thrust_phases="gait", thrusters="pair"')
    args = parser.parse_args()

    rows = []
    hopper = timed(single_env("Hopper-v5", hopper_action), args.seconds, args.repeats)
    rows.append(("Hopper-v5, single env (random actions)", hopper, hopper))
    rows.append((
        "ThrusterBiped-v0, single env",
        timed(single_env_walking(), args.seconds, args.repeats),
        timed(single_env(thruster_biped.ENV_ID, thruster_action), args.seconds, args.repeats),
    ))
    for n in (1, 64, 256):
        rows.append((
            f"ThrusterBiped-v0, native vector env, {n} envs",
            timed(vector_env_walking(n), args.seconds, args.repeats),
            timed(vector_env_random(n), args.seconds, args.repeats),
        ))
    for n in (64, 256):
        rows.append((
            f'ThrusterBiped-v0 action_mode="full", residual=Residual(), native vector env, {n} envs',
            # Zero corrections: the default law itself, which walks; 0.1: about an untrained policy's.
            timed(vector_env_random(n, 0.0, 0.0, **RESIDUAL_KWARGS), args.seconds, args.repeats),
            timed(vector_env_random(n, 0.0, 0.1, **RESIDUAL_KWARGS), args.seconds, args.repeats),
        ))
    if args.gait:
        for n in (64, 256):
            rows.append((
                f'ThrusterBiped-v0 thrust_phases="gait", thrusters="pair", native vector env, {n} envs',
                timed(vector_env_walking(n, **GAIT_KWARGS), args.seconds, args.repeats),
                timed(vector_env_random(n, **GAIT_KWARGS), args.seconds, args.repeats),
            ))

    from thruster_biped.train import bundle

    data = dict(study="env-speed", command="python scripts/bench_env_speed.py --seconds "
                f"{args.seconds:g} --repeats {args.repeats}" + (" --gait" if args.gait else ""),
                provenance=bundle.provenance(), seconds=args.seconds, repeats=args.repeats,
                rows=[dict(env=name, walking=walking, random=random) for name, walking, random in rows])
    lines = ["| env | walking: env steps / s | vs Hopper-v5 | random actions: env steps / s | vs Hopper-v5 |",
             "|---|---|---|---|---|"]
    for name, walking, random in rows:
        lines.append(f"| {name} | {walking:,.0f} | {walking / hopper:.1f}x | {random:,.0f} | {random / hopper:.1f}x |")
    print("\n".join(lines))
    if args.json:
        bundle.write(args.json, data)


if __name__ == "__main__":
    main()
