"""What a push does in single support, and what constant thrust there can do against it
(docs/notebook.md, "Thrust through the whole gait"):

    python scripts/gait_thrust_probe.py [--seeds 20] [--policy runs/main/gait/seed3/final_model.zip]

With ``thrusters="pair"``, ``thrust_phases="gait"`` and residual actions (the default thrust law in
the window, a zero action leaving the thrusters off in single support):

1. the stance force in the steps around the first push of seed 100 (0.04 N s pushes): the force
   jumps within the step of the push;
2. success over ``--seeds`` seeds (100, 101, ...) of 20 gait steps under pushes of 0.04 N s, and
   the mean hip speed against the nominal gait's, for constant single-support thrusts per thruster;
3. with ``--policy`` (a train/train.py checkpoint or a benchmark baseline name), what it does in one episode under 0.06 N s
   pushes (held-out seed 10003): its mean thrust per thruster in single support and in the window,
   the stance normal force and the largest ``|T| / N`` in single support.
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

import thruster_biped

KWARGS = dict(thrust_phases="gait", thrusters="pair", residual=thruster_biped.Residual(), push_probability=1.0, push_impulse=0.04)


def push_response(seed: int = 100) -> None:
    env = thruster_biped.ThrusterBipedEnv(**KWARGS)
    env.reset(seed=seed)
    rows, pushed = [], False
    while True:
        _, _, terminated, truncated, info = env.step(np.zeros(2, np.float32))
        rows.append((info["time"], info["stance_force"].copy(), info["min_friction_margin"]))
        pushed |= info["push"] != 0.0
        if terminated or truncated:
            break
    print(f"seed {seed}: {info.get('termination_reason')} after {info['gait_steps']} gait steps; the last steps "
          "(time [s], stance force (tangential, normal) [N], friction margin [N]):")
    for t, force, margin in rows[-3:]:
        print(f"  {t:.4f}  ({force[0]:+.2f}, {force[1]:.2f})  {margin:+.2f}")


def constant_thrust(levels: tuple[float, float], seeds: int) -> tuple[float, float, dict[str, int]]:
    """Success, speed over nominal and failures with `levels` [N] on the two thrusters in single support."""
    env = thruster_biped.ThrusterBipedEnv(**KWARGS)
    scale = env.config["residual"]["thrust_scale"]
    ss_action = np.array(levels, np.float32) / scale
    ok, speeds, failures = 0, [], {}
    for seed in range(100, 100 + seeds):
        obs, _ = env.reset(seed=seed)
        while True:
            action = ss_action if obs[6] == 0 else np.zeros(2, np.float32)  # obs[6] = 0: single support
            obs, _, terminated, truncated, info = env.step(action)
            if info["step_completed"]:
                speeds.append(info["gait_step_speed"])
            if terminated:
                reason = str(info["termination_reason"])
                failures[reason] = failures.get(reason, 0) + 1
                break
            if truncated:
                ok += 1
                break
    speed = float(np.mean(speeds)) / env.nominal_speed if speeds else float("nan")
    return ok / seeds, speed, failures


def policy_behaviour(path: str, seed: int = 10003, impulse: float = 0.06) -> None:
    from thruster_biped.train.benchmark import make_policy, policy_env_kwargs

    env = thruster_biped.ThrusterBipedEnv(reset_noise_scale=0.05, push_probability=1.0, push_impulse=impulse, **policy_env_kwargs(path))
    policy = make_policy(path, env)
    obs, _ = env.reset(seed=seed)
    single, window, forces = [], [], []
    while True:
        in_single_support = obs[6] == 0
        action, _ = policy.predict(obs[None], deterministic=True)
        obs, _, terminated, truncated, info = env.step(action[0])
        (single if in_single_support else window).append(info["thrust"].copy())
        if in_single_support:
            forces.append(info["stance_force"].copy())
        if terminated or truncated:
            break
    f = np.array(forces)
    print(f"\n{path}, seed {seed}, pushes {impulse} N s: {info.get('termination_reason') or 'walked'} "
          f"{info['gait_steps']} gait steps")
    print(f"  mean thrust [N] in single support {np.round(np.mean(single, axis=0), 2)}, max {np.round(np.max(single, axis=0), 1)}; "
          f"in the window {np.round(np.mean(window, axis=0), 1)}")
    print(f"  single support: stance normal force {f[:, 1].min():.2f}-{f[:, 1].max():.2f} N, largest |T|/N {np.max(np.abs(f[:, 0]) / f[:, 1]):.3f}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, default=20, help="seeds per constant thrust (default: 20)")
    p.add_argument("--policy", help="also describe what this policy does: a train/train.py checkpoint or a benchmark "
                   "baseline name (nmpc-full:thrusters=pair,thrust_phases=gait)")
    args = p.parse_args()
    if args.policy:
        policy_behaviour(args.policy)
    push_response()
    print("\nconstant single-support thrust (thruster 0, thruster 1) [N]: success, speed / nominal, failures")
    grid = list(itertools.product([0.0, 1.0, 3.0, 6.0, 10.0], repeat=2))
    grid += [(f * (1 - r), f * r) for f in (13.0, 20.0, 30.0, 45.0) for r in (0.65, 0.75, 0.85)]
    for levels in grid:
        success, speed, failures = constant_thrust(levels, args.seeds)
        print(f"  ({levels[0]:5.1f}, {levels[1]:5.1f}): {success:.2f}  {speed:.3f}  {failures}", flush=True)


if __name__ == "__main__":
    main()
