"""Seeded sweeps of learned policies on Ray Tune, summarised with interquartile means and
stratified-bootstrap intervals over training seeds (Agarwal et al. 2021, the ``rliable`` package).

A grid of trials over algorithm, action channels, reference (residual actions around the built-in
reference, or absolute inputs), training scenario and training seed. Each learned trial trains with
train/train.py's ``train`` and benchmarks its final model on the held-out seeds with
train/benchmark.py's ``evaluate``; each baseline (by default the window-only NMPC of every channel
set in the grid) is one more trial that only benchmarks. Trials are Ray Tune trials: on a local Ray
started here by default, on an existing Ray cluster with ``--address``.

    python train/sweep.py --smoke                                    # 2 learned trials + the NMPC, about a minute
    python train/sweep.py --algos ppo sac --channels full thrust --seeds 5 --out runs/sweep
    python train/sweep.py --address 10.0.0.1:6379 --storage /shared/sweeps ...   # an existing cluster
    python train/sweep.py --simulate-nodes 2 ...                     # two Ray nodes on this machine

Resources: every trial reserves ``--cpus-per-trial`` CPUs (default 1); its native vector env's rayon
pool gets that many threads (``RAYON_NUM_THREADS``, set before the extension's first parallel call)
and torch one thread (train.py's ``--torch-threads 1``).

Statistics: one trial is one training seed; its score per metric is the benchmark's aggregate over
the held-out seeds. Per configuration and metric: the median and the IQM (25 % trimmed mean) over
training seeds with 95 % stratified-bootstrap percentile intervals, and the probability that a
learned configuration's seed improves on each baseline of its channels (P(X > Y) of rliable, the
Mann-Whitney statistic, lower being better for the invariance error, |speed error| and the cost of
transport), with its 95 % interval. A baseline is deterministic (no training seed), so its score is
one value, a point mass; a learned seed that ties it counts one half.

Outputs in ``--out``: ``summary.txt`` (the table), ``summary.csv``, ``summary.json``,
``summary.png``, ``trials.csv`` (one row per trial: status, node, times, every benchmark figure) and
``sweep.json`` (the grid and each run's wall time). Each trial's folder ``trials/<name>/`` (under
``--storage``, by default ``--out``) keeps ``run/`` (final model, checkpoints with their
normalisation statistics, TensorBoard logs ``run/tb``, run.json, ``run/benchmark/``) and Ray's
``error.txt`` for a failed trial. A failed trial is reported and the others go on. Rerunning the
same command resumes an interrupted sweep: finished trials are kept, unfinished ones rerun
(failed ones too with ``--retry-failed``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from thruster_biped.train.scenarios import SCENARIOS, TRAINING
from thruster_biped.train.sweep.grid import ALGOS, BASELINES, CHANNELS, REFERENCES, parse_timesteps, trial_specs
from thruster_biped.train.sweep.ray_runner import run_sweep


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    g = p.add_argument_group("the grid")
    g.add_argument("--algos", nargs="+", choices=ALGOS, default=["ppo"], help="algorithms (default: ppo)")
    g.add_argument("--channels", nargs="+", choices=CHANNELS, default=["full"],
                   help="action channels: full (thrust and hip torques, the paper's) and/or thrust (default: full)")
    g.add_argument("--reference", nargs="+", choices=REFERENCES, default=["residual"],
                   help="actions as corrections around the built-in reference (residual) or absolute inputs "
                        "(default: residual)")
    g.add_argument("--scenarios", nargs="+", choices=sorted(TRAINING), default=["nominal"],
                   help="training scenarios of train/scenarios.py (default: nominal)")
    g.add_argument("--seeds", type=int, default=5, help="training seeds per configuration (default: 5)")
    g.add_argument("--first-seed", type=int, default=0, help="first training seed (default: 0)")
    g.add_argument("--timesteps", nargs="+", default=["600000"], metavar="N|ALGO=N",
                   help="env steps per training, for every algorithm or per algorithm (e.g. 600000 sac=300000; "
                        "default: 600000)")
    g.add_argument("--num-envs", type=int, default=None,
                   help="sub-environments of each training's vector env (default: train/train.py's)")
    g.add_argument("--train-args", default="", metavar="'ARGS'",
                   help="more train/train.py options for every learned trial, as one string (e.g. '--n-steps 128')")
    g.add_argument("--baselines", nargs="*", choices=sorted(BASELINES), default=None,
                   help="baselines benchmarked once each (default: the window-only NMPC of each channel set: "
                        "nmpc-full, nmpc)")
    e = p.add_argument_group("the benchmark (train/benchmark.py)")
    e.add_argument("--eval-seeds", type=int, default=50, help="held-out seeds, one episode each (default: 50)")
    e.add_argument("--eval-gait-steps", type=int, default=20, help="gait steps an episode must reach (default: 20)")
    e.add_argument("--eval-seed-base", type=int, default=10_000, help="first held-out seed (default: 10000)")
    e.add_argument("--eval-scenario", default="nominal",
                   choices=sorted(n for n, s in SCENARIOS.items() if len(s.points) == 1),
                   help="plain scenario to benchmark under (default: nominal)")
    r = p.add_argument_group("Ray")
    r.add_argument("--address", default=None,
                   help="an existing Ray cluster (ray start's address, or 'auto'); default: a local Ray started here")
    r.add_argument("--simulate-nodes", type=int, default=0, metavar="N",
                   help="start N Ray nodes on this machine (Ray's cluster_utils) and split --num-cpus among them")
    r.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray (default: all)")
    r.add_argument("--cpus-per-trial", type=int, default=1, help="CPUs each trial reserves (default: 1)")
    r.add_argument("--max-concurrent", type=int, default=None, help="trials at once at most (default: as CPUs allow)")
    r.add_argument("--object-store-mb", type=int, default=256, help="object store of a local Ray [MiB] (default: 256)")
    r.add_argument("--storage", default=None,
                   help="where Ray keeps the trials and the experiment state (default: --out); on a multi-node "
                        "cluster a folder every node sees, or a URI such as s3://bucket/path")
    r.add_argument("--name", default="trials", help="experiment name, the trials' folder in the storage (default: trials)")
    r.add_argument("--retry-failed", action="store_true", help="when resuming, rerun the failed trials too")
    s = p.add_argument_group("summary")
    s.add_argument("--bootstrap-reps", type=int, default=50_000, help="bootstrap resamples of the intervals (default: 50000)")
    s.add_argument("--improvement-reps", type=int, default=2_000,
                   help="bootstrap resamples of the probabilities of improvement (default: 2000)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: runs/sweep, runs/sweep-smoke with --smoke)")
    p.add_argument("--smoke", action="store_true",
                   help="a 2-trial sweep (PPO, full channels, seeds 0 and 1, 4096 steps) and the NMPC on 4 seeds "
                        "x 3 gait steps, in about a minute")
    args = p.parse_args(argv)
    if args.smoke:
        args.algos, args.channels, args.reference, args.scenarios = ["ppo"], ["full"], ["residual"], ["nominal"]
        args.seeds, args.first_seed, args.timesteps, args.num_envs = 2, 0, ["4096"], 4
        args.train_args = args.train_args or "--n-steps 256 --batch-size 256 --checkpoint-every 2048 --max-gait-steps 5"
        args.eval_seeds, args.eval_gait_steps = 4, 3
        args.bootstrap_reps, args.improvement_reps = 2_000, 500
    args.out = args.out or Path("runs/sweep-smoke" if args.smoke else "runs/sweep")
    for name in ("seeds", "eval_seeds", "eval_gait_steps", "cpus_per_trial", "bootstrap_reps",
                 "improvement_reps", "object_store_mb"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be at least 1, got {getattr(args, name)}")
    if args.num_envs is not None and args.num_envs < 1:
        p.error(f"--num-envs must be at least 1, got {args.num_envs}")
    for name in ("first_seed", "eval_seed_base", "simulate_nodes"):
        if getattr(args, name) < 0:
            p.error(f"--{name.replace('_', '-')} must be non-negative, got {getattr(args, name)}")
    if args.max_concurrent is not None and args.max_concurrent < 1:
        p.error(f"--max-concurrent must be at least 1, got {args.max_concurrent}")
    if args.num_cpus is not None and args.num_cpus < args.cpus_per_trial:
        p.error(f"--num-cpus {args.num_cpus} is below --cpus-per-trial {args.cpus_per_trial}")
    if args.address and args.simulate_nodes:
        p.error("--address and --simulate-nodes exclude each other")
    if args.simulate_nodes == 1:
        p.error("--simulate-nodes needs at least 2 nodes (1 is the local Ray, the default)")
    try:
        parse_timesteps(args.timesteps)
    except SystemExit as err:
        p.error(str(err))
    return args


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = parse_args(argv)
    try:
        import ray  # noqa: F401
        import rliable  # noqa: F401
    except ImportError as e:
        raise SystemExit(f"train/sweep.py needs Ray Tune and rliable: pip install 'thruster-biped[sweep]' ({e})") from None
    trial_specs(args)  # bad grid options fail here, before Ray starts
    summary = run_sweep(args)
    if summary["unfinished"]:
        print("the sweep was interrupted: rerun the same command to resume it", file=sys.stderr)
        raise SystemExit(130)
    return summary


if __name__ == "__main__":
    main()
