"""The main job: what the project is for, in about a quarter of an hour on 2 cores.

    python train/study.py --out runs/main           # scripts/main-job.sh runs this after installing
    python train/study.py --smoke --out runs/smoke  # the same blocks at toy sizes (the tests')

Two lanes run side by side on the machine's cores:

A. **The paper's channels** (thrust and hip torques, the paper's robot): train/sweep.py trains
   PPO with train/train.py's defaults (residual actions around the built-in reference) for
   ``--paper-seeds`` training seeds and benchmarks each, and the window-only NMPC (the paper's
   baseline), the NMPC that plans across the impact and the default thrust law, on the held-out
   seeds: per metric the IQM over training seeds with 95 % stratified-bootstrap intervals and the
   probability that a seed improves on each baseline.
B. **Robustness** on the robot with two thrusters acting through the whole gait: one policy
   trained under mismatch and pushes (the residual around the stance guard of the NMPC baseline,
   shielded by the guard's margins), then benchmarked beside its reference alone (the default
   law with the stance guard: what the policy adds) and the same robot's full NMPC with its stance
   guard, on the nominal gait, under pushes of up to three times the training bound and under model
   mismatch, with per-point Wilson intervals and the fraction of steps the shield overrides.

Then the results bundle (``<out>/results.json``: the commit, machine, package versions, seeds,
each block's wall time and every number of the tables and figures), the summary table (printed)
and the figures (``<out>/figures/``), both made from the bundle by train/report.py, the code that
also writes the README's and the docs' (scripts/make_docs.py).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from thruster_biped.train import bundle, report
from thruster_biped.train.policy_spec import PAIR_NMPC, PAIR_REFERENCE

#: The pair robot's robust policy: train/train.py's options beside the algorithm, seed, steps and out.
#: Its rollout is the one it was tuned with (16 envs x 256 steps, minibatches of 256), not
#: train.py's faster default, which was measured in the paper's channels only.
PAIR_RECIPE = ("--action-mode", "full", "--thrusters", "pair", "--thrust-phases", "gait",
               "--scenario", "robust-gait-strong-pushes", "--residual-single-support", "guard", "--residual-shield",
               "--residual-thrust-scale", "5", "--env", "friction_reward_backoff=0.2",
               "--num-envs", "16", "--n-steps", "256", "--batch-size", "256")


@dataclass(frozen=True)
class Settings:
    """What the main job runs (recorded in the bundle)."""

    #: Env steps per training seed of the paper's channels (the complete study's).
    timesteps: int = 600_000
    #: Env steps of the pair robot's training (its recipe's, as in the complete study).
    pair_timesteps: int = 600_000
    #: Training seeds of the paper's channels (0, 1, ...).
    paper_seeds: int = 3
    #: Held-out seeds of the paper's channels' benchmark (one episode each, from ``seed_base``).
    eval_seeds: int = 50
    #: Held-out seeds per point of the robustness benchmark.
    robust_seeds: int = 40
    #: First held-out seed (train/benchmark.py's).
    seed_base: int = 10_000
    #: Gait steps an episode must reach to count as a success.
    gait_steps: int = 20
    #: Training seed of the robust pair policy.
    pair_seed: int = 0
    #: The points of train/scenarios.py's scenarios the robustness block runs (train/benchmark.py's
    #: ``--scenario``): the nominal gait, pushes of up to twice the training bound, and twice the
    #: mismatch scenario's plant ranges. The complete study runs every point.
    robust_scenarios: tuple[str, ...] = ("nominal", "strong-pushes=0.08", "strong-pushes=0.12", "mismatch-scale=2")
    #: Baselines of the paper's channels.
    paper_baselines: tuple[str, ...] = ("nmpc-full", "nmpc-full-impact", "default")
    #: Baselines of the robustness block: the same robot's full NMPC with its stance guard and the
    #: learned policy's reference alone.
    robust_baselines: tuple[str, ...] = (PAIR_NMPC.name, PAIR_REFERENCE.name)
    #: Sub-environments of each training's vector env (None: train/train.py's default).
    num_envs: int | None = None
    #: train.py options of the smoke run (tiny trainings); empty for the real job.
    train_args: tuple[str, ...] = ()
    pair_recipe: tuple[str, ...] = PAIR_RECIPE
    bootstrap_reps: int = 50_000


SMOKE = Settings(timesteps=512, pair_timesteps=512, paper_seeds=2, eval_seeds=2, robust_seeds=2, gait_steps=2,
                 robust_scenarios=("nominal", "strong-pushes=0.12"), paper_baselines=("nmpc-full", "default"),
                 num_envs=8, train_args=("--n-steps", "64", "--batch-size", "64", "--checkpoint-every", "512",
                             "--max-gait-steps", "3"),
                 bootstrap_reps=500)


#: What each lane does, as the job prints it when it starts.
LANE_TEXT = {
    "A. paper's channels": "PPO (train/train.py's defaults) over the training seeds and the NMPCs of the paper's "
                           "channels on the held-out seeds (train/sweep.py, every seed at once)",
    "B. robustness": "the pair robot's policy trained under mismatch and pushes, then benchmarked beside its "
                     "reference alone and the same robot's full NMPC under pushes and mismatch",
}


@dataclass
class Lane:
    """One chain of commands run in order in its own processes, with its log file."""

    name: str
    log: Path
    steps: list[tuple[str, list[str], dict[str, str]]] = field(default_factory=list)
    seconds: dict[str, float] = field(default_factory=dict)
    error: str | None = None
    current: str = ""

    def run(self) -> None:
        with open(self.log, "w") as log:
            for label, cmd, env in self.steps:
                self.current = label
                t0 = time.perf_counter()
                log.write(f"$ {' '.join(cmd)}\n")
                log.flush()
                done = subprocess.run(cmd, cwd=bundle.checkout(), stdout=log, stderr=subprocess.STDOUT, env={**os.environ, **env})
                self.seconds[label] = time.perf_counter() - t0
                if done.returncode != 0:
                    self.error = f"{label} failed (exit {done.returncode}); see {self.log}"
                    return
        self.current = "done"


def training_progress(out: Path, settings: Settings) -> tuple[int, int]:
    """Env steps trained so far over every training of the job, and their total (from each
    training's ``progress.json``, train/train.py's)."""
    files = list((out / "progress").glob("*.json"))
    done = 0
    for f in files:
        try:
            done += json.loads(f.read_text())["timesteps"]
        except (OSError, ValueError, KeyError):
            pass
    return done, settings.timesteps * settings.paper_seeds + settings.pair_timesteps


def _minutes(seconds: float) -> str:
    return f"{seconds / 60:.1f} min" if seconds >= 60 else f"{seconds:.0f} s"


def watch(lanes: list[Lane], out: Path, settings: Settings, expected: float | None, started: float) -> None:
    """Shows the job's progress until every lane has finished: a progress bar over the training
    env steps when standard error is a terminal, a status line a minute otherwise; the time left
    from the last committed run's (``expected``), when there is one."""
    threads = [threading.Thread(target=lane.run, daemon=True) for lane in lanes]
    for t in threads:
        t.start()
    bar = None
    if sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=training_progress(out, settings)[1], unit="step", unit_scale=True, desc="training",
                   file=sys.stderr)
    last_line = time.perf_counter()
    while any(t.is_alive() for t in threads):
        time.sleep(1.0)
        done, total = training_progress(out, settings)
        elapsed = time.perf_counter() - started
        left = f", about {_minutes(max(expected - elapsed, 0))} left" if expected else ""
        status = "; ".join(f"{lane.name}: {lane.current}" for lane in lanes)
        if bar is not None:
            bar.n = done
            bar.set_postfix_str(status + left, refresh=False)
            bar.refresh()
        elif time.perf_counter() - last_line >= 60:
            last_line = time.perf_counter()
            print(f"[{_minutes(elapsed)}] training {100 * done / max(total, 1):.0f} % of {total:,} env steps; "
                  f"{status}{left}", flush=True)
    if bar is not None:
        bar.close()


