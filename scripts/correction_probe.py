"""Where a residual policy's corrections spend friction (docs/notebook.md, "Where the mismatch
slips happen"):

    python scripts/correction_probe.py runs/main/robust-gait/seed4/final_model.zip --seed 10021 --scenario mismatch

Runs the checkpoint (a train/train.py run with residual actions) in one episode of the benchmark's
conditions (reset noise 0.05, the scenario point's keywords, the policy's own channels) until it
ends. For each of the last ``--steps`` control intervals it replays the interval from the same
snapshot three ways: the policy's action, a zero action (the reference: the stance guard in
single support, the window's default law or NMPC) and the policy's action with its thrust entries
at -1. It prints each one's applied thrust, the stance foot's ``|T| / N`` at the interval's end,
the normal force, whether the shield overrode it and the termination, if any. The episode's seed
fixes its plant (the domain-randomisation draws) and its start, as in the benchmark. With
``--window-starts`` it also prints, at the first interval of every DS window, the policy's action
and the stance foot's ``|T| / N`` at that interval's end.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import thruster_biped

from thruster_biped.train.benchmark import LearnedPolicy
from thruster_biped.train.scenarios import SCENARIOS


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("policy", type=Path, help="a train/train.py checkpoint with residual actions")
    p.add_argument("--seed", type=int, default=10_021, help="the episode's seed (default: 10021, a benchmark seed)")
    p.add_argument("--scenario", default="mismatch", help="scenario of train/scenarios.py (default: mismatch)")
    p.add_argument("--value", type=float, default=None, help="the point on a sweep's axis (default: its first)")
    p.add_argument("--steps", type=int, default=3, help="intervals before the end to replay (default: 3)")
    p.add_argument("--max-steps", type=int, default=20_000, help="longest episode (default: 20000 intervals)")
    p.add_argument("--window-starts", action="store_true", help="print the action and |T|/N at every window's first interval")
    args = p.parse_args(argv)
    if args.scenario not in SCENARIOS:
        raise SystemExit(f"unknown scenario {args.scenario!r}; valid: {', '.join(SCENARIOS)}")
    points = SCENARIOS[args.scenario].points
    point = next((pt for pt in points if args.value is None or pt.value == args.value), None)
    if point is None:
        raise SystemExit(f"{args.scenario} has no point {args.value}; valid: {', '.join(f'{pt.value:g}' for pt in points)}")
    policy = LearnedPolicy(args.policy)
    if policy.env_kwargs.get("residual") is None:
        raise SystemExit(f"{args.policy}: not a residual policy (its run.json has no residual option)")
    env = thruster_biped.ThrusterBipedVectorEnv(num_envs=1, max_gait_steps=20, reset_noise_scale=0.05,
                                                **point.env_kwargs, **policy.env_kwargs)
    obs, _ = env.reset(seed=args.seed)
    snapshots = []
    was_in_window = False
    for t in range(args.max_steps):
        snapshots.append((env.get_state(), obs.copy()))
        snapshots = snapshots[-args.steps:]
        action, _ = policy.predict(obs, deterministic=True)
        in_window = bool(obs[0, 6] > 0)  # time left in the window; 0 in single support
        window_start, was_in_window = in_window and not was_in_window, in_window
        obs, _, term, trunc, info = env.step(np.asarray(action, np.float32))
        if args.window_starts and window_start:
            tangential, normal = info["stance_force"][0]
            print(f"window start at interval {t}: action {np.round(action[0], 2)}  |T|/N {abs(tangential) / max(normal, 1e-9):.3f}")
        if term[0] or trunc[0]:
            end = info["termination_reason"][0] if term[0] else "truncated"
            print(f"episode of seed {args.seed} ({args.scenario} {point.value:g}) ended at interval {t}: {end}, "
                  f"{info['gait_steps'][0]} gait steps")
            break
    else:
        print(f"episode of seed {args.seed} still running after {args.max_steps} intervals")
    first = t - len(snapshots) + 1
    for k, (saved, seen) in enumerate(snapshots):
        phase = "single support" if seen[0, 6] == 0 else "window"
        print(f"-- interval {first + k} ({phase})")
        action, _ = policy.predict(seen, deterministic=True)
        action = np.asarray(action, np.float32)
        less_thrust = action.copy()
        less_thrust[:, :len(info["thrust"][0])] = -1.0
        for label, a in (("policy", action), ("zero (reference)", np.zeros_like(action)), ("thrust entries -1", less_thrust)):
            env.set_state(saved)
            _, _, term, _, out = env.step(a)
            tangential, normal = out["stance_force"][0]
            ended = f"  {out['termination_reason'][0]}" if term[0] else ""
            print(f"  {label:18} action {np.round(a[0], 2)}  thrust {np.round(out['thrust'][0], 2)} N  "
                  f"|T|/N {abs(tangential) / max(normal, 1e-9):.3f}  N {normal:.1f} N  shielded {bool(out['shielded'][0])}{ended}")


if __name__ == "__main__":
    main()
