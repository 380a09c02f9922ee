"""The expert, its distilled networks and their PPO fine-tunings side by side: each training seed
distilled from the NMPC (train/distill.py), then fine-tuned with PPO from the distilled weights and
frozen statistics (train/train.py ``--resume --freeze-normalization``), every policy benchmarked on
the same held-out seeds, with the time each took to train; with ``--scenarios``, also every
policy's success under the robustness scenarios named (train/benchmark.py's ``--scenario`` names
and ``NAME=VALUE`` points) on the same held-out seeds.

The fine-tuning (its defaults, chosen by measurement: docs/training.md) trains under the mismatch
scenario's plants, which the expert's labels never saw, with a behaviour-cloning term on the
distillation's labelled states (train.py ``--bc``) that holds the policy near its expert on the
nominal gait: PPO alone, whose gradient at the distilled network's precision is mostly noise,
undoes much of the distillation in its first update. ``--fine-tune-bc none`` fine-tunes by PPO
alone.

    python train/distill_study.py --seeds 3 --json results/distillation.json

The table (the IQM over training seeds with 95 % stratified-bootstrap intervals, rliable's, and
every seed) is generated into docs/training.md by scripts/make_docs.py from the committed bundle.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from thruster_biped.env import valid_keywords
from thruster_biped.train import benchmark, bundle, distill, training
from thruster_biped.train.behaviour_cloning import BehaviourCloning, data_path
from thruster_biped.train.scenarios import TRAINING

#: What each row records of train/benchmark.py's result.
FIELDS = ("success_rate", "mean_invariance", "speed", "speed_error", "cost_of_transport", "min_friction_margin",
          "latency_single_ms", "shielded_fraction")
#: The fine-tuning's defaults (docs/training.md, "Distillation"): the mismatch scenario's plants,
#: and a behaviour-cloning term of weight 10 that barely decays over the fine-tuning's steps.
FINE_TUNE_SCENARIO = "mismatch"
FINE_TUNE_BC = "weight=10,half_life=1000000"
#: The summarised fields (IQM and interval over training seeds).
SUMMARISED = ("mean_invariance", "speed", "cost_of_transport", "latency_single_ms")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--expert", default="nmpc-full-impact", help="the NMPC distilled (default: nmpc-full-impact)")
    p.add_argument("--seeds", type=int, default=3, help="training seeds, from 0 (default: 3)")
    p.add_argument("--fine-tune-steps", type=int, default=200_000, help="PPO env steps of each fine-tuning (default: 200000)")
    p.add_argument("--fine-tune-learning-rate", type=float, default=3e-5,
                   help="PPO's learning rate in the fine-tuning (default: 3e-5)")
    p.add_argument("--fine-tune-scenario", choices=list(TRAINING), default=FINE_TUNE_SCENARIO,
                   help=f"the conditions the fine-tuning trains under: train.py's --scenario (default: {FINE_TUNE_SCENARIO})")
    p.add_argument("--fine-tune-env", action="append", default=[], metavar="KEY=VALUE",
                   help="an env keyword of the fine-tuning only, as train.py's --env (repeatable; e.g. the reward's "
                        "thrust_weight=0.4); the benchmark reads only the channels from a run (default: none)")
    p.add_argument("--fine-tune-bc", default=FINE_TUNE_BC, metavar="weight=W[,half_life=STEPS] | none",
                   help="the behaviour-cloning term in the fine-tuning, on the distillation's labelled states: train.py's "
                        f"--bc with each distilled model's data; none: PPO alone (default: {FINE_TUNE_BC})")
    p.add_argument("--held-out-seeds", type=int, default=50,
                   help=f"held-out seeds from {benchmark.HELD_OUT_SEED_BASE} (default: 50)")
    p.add_argument("--gait-steps", type=int, default=20, help="gait steps per episode (default: 20)")
    p.add_argument("--bootstrap-reps", type=int, default=10_000, help="bootstrap resamples of the intervals (default: 10000)")
    p.add_argument("--scenarios", nargs="*", default=[], metavar="SCENARIO",
                   help="robustness scenarios every policy is also evaluated under, by train/benchmark.py's --scenario "
                        "names (NAME=VALUE for one point of a sweep) (default: none)")
    p.add_argument("--distill-args", default="", metavar="'ARGS'",
                   help="more train/distill.py options, as one string (e.g. '--rounds 1 --expert-steps 2048')")
    p.add_argument("--json", type=Path, default=None, help="also write the results bundle to this file")
    args = p.parse_args(argv)
    args.scenario_points = benchmark.scenario_points(args.scenarios) if args.scenarios else []
    if args.seeds < 1 or args.held_out_seeds < 1 or args.fine_tune_steps < 1:
        p.error("--seeds, --held-out-seeds and --fine-tune-steps must be at least 1")
    for item in args.fine_tune_env:  # refused now, not after the first distillation
        try:
            key, _ = training.env_override(item)
        except ValueError as e:
            p.error(f"--fine-tune-env {e}")
        if key not in valid_keywords():
            p.error(f"--fine-tune-env: {key!r} is not an env keyword; valid ones: {', '.join(valid_keywords())}")
    if args.fine_tune_bc == "none":
        args.fine_tune_bc = None
    if args.fine_tune_bc is not None:
        try:  # the term's options, checked before any training
            BehaviourCloning.parse_options(args.fine_tune_bc)
        except ValueError as e:
            p.error(f"--fine-tune-bc: {e}")
    return args


def _row(policy: str, role: str, seed: int | None, seconds: float | None, args: argparse.Namespace) -> dict[str, Any]:
    r = benchmark.evaluate(policy, args.held_out_seeds, args.gait_steps)
    under = [benchmark.evaluate(policy, args.held_out_seeds, args.gait_steps, env_kwargs=point.env_kwargs,
                                time_single_call=False, scenario=sc.name, value=point.value)
             for sc in args.scenario_points for point in sc.points]
    scenarios = [dict(scenario=u.scenario, value=u.value, success_rate=u.success_rate, failures=u.failures) for u in under]
    return dict(role=role, seed=seed, train_seconds=seconds, **{f: getattr(r, f) for f in FIELDS}, scenarios=scenarios)


def summarize(rows: list[dict[str, Any]], reps: int) -> list[dict[str, Any]]:
    """Per role: the IQM of each summarised field over training seeds with its 95 % interval, the
    worst seed's success and the median training time."""
    from thruster_biped.train.sweep.statistics import _bootstrap

    out = []
    for role in dict.fromkeys(r["role"] for r in rows):
        mine = [r for r in rows if r["role"] == role]
        scores = np.array([[r[f] for f in SUMMARISED] for r in mine], float)
        point, low, high = _bootstrap(scores, reps, seed=0)
        n = len(SUMMARISED)  # _bootstrap returns the medians, then the IQMs
        seconds = [r["train_seconds"] for r in mine if r["train_seconds"] is not None]
        out.append(dict(role=role, seeds=len(mine), worst_success=min(r["success_rate"] for r in mine),
                        train_seconds=float(np.median(seconds)) if seconds else None,
                        **{f: dict(iqm=float(point[n + i]), low=float(low[n + i]), high=float(high[n + i]))
                           for i, f in enumerate(SUMMARISED)}))
    return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = parse_args(argv)
    started = time.perf_counter()
    rows = [_row(args.expert, "expert", None, None, args)]
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(args.seeds):
            out = Path(tmp) / f"seed{seed}"
            print(f"-- seed {seed}: distilling {args.expert}", flush=True)
            distilled = distill.main(["--expert", args.expert, "--seed", str(seed), "--out", str(out / "distilled"),
                                      *args.distill_args.split()])
            record = bundle.read(out / "distilled" / "run.json")
            rows.append(_row(str(distilled), "distilled", seed, record["distill"]["seconds"], args))
            print(f"-- seed {seed}: fine-tuning with PPO, {args.fine_tune_steps} env steps", flush=True)
            bc = [] if args.fine_tune_bc is None else ["--bc", f"{data_path(distilled)},{args.fine_tune_bc}"]
            tuned = training.train(training.parse_args([
                "--resume", str(distilled), "--no-residual-actions", "--freeze-normalization", "--seed", str(seed),
                "--action-mode", record["action_mode"], "--thrusters", record["thrusters"],
                "--thrust-phases", record["thrust_phases"], *[a for item in record["env_overrides"] for a in ("--env", item)],
                *[a for item in args.fine_tune_env for a in ("--env", item)], "--scenario", args.fine_tune_scenario,
                "--learning-rate", str(args.fine_tune_learning_rate), "--timesteps", str(args.fine_tune_steps),
                "--max-gait-steps", str(record["max_gait_steps"]), "--reset-noise-scale", str(record["reset_noise_scale"]),
                "--out", str(out / "fine-tuned"), "--no-progress-bar", *bc]))
            seconds = record["distill"]["seconds"] + bundle.read(out / "fine-tuned" / "run.json")["train_seconds"]
            rows.append(_row(str(tuned), "fine-tuned", seed, seconds, args))
            for r in rows[-2:]:
                print(f"   {r['role']}: success {r['success_rate']:.2f}, error {r['mean_invariance']:.4f}, speed "
                      f"{r['speed']:.3f} m/s, CoT {r['cost_of_transport']:.2f}, {r['train_seconds']:.0f} s", flush=True)
    for r in rows:  # the temporary checkpoints' paths mean nothing once they are gone
        r["policy"] = args.expert if r["role"] == "expert" else f"{r['role']} seed {r['seed']}"
    command = "python train/distill_study.py " + shlex.join(argv if argv is not None else sys.argv[1:])
    data = dict(study="distillation", command=command.strip(), provenance=bundle.provenance(),
                settings=dict(expert=args.expert, seeds=args.seeds, fine_tune_steps=args.fine_tune_steps,
                              fine_tune_learning_rate=args.fine_tune_learning_rate,
                              fine_tune_scenario=args.fine_tune_scenario, fine_tune_env=args.fine_tune_env,
                              fine_tune_bc=args.fine_tune_bc,
                              held_out_seeds=args.held_out_seeds,
                              held_out_seed_base=benchmark.HELD_OUT_SEED_BASE, gait_steps=args.gait_steps, distill_args=args.distill_args,
                              bootstrap_reps=args.bootstrap_reps, scenarios=args.scenarios),
                wall_seconds=dict(total=time.perf_counter() - started), rows=rows,
                summary=summarize(rows, args.bootstrap_reps))
    if args.json:
        bundle.write(args.json, data)
    return data


if __name__ == "__main__":
    main()
