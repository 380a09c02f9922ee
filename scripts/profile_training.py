"""Where the time of train/train.py's PPO recipe goes: one training under cProfile, its time split
into the simulator's step, the SB3 wrappers around it (VecNormalize, VecMonitor, the adapter),
the policy's forward pass while collecting rollouts, PPO's update (the minibatch epochs),
TensorBoard logging and checkpoints.

    python scripts/profile_training.py --timesteps 100000 --json results/training-profile.json

``--json`` writes a results bundle (train/bundle.py); scripts/make_docs.py turns the committed one
into docs/benchmarks.md's table. The profiler's own overhead inflates Python-heavy parts a little;
the shares, not the seconds, are what to compare.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import tempfile
import time
from pathlib import Path



#: The parts measured: (name, what, (file suffix, function name) of the function whose cumulative time it is).
PARTS = (
    ("learn", "model.learn, everything below", ("on_policy_algorithm.py", "learn")),
    ("rollouts", "collecting rollouts", ("on_policy_algorithm.py", "collect_rollouts")),
    ("env step", "the env step through the SB3 wrappers", ("base_vec_env.py", "step")),
    ("simulator", "the native vector env's step (Rust)", ("~", "<method 'step' of 'thruster_biped._core.VecSimulator' objects>")),
    ("policy forward", "the policy's forward pass in the rollouts", ("policies.py", "forward")),
    ("update", "PPO's update: the minibatch epochs", ("ppo.py", "train")),
    ("logging", "SB3's logger (TensorBoard)", ("logger.py", "dump")),
    ("model saves", "saving the model: the checkpoints and the final one", ("base_class.py", "save")),
    ("statistics saves", "saving VecNormalize's statistics", ("vec_normalize.py", "save")),
)


def cumulative(stats: pstats.Stats, suffix: str, name: str) -> float:
    total = 0.0
    for (filename, _, function), (_, _, _, cum, _) in stats.stats.items():  # type: ignore[attr-defined]
        if function == name and filename.endswith(suffix):
            total += cum
    return total


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--timesteps", type=int, default=100_000, help="env steps to train (default: 100000)")
    p.add_argument("--json", type=Path, default=None, help="also write the results bundle to this file")
    args = p.parse_args(argv)
    from thruster_biped.train import bundle
    from thruster_biped.train import training as train
    from thruster_biped.train.curves import recipe_label

    with tempfile.TemporaryDirectory() as out:
        run = train.parse_args(["--timesteps", str(args.timesteps), "--out", out, "--no-progress-bar"])
        profiler = cProfile.Profile()
        t0 = time.perf_counter()
        profiler.runcall(train.train, run)
        wall = time.perf_counter() - t0
    stats = pstats.Stats(profiler)
    seconds = {name: cumulative(stats, *key) for name, _, key in PARTS}
    learn = seconds["learn"]
    rows = [dict(part=name, what=what, seconds=seconds[name], share=seconds[name] / learn) for name, what, _ in PARTS]
    wrappers = seconds["env step"] - seconds["simulator"]
    rows.insert(4, dict(part="wrappers", what="VecNormalize, VecMonitor and the adapter around the simulator",
                        seconds=wrappers, share=wrappers / learn))
    for r in rows:
        print(f"{r['part']:>15}  {r['seconds']:7.2f} s  {100 * r['share']:5.1f} %  {r['what']}")
    data = dict(study="training-profile", command=f"python scripts/profile_training.py --timesteps {args.timesteps}",
                provenance=bundle.provenance(), recipe=recipe_label(()), timesteps=args.timesteps, wall_seconds=dict(total=wall),
                env_steps_per_second=args.timesteps / learn, rows=rows)
    if args.json:
        bundle.write(args.json, data)
    return data


if __name__ == "__main__":
    main()