def python(module: str, *args: str) -> list[str]:
    """The command that runs ``thruster_biped.train.<module>`` (train/<script>.py's code)."""
    return [sys.executable, "-m", f"thruster_biped.train.{module}", *args]


def shown(path: Path) -> str:
    """A path as the commands and the bundle name it: relative to the checkout when inside it (the
    bundle then names no machine's folders)."""
    try:
        return str(path.relative_to(bundle.checkout()))
    except ValueError:
        return str(path)


def lanes(out: Path, settings: Settings) -> list[Lane]:
    s = settings
    num_envs = ["--num-envs", str(s.num_envs)] if s.num_envs is not None else []
    paper = Lane("A. paper's channels", out / "paper.log")
    paper.steps.append(("PPO seeds and the baselines on the held-out seeds", python(
        "sweep", "--algos", "ppo", "--channels", "full", "--seeds", str(s.paper_seeds), "--timesteps", str(s.timesteps),
        *num_envs, "--eval-seeds", str(s.eval_seeds), "--eval-gait-steps", str(s.gait_steps), "--eval-seed-base", str(s.seed_base),
        # Every training seed at once, beside lane B's training: the cores are oversubscribed rather
        # than one left idle while the last seed trains alone.
        "--baselines", *s.paper_baselines, "--num-cpus", str(max(os.cpu_count() or 1, s.paper_seeds)),
        "--bootstrap-reps", str(s.bootstrap_reps),
        "--train-args", " ".join([*s.train_args, "--progress-file", str(out / "progress" / "paper-seed{seed}.json")]),
        "--out", str(out / "paper")), {}))
    robust = Lane("B. robustness", out / "robust.log")
    one_core = {"RAYON_NUM_THREADS": "1"}
    robust.steps.append(("training the pair robot's policy", python(
        "training", "--algo", "ppo", *s.pair_recipe, *s.train_args, *num_envs, "--seed", str(s.pair_seed),
        "--timesteps", str(s.pair_timesteps), "--out", str(out / "pair"), "--progress-file", str(out / "progress" / "pair.json"),
        "--no-progress-bar"), one_core))
    # Two rayon threads: the benchmark takes both cores when lane A has finished.
    robust.steps.append(("benchmark under pushes and mismatch", python(
        "benchmark", "--policies", shown(out / "pair" / "final_model.zip"), *s.robust_baselines,
        "--scenario", *s.robust_scenarios, "--seeds", str(s.robust_seeds), "--seed-base", str(s.seed_base),
        "--gait-steps", str(s.gait_steps), "--out", str(out / "robust")), {"RAYON_NUM_THREADS": "2"}))
    return [paper, robust]


