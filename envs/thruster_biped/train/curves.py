"""Learning curves of PPO recipes in the paper's channels: the window-end error and the success on
validation seeds against the training's wall time, a few training seeds per recipe, so that a
recipe is judged by the time a user waits for a policy that walks well, not by env steps.

    python train/curves.py --seeds 3 --timesteps 600000 --json results/learning-curves.json

Each recipe trains ``--seeds`` seeds one after another (each with the whole machine: the vector
env's threads and the learner's one intra-op thread, torch's or XLA's), checkpointing every
``--checkpoint-every`` env steps with the wall time at which the checkpoint was taken (train.py's
``checkpoints/times.json``). Afterwards every checkpoint is evaluated on ``--eval-seeds`` validation
seeds (from 20000: never the benchmark's held-out seeds, 10000 on), and each seed's final model on
``--held-out-seeds`` of the benchmark's seeds. The bundle holds every point; scripts/make_docs.py
turns the committed one into docs/benchmarks.md's table and docs/figures/learning_curves.png.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from thruster_biped.train import bundle
from thruster_biped.train import training
from thruster_biped.train.benchmark import HELD_OUT_SEED_BASE

#: The recipes compared: train.py's flags of each (the shipped one is train.py's defaults).
RECIPES: dict[str, tuple[str, ...]] = {
    "previous": ("--num-envs", "16", "--n-steps", "256", "--batch-size", "256"),
    "shipped": (),
    "jax": ("--backend", "jax"),
}
#: Validation seeds of the curves (the selection's, train/select_policy.py), apart from the benchmark's.
VALIDATION_SEED_BASE = 20_000


def recipe_label(flags: tuple[str, ...]) -> str:
    """A recipe's rollout and update sizes and its learner, read from train.py's arguments."""
    a = training.parse_args(list(flags))
    learner = "" if a.backend == "torch" else ", on JAX (sbx)"
    return (f"{a.num_envs} envs x {a.n_steps} steps, minibatch {a.batch_size}, {a.n_epochs} epochs, "
            f"lr {a.learning_rate:g}{learner}")


def iqm(values: list[float]) -> float:
    """The interquartile mean: the mean of the middle half (a quarter cut from each end, rounded
    down, as scipy's ``trim_mean(x, 0.25)``; the plain mean of three values)."""
    v = np.sort(np.asarray(values, float))
    cut = len(v) // 4
    return float(v[cut:len(v) - cut].mean()) if len(v) else math.nan


def _evaluate(model: Path, seeds: int, seed_base: int, gait_steps: int) -> dict[str, float]:
    from thruster_biped.train.benchmark import evaluate

    r = evaluate(str(model), seeds, gait_steps, seed_base=seed_base, time_single_call=False)
    return dict(success_rate=r.success_rate, window_error=r.mean_invariance, speed=r.speed,
                cost_of_transport=r.cost_of_transport)


def run_recipe(name: str, seed: int, args: argparse.Namespace, out: Path) -> dict[str, Any]:
    """Trains one seed of a recipe and evaluates its checkpoints and its final model."""
    flags = [*RECIPES[name], "--seed", str(seed), "--timesteps", str(args.timesteps), "--checkpoint-every",
             str(args.checkpoint_every), "--out", str(out), "--no-progress-bar"]
    run = training.parse_args(flags)
    final = training.train(run)
    record = bundle.read(out / "run.json")
    times = bundle.read(out / "checkpoints" / "times.json")
    points = []
    for t in times:
        model = out / "checkpoints" / f"ppo_{t['timesteps']}_steps.zip"
        points.append(dict(timesteps=t["timesteps"], seconds=t["seconds"],
                           **_evaluate(model, args.eval_seeds, VALIDATION_SEED_BASE, args.gait_steps)))
    if not points or points[-1]["timesteps"] != record["total_timesteps"]:
        points.append(dict(timesteps=record["total_timesteps"], seconds=record["train_seconds"],
                           **_evaluate(final, args.eval_seeds, VALIDATION_SEED_BASE, args.gait_steps)))
    held_out = _evaluate(final, args.held_out_seeds, HELD_OUT_SEED_BASE, args.gait_steps)
    return dict(recipe=name, seed=seed, train_seconds=record["train_seconds"], timesteps=record["total_timesteps"],
                env_steps_per_second=record["total_timesteps"] / record["train_seconds"], curve=points, held_out=held_out)


def summarize(runs: list[dict[str, Any]], target: float) -> list[dict[str, Any]]:
    """Per recipe: its throughput, its final models on the held-out seeds (IQM over seeds), its
    curve's IQM at each checkpoint, and the time to the target: the first checkpoint at which every
    seed walks all its validation seeds and the seeds' IQM window-end error is at most ``target``
    (its wall time the median of the seeds'; None if no checkpoint gets there)."""
    out = []
    for name in RECIPES:
        mine = [r for r in runs if r["recipe"] == name]
        if not mine:
            continue
        steps = sorted({p["timesteps"] for r in mine for p in r["curve"]})
        curve = []
        for s in steps:
            at = [p for r in mine for p in r["curve"] if p["timesteps"] == s]
            if len(at) != len(mine):
                continue
            curve.append(dict(timesteps=s, seconds=float(np.median([p["seconds"] for p in at])),
                              window_error=iqm([p["window_error"] for p in at]),
                              success_rate=min(p["success_rate"] for p in at)))
        reached = next((c for c in curve if c["success_rate"] == 1.0 and c["window_error"] <= target), None)
        out.append(dict(
            recipe=name, label=recipe_label(RECIPES[name]), seeds=len(mine),
            env_steps_per_second=float(np.median([r["env_steps_per_second"] for r in mine])),
            train_seconds=float(np.median([r["train_seconds"] for r in mine])),
            held_out_window_error=iqm([r["held_out"]["window_error"] for r in mine]),
            held_out_success=min(r["held_out"]["success_rate"] for r in mine),
            held_out_speed=iqm([r["held_out"]["speed"] for r in mine]),
            curve=curve, target=target,
            time_to_target=None if reached is None else reached["seconds"],
            steps_to_target=None if reached is None else reached["timesteps"],
        ))
    return out


def plot(b: dict[str, Any], path: Path) -> Path:
    """Window-end error and success on the validation seeds against the training's wall time: each
    seed thin, the recipe's IQM thick, the target dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig, (ax_err, ax_ok) = plt.subplots(1, 2, figsize=(10, 3.8))
    for color, s in zip(colors, b["summary"]):
        for r in (r for r in b["runs"] if r["recipe"] == s["recipe"]):
            x = [p["seconds"] for p in r["curve"]]
            ax_err.plot(x, [p["window_error"] for p in r["curve"]], color=color, lw=0.7, alpha=0.45)
            ax_ok.plot(x, [p["success_rate"] for p in r["curve"]], color=color, lw=0.7, alpha=0.45)
        x = [c["seconds"] for c in s["curve"]]
        label = f"{s['recipe']}: {s['label']}"
        ax_err.plot(x, [c["window_error"] for c in s["curve"]], color=color, lw=2.2, label=label)
        ax_ok.plot(x, [c["success_rate"] for c in s["curve"]], color=color, lw=2.2, label=label)
    ax_err.axhline(b["settings"]["target"], ls="--", color="0.3", lw=1, label=f"target {b['settings']['target']:g} rad")
    ax_err.set_yscale("log")
    ax_err.set_ylabel("window-end error [rad], validation seeds")
    ax_ok.set_ylabel("success (thick: the worst seed)")
    ax_ok.set_ylim(-0.03, 1.03)
    for ax in (ax_err, ax_ok):
        ax.set_xlabel("training wall time [s], 2 cores")
        ax.grid(alpha=0.3)
    ax_err.legend(fontsize=7, loc="upper right")
    fig.suptitle(f"PPO in the paper's channels: {b['settings']['seeds']} training seeds per recipe "
                 f"(thin), IQM (thick)", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> dict[str, Any]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--recipes", nargs="+", choices=list(RECIPES), default=list(RECIPES), help="the recipes (default: all)")
    p.add_argument("--seeds", type=int, default=3, help="training seeds per recipe, from 0 (default: 3)")
    p.add_argument("--timesteps", type=int, default=600_000, help="env steps per training (default: 600000)")
    p.add_argument("--checkpoint-every", type=int, default=50_000, help="env steps between curve points (default: 50000)")
    p.add_argument("--eval-seeds", type=int, default=20, help="validation seeds per curve point (default: 20)")
    p.add_argument("--held-out-seeds", type=int, default=50, help="held-out seeds of each final model (default: 50)")
    p.add_argument("--gait-steps", type=int, default=20, help="gait steps per evaluation episode (default: 20)")
    p.add_argument("--target", type=float, default=0.0068, help="window-end error of the time to target [rad] (default: 0.0068)")
    p.add_argument("--json", type=Path, default=None, help="also write the results bundle to this file")
    p.add_argument("--plot", type=Path, default=None, help="also draw the figure to this file")
    args = p.parse_args(argv)
    started = time.perf_counter()
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.recipes:
            for seed in range(args.seeds):
                print(f"-- {name} ({recipe_label(RECIPES[name])}), seed {seed}", flush=True)
                runs.append(run_recipe(name, seed, args, Path(tmp) / f"{name}-seed{seed}"))
                r = runs[-1]
                print(f"   {r['train_seconds']:.0f} s, {r['env_steps_per_second']:,.0f} env steps/s; held out: "
                      f"success {r['held_out']['success_rate']:.2f}, error {r['held_out']['window_error']:.4f}", flush=True)
    command = "python train/curves.py " + " ".join(argv if argv is not None else __import__("sys").argv[1:])
    data = dict(study="learning-curves", command=command.strip(), provenance=bundle.provenance(),
                settings=dict(seeds=args.seeds, timesteps=args.timesteps, checkpoint_every=args.checkpoint_every,
                              eval_seeds=args.eval_seeds, validation_seed_base=VALIDATION_SEED_BASE,
                              held_out_seeds=args.held_out_seeds, held_out_seed_base=HELD_OUT_SEED_BASE,
                              gait_steps=args.gait_steps, target=args.target,
                              recipes={n: list(RECIPES[n]) for n in args.recipes}),
                wall_seconds=dict(total=time.perf_counter() - started), runs=runs, summary=summarize(runs, args.target))
    for s in data["summary"]:
        reached = f"{s['time_to_target']:.0f} s" if s["time_to_target"] is not None else "not reached"
        print(f"{s['recipe']:>9}: {s['env_steps_per_second']:,.0f} env steps/s, {s['train_seconds']:.0f} s; held out "
              f"IQM error {s['held_out_window_error']:.4f}, worst success {s['held_out_success']:.2f}; "
              f"target {args.target:g} on validation: {reached}")
    if args.json:
        bundle.write(args.json, data)
    if args.plot:
        plot(data, args.plot)
    return data


if __name__ == "__main__":
    main()