def make_bundle(out: Path, settings: Settings, lanes_: list[Lane], seconds: dict[str, float]) -> dict[str, Any]:
    sweep = json.loads((out / "paper" / "summary.json").read_text())
    trials = [dict(name=t["name"], config=t["config"], kind=t["kind"], seed=t["seed"], status=t["status"],
                   metrics={k: v for k, v in t["metrics"].items() if k in report.TRIAL_FIELDS})
              for t in sweep.pop("trials")]
    robust = json.loads((out / "robust" / "results.json").read_text())
    pair_run = json.loads((out / "pair" / "run.json").read_text())
    return dict(
        study="main-job",
        command="bash scripts/main-job.sh",
        provenance=bundle.provenance(),
        settings=asdict(settings),
        wall_seconds=dict(seconds, **{f"{lane.name}: {k}": v for lane in lanes_ for k, v in lane.seconds.items()}),
        paper_channels=dict(summary={k: sweep[k] for k in ("configs", "improvement", "bootstrap_reps",
                                                             "improvement_reps", "confidence")},
                            trials=trials),
        robustness=dict(policy=shown(out / "pair" / "final_model.zip"), train_seconds=pair_run.get("train_seconds"),
                        env_kwargs=pair_run.get("env_kwargs"), results=robust),
    )


def main(argv: list[str] | None = None) -> dict[str, Any]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("runs/main"), help="output folder (default: runs/main)")
    p.add_argument("--smoke", action="store_true", help="every block at toy sizes, for the tests (about a minute)")
    p.add_argument("--reference", type=Path, default=bundle.checkout() / "results" / "main-job.json",
                   help="a bundle whose wall times estimate the time left (default: the committed results/main-job.json)")
    p.add_argument("--started", type=float, default=None,
                   help="Unix time the job started (scripts/main-job.sh passes its own, so the bundle's total "
                        "includes the install)")
    p.add_argument("--print-pair-recipe", action="store_true",
                   help="print the pair robot's train/train.py options (scripts/reproduce.sh trains its seeds with them) and exit")
    args = p.parse_args(argv)
    if args.print_pair_recipe:
        print(" ".join(PAIR_RECIPE))
        return {}
    settings = SMOKE if args.smoke else Settings()
    out = args.out.resolve()
    if out.exists() and any(out.iterdir()):
        raise SystemExit(f"{out} is not empty: the main job writes a new folder (move or remove it)")
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    job_started = args.started if args.started is not None else time.time()
    install_seconds = time.time() - job_started
    reference = bundle.read(args.reference) if args.reference.is_file() else None
    expected = None
    if reference and reference.get("settings") == json.loads(json.dumps(asdict(settings))):
        expected = reference["wall_seconds"]["lanes"] + reference["wall_seconds"]["report"]
    about = f" (about {_minutes(expected)} at the last committed run)" if expected else ""
    print(f"== the main job: two lanes side by side{about} ==", flush=True)
    for lane, text in LANE_TEXT.items():
        print(f"{lane}: {text}", flush=True)
    lanes_ = lanes(out, settings)
    watch(lanes_, out, settings, expected, t0)
    failed = [lane.error for lane in lanes_ if lane.error]
    if failed:
        raise SystemExit("the main job failed: " + "; ".join(failed))
    seconds = dict(install=install_seconds, lanes=time.perf_counter() - t0)
    t1 = time.perf_counter()
    data = make_bundle(out, settings, lanes_, seconds)
    figures = report.figures(data, out / "figures")
    data["wall_seconds"]["report"] = time.perf_counter() - t1
    data["wall_seconds"]["total"] = time.time() - job_started
    bundle.write(out / "results.json", data)
    print("\n" + report.summary(data))
    print(f"\nthe bundle: {out / 'results.json'}; the figures: {', '.join(str(f) for f in figures)}; the lanes' logs: "
          f"{', '.join(str(lane.log) for lane in lanes_)}; total {_minutes(data['wall_seconds']['total'])}")
    return data


if __name__ == "__main__":
    main()
