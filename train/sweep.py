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
import contextlib
import csv
import json
import math
import os
import shlex
import socket
import sys
import time
import warnings
from dataclasses import asdict, dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Iterator

import numpy as np

TRAIN_DIR = Path(__file__).resolve().parent
sys.path.insert(0, str(TRAIN_DIR))
from scenarios import SCENARIOS, TRAINING  # noqa: E402

ALGOS = ("ppo", "sac")
CHANNELS = ("full", "thrust")
REFERENCES = ("residual", "absolute")
#: Baseline policies of train/benchmark.py and the channels each drives ("any": compared with every
#: learned configuration).
BASELINES = {"nmpc": "thrust", "nmpc-full": "full", "nmpc-impact": "thrust", "nmpc-full-impact": "full",
             "default": "any", "zero": "any"}
#: The window-only (the paper's) NMPC of each channel set: the default baselines.
PAPER_NMPC = {"full": "nmpc-full", "thrust": "nmpc"}
#: train.py options that the grid sets; --train-args may not.
GRID_FLAGS = ("--algo", "--seed", "--out", "--action-mode", "--scenario", "--timesteps", "--resume",
              "--residual-actions", "--no-residual-actions", "--num-envs", "--progress-bar", "--no-progress-bar")


@dataclass(frozen=True)
class Metric:
    key: str          # the summary's name
    field: str        # benchmark.Result's field
    label: str
    higher_is_better: bool | None  # None: no better direction (speed, compared through its error)
    absolute: bool = False  # the score is |field|


#: The summarised metrics. ``speed`` is shown as measured, and compared through |speed error|.
METRICS = (
    Metric("success", "success_rate", "success rate", True),
    Metric("invariance", "mean_invariance", "mean window-end invariance error [rad]", False),
    Metric("speed", "speed", "walking speed [m/s]", None),
    Metric("speed_error", "speed_error", "|speed error| against the nominal gait", False, absolute=True),
    Metric("cot", "cost_of_transport", "cost of transport", False),
)
#: The metrics compared with the baselines (speed through its error).
COMPARED = ("success", "invariance", "speed_error", "cot")


# ------------------------------------------------------------------------------------------------
# The grid


@dataclass(frozen=True)
class Config:
    """One learned configuration (the grid without the seed)."""

    algo: str = "ppo"
    channels: str = "full"
    reference: str = "residual"
    scenario: str = "nominal"
    #: Extra env keywords ``KEY=VALUE`` (train.py's ``--env``) for this configuration only.
    env: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        extra = "".join(f"-{item}" for item in self.env)
        return f"{self.algo}-{self.channels}-{self.reference}-{self.scenario}{extra}"


def parse_timesteps(items: list[str]) -> dict[str, int]:
    """``--timesteps 600000 sac=300000`` -> ``{"ppo": 600000, "sac": 300000}``."""
    out: dict[str, int] = {}
    default = None
    for item in items:
        algo, sep, value = item.rpartition("=")
        if sep and algo not in ALGOS:
            raise SystemExit(f"--timesteps: unknown algorithm {algo!r} in {item!r}; valid: {', '.join(ALGOS)}")
        try:
            n = int(value)
        except ValueError:
            raise SystemExit(f"--timesteps expects N or ALGO=N (e.g. 600000 sac=300000), got {item!r}") from None
        if n <= 0:
            raise SystemExit(f"--timesteps must be positive, got {item!r}")
        if sep:
            out[algo] = n
        else:
            default = n
    return {a: out.get(a, default if default is not None else 600_000) for a in ALGOS}


def trial_specs(args: argparse.Namespace, configs: list[Config] | None = None) -> list[dict[str, Any]]:
    """Every trial of the sweep as a plain dict (Ray's param space; also saved in sweep.json)."""
    import train

    configs = configs if configs is not None else [
        Config(a, c, r, s) for a in args.algos for c in args.channels for r in args.reference for s in args.scenarios]
    timesteps = parse_timesteps(args.timesteps)
    extra = shlex.split(args.train_args)
    for flag in extra:
        if flag.split("=")[0] in GRID_FLAGS:
            raise SystemExit(f"--train-args: {flag} is set by the sweep's grid (use --algos, --channels, --reference, "
                             f"--scenarios, --seeds, --timesteps, --num-envs)")
    evaluation = dict(seeds=args.eval_seeds, gait_steps=args.eval_gait_steps, seed_base=args.eval_seed_base,
                      scenario=args.eval_scenario)
    specs = []
    for config in configs:
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            argv = ["--algo", config.algo, "--action-mode", config.channels,
                    "--residual-actions" if config.reference == "residual" else "--no-residual-actions",
                    "--scenario", config.scenario, "--seed", str(seed), "--timesteps", str(timesteps[config.algo]),
                    "--num-envs", str(args.num_envs), *[a for item in config.env for a in ("--env", item)], *extra]
            try:
                parsed = train.parse_args([*argv, "--out", "unused"])
                train.env_kwargs(parsed)
            except SystemExit as e:
                raise SystemExit(f"--train-args {args.train_args!r}: train/train.py refuses {argv} "
                                 f"(its message is above){': ' + str(e.code) if isinstance(e.code, str) else ''}") from None
            if parsed.torch_threads > args.cpus_per_trial:
                raise SystemExit(f"--train-args: --torch-threads {parsed.torch_threads} exceeds --cpus-per-trial "
                                 f"{args.cpus_per_trial}")
            specs.append(dict(kind="learned", name=f"{config.name}_seed{seed}", config=config.name, algo=config.algo,
                              channels=config.channels, reference=config.reference, scenario=config.scenario,
                              seed=seed, train_argv=argv, cpus=args.cpus_per_trial, eval=evaluation))
    baselines = args.baselines if args.baselines is not None else [
        PAPER_NMPC[c] for c in dict.fromkeys(config.channels for config in configs)]
    for name in dict.fromkeys(baselines):
        specs.append(dict(kind="baseline", name=f"baseline_{name}", config=name, policy=name,
                          channels=BASELINES[name], seed=None, cpus=args.cpus_per_trial, eval=evaluation))
    return specs


# ------------------------------------------------------------------------------------------------
# One trial (runs in a Ray worker)


def rayon_threads_started() -> int | None:
    """Threads the native vector env's first parallel step starts (its rayon pool), counted from
    /proc (None elsewhere, or if the pool was already running)."""
    from thruster_biped.sb3 import ThrusterBipedVecEnv

    task = Path("/proc/self/task")
    if not task.exists():
        return None
    before = len(os.listdir(task))
    envs = ThrusterBipedVecEnv(num_envs=4, seed=0)
    envs.reset()
    envs.step(np.zeros((4, *envs.action_space.shape), np.float32))
    return len(os.listdir(task)) - before or None


def run_trial(config: dict[str, Any]) -> None:
    """Ray Tune's function trainable: train (learned trials) and benchmark, then report every
    benchmark figure, the node and the times. Writes into ``run/`` of the trial's working
    directory, which Ray keeps in the trial's folder of the storage."""
    spec = config["trial"]
    # Before the extension's first parallel call: the vector env's rayon pool is built once per process.
    os.environ["RAYON_NUM_THREADS"] = str(spec["cpus"])
    import ray
    from ray import tune

    started = time.time()
    rayon = rayon_threads_started()
    import benchmark
    import train

    out = Path.cwd() / "run"
    out.mkdir(parents=True, exist_ok=True)
    report: dict[str, Any] = dict(node_id=ray.get_runtime_context().get_node_id(), hostname=socket.gethostname(),
                                  rayon_threads=rayon, rayon_num_threads_env=int(os.environ["RAYON_NUM_THREADS"]),
                                  started=started, train_seconds=0.0, total_timesteps=0, run_dir=str(out))
    if spec["kind"] == "learned":
        args = train.parse_args([*spec["train_argv"], "--out", str(out), "--no-progress-bar"])
        report["torch_threads"] = args.torch_threads
        final = train.train(args)
        run = json.loads((out / "run.json").read_text())
        report.update(train_seconds=run["train_seconds"], total_timesteps=run["total_timesteps"])
        policy = str(final)
    else:
        policy = spec["policy"]
    ev = spec["eval"]
    point = SCENARIOS[ev["scenario"]].points[0]
    t0 = time.perf_counter()
    result = benchmark.evaluate(policy, ev["seeds"], ev["gait_steps"], ev["seed_base"], env_kwargs=point.env_kwargs,
                                time_single_call=ev["scenario"] == "nominal", scenario=ev["scenario"])
    benchmark.write_results([result], out / "benchmark")
    report["benchmark_seconds"] = time.perf_counter() - t0
    figures = {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
               for k, v in asdict(result).items() if k not in ("policy", "scenario")}
    report.update(figures, finished=time.time())
    tune.report(report)


# ------------------------------------------------------------------------------------------------
# Statistics (rliable)


def _scores(values: list[float | None], metric: Metric) -> np.ndarray:
    v = np.array([np.nan if x is None else x for x in values], float)
    return np.abs(v) if metric.absolute else v


@contextlib.contextmanager
def _global_numpy_seed(seed: int) -> Iterator[None]:
    """rliable's bootstraps draw from numpy's global generator: seed it, and restore it after."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


def _bootstrap(scores: np.ndarray, reps: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Median and IQM of each column of ``scores`` (runs x metrics) with 95 % stratified-bootstrap
    percentile intervals (rliable's ``get_interval_estimates``; each column resampled on its own)."""
    import scipy.stats
    from rliable import library

    def stats(s: np.ndarray) -> np.ndarray:
        # The IQM column by column: rliable's aggregate_iqm (scipy's 25 % trim_mean) of each metric.
        return np.concatenate([np.median(s, axis=0), scipy.stats.trim_mean(s, 0.25, axis=0)])

    if scores.shape[0] == 1:  # one run: a point mass
        point = stats(scores)
        return point, point, point
    with _global_numpy_seed(seed):
        point, interval = library.get_interval_estimates({"x": scores}, stats, reps=reps)
    return point["x"], interval["x"][0], interval["x"][1]


def probability_of_improvement(x: np.ndarray, y: np.ndarray, higher_is_better: bool, reps: int,
                               seed: int) -> tuple[float, float, float]:
    """P(a run of X improves on a run of Y) (rliable's ``probability_of_improvement``: the
    Mann-Whitney U over the pairs, a tie counting one half) with its 95 % stratified-bootstrap
    interval (X and Y resampled independently). A run with no value (NaN) counts as the worst."""
    from rliable import library, metrics

    sign = 1.0 if higher_is_better else -1.0
    x, y = (np.nan_to_num(sign * a, nan=-np.inf).reshape(-1, 1) for a in (x, y))
    with warnings.catch_warnings():
        # scipy's Mann-Whitney warns on infinite entries (a run with no value); U is exact there.
        warnings.simplefilter("ignore", RuntimeWarning)
        point = float(metrics.probability_of_improvement(x, y))
        if x.shape[0] == 1 and y.shape[0] == 1:
            return point, point, point
        with _global_numpy_seed(seed):
            _, interval = library.get_interval_estimates({"p": [x, y]}, metrics.probability_of_improvement, reps=reps)
    lo, hi = np.asarray(interval["p"], float).reshape(2)
    return point, float(lo), float(hi)


def summarize(trials: list[dict[str, Any]], reps: int = 50_000, poi_reps: int = 2_000, seed: int = 0) -> dict[str, Any]:
    """The sweep's summary from its trial records (``collect``): per configuration and metric the
    seeds, the median and IQM with their intervals; per learned configuration and baseline of its
    channels the probability of improvement on each compared metric; the failed trials."""
    finished = [t for t in trials if t["status"] == "finished"]
    configs: dict[str, dict[str, Any]] = {}
    for t in trials:
        configs.setdefault(t["config"], dict(config=t["config"], kind=t["kind"], channels=t["channels"],
                                             trials=0, finished=0, failed=0, seeds=[]))
        c = configs[t["config"]]
        c["trials"] += 1
        c["finished"] += t["status"] == "finished"
        c["failed"] += t["status"] == "failed"
    scores: dict[str, dict[str, np.ndarray]] = {}
    for i, (name, c) in enumerate(configs.items()):
        runs = [t for t in finished if t["config"] == name]
        c["seeds"] = [t["seed"] for t in runs]
        scores[name] = {m.key: _scores([t["metrics"].get(m.field) for t in runs], m) for m in METRICS}
        c["metrics"] = {}
        if not runs:
            continue
        # Bootstrap together the metrics with the same runs defined (NaN: the figure was never produced).
        groups: dict[tuple[bool, ...], list[Metric]] = {}
        for m in METRICS:
            groups.setdefault(tuple(np.isfinite(scores[name][m.key])), []).append(m)
        for j, (mask, ms) in enumerate(groups.items()):
            keep = np.array(mask)
            for m in ms:
                c["metrics"][m.key] = dict(n=int(keep.sum()), higher_is_better=m.higher_is_better, per_seed=[
                    None if not math.isfinite(v) else float(v) for v in scores[name][m.key]])
            if not keep.any():
                continue
            block = np.column_stack([scores[name][m.key][keep] for m in ms])
            med, lo, hi = _bootstrap(block, reps, seed + 1000 * i + j)
            k = len(ms)
            for col, m in enumerate(ms):
                c["metrics"][m.key].update(median=float(med[col]), median_ci=[float(lo[col]), float(hi[col])],
                                           iqm=float(med[k + col]), iqm_ci=[float(lo[k + col]), float(hi[k + col])])
    improvement = []
    baselines = [c for c in configs.values() if c["kind"] == "baseline"]
    for i, c in enumerate(c for c in configs.values() if c["kind"] == "learned"):
        for b in baselines:
            if b["channels"] not in ("any", c["channels"]):
                continue
            row: dict[str, Any] = dict(config=c["config"], baseline=b["config"], metrics={})
            if c["finished"] and b["finished"]:
                for j, key in enumerate(COMPARED):
                    m = next(m for m in METRICS if m.key == key)
                    p, lo, hi = probability_of_improvement(scores[c["config"]][key], scores[b["config"]][key],
                                                           m.higher_is_better, poi_reps, seed + 7919 * i + 31 * j)
                    row["metrics"][key] = dict(p=p, ci=[lo, hi])
            improvement.append(row)
    failed = [dict(name=t["name"], config=t["config"], seed=t["seed"], error=t["error"], error_file=t.get("error_file"))
              for t in trials if t["status"] == "failed"]
    unfinished = [t["name"] for t in trials if t["status"] == "unfinished"]
    nodes: dict[str, dict[str, Any]] = {}
    for t in finished:
        node = t["metrics"]["node_id"]
        n = nodes.setdefault(node, dict(node_id=node, hostname=t["metrics"].get("hostname"), trials=0,
                                        busy_seconds=0.0, first_start=math.inf, last_end=-math.inf))
        n["trials"] += 1
        n["busy_seconds"] += t["metrics"]["finished"] - t["metrics"]["started"]
        n["first_start"] = min(n["first_start"], t["metrics"]["started"])
        n["last_end"] = max(n["last_end"], t["metrics"]["finished"])
    return dict(configs=list(configs.values()), improvement=improvement, failed=failed, unfinished=unfinished,
                nodes=list(nodes.values()), bootstrap_reps=reps, improvement_reps=poi_reps,
                confidence=0.95)


# ------------------------------------------------------------------------------------------------
# Outputs


def _cell(stat: dict[str, Any] | None, key: str, digits: int) -> str:
    """``value [lo, hi]``; the value alone for one run (a baseline: a point mass)."""
    if not stat or key not in stat:
        return "-"
    v, (lo, hi) = stat[key], stat[f"{key}_ci"]
    if stat["n"] == 1:
        return f"{v:.{digits}f}" + " " * (2 * digits + 12)
    return f"{v:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


DIGITS = {"success": 2, "invariance": 4, "speed": 3, "speed_error": 4, "cot": 2}


def summary_table(summary: dict[str, Any]) -> str:
    lines = [f"Median and IQM over training seeds, 95 % stratified-bootstrap intervals ({summary['bootstrap_reps']} "
             "resamples); a baseline is deterministic: one value."]
    width = max([len(c["config"]) for c in summary["configs"]] + [14])
    for m in METRICS:
        direction = {True: "higher is better", False: "lower is better",
                     None: "compared through |speed error|"}[m.higher_is_better]
        lines += ["", f"== {m.label} ({direction}) ==",
                  f"{'configuration':{width}}  seeds  {'median [95% CI]':>30}  {'IQM [95% CI]':>30}"]
        for c in summary["configs"]:
            stat = c.get("metrics", {}).get(m.key)
            n = f"{stat['n']}/{c['trials']}" if stat else f"0/{c['trials']}"
            kind = "" if c["kind"] == "learned" else " (baseline)"
            lines.append(f"{c['config'] + kind:{width}}  {n:>5}  {_cell(stat, 'median', DIGITS[m.key]):>30}  "
                         f"{_cell(stat, 'iqm', DIGITS[m.key]):>30}")
    if summary["improvement"]:
        lines += ["", f"== probability of improvement over the baseline: P(a seed of the configuration does better), "
                      f"95 % CI ({summary['improvement_reps']} resamples) ==",
                  f"{'configuration':{width}}  {'baseline':16}" + "".join(f"  {k:>20}" for k in COMPARED)]
        for row in summary["improvement"]:
            cells = "".join(f"  {'%.2f [%.2f, %.2f]' % (r['p'], *r['ci']) if (r := row['metrics'].get(k)) else '-':>20}"
                            for k in COMPARED)
            lines.append(f"{row['config']:{width}}  {row['baseline']:16}{cells}")
    if summary["failed"]:
        lines += ["", f"== failed trials ({len(summary['failed'])}) =="]
        lines += [f"{f['name']}: {f['error']}" + (f" ({f['error_file']})" if f.get("error_file") else "")
                  for f in summary["failed"]]
    if summary["unfinished"]:
        lines += ["", f"== unfinished trials ({len(summary['unfinished'])}): rerun the command to resume ==",
                  ", ".join(summary["unfinished"])]
    if summary["nodes"]:
        lines += ["", "== nodes =="]
        for n in summary["nodes"]:
            lines.append(f"{n['node_id'][:12]} ({n['hostname']}): {n['trials']} trials, "
                         f"{n['busy_seconds']:.0f} s busy, from first start to last end "
                         f"{n['last_end'] - n['first_start']:.0f} s")
    if "wall_seconds" in summary:
        lines += ["", f"wall time of the sweep: {summary['wall_seconds']:.0f} s over {summary['runs']} run(s)"]
    return "\n".join(lines)


def write_summary(summary: dict[str, Any], trials: list[dict[str, Any]], out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.txt").write_text(summary_table(summary) + "\n")
    (out / "summary.json").write_text(json.dumps(dict(summary, trials=trials), indent=2, default=_json_default))
    with open(out / "summary.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["config", "kind", "metric", "higher_is_better", "seeds", "median", "median_lo", "median_hi",
                    "iqm", "iqm_lo", "iqm_hi"] + [f"poi_vs_{b}" for b in _baselines(summary)]
                   + [f"poi_vs_{b}_{e}" for b in _baselines(summary) for e in ("lo", "hi")])
        for c in summary["configs"]:
            for m in METRICS:
                s = c.get("metrics", {}).get(m.key, {})
                poi = {r["baseline"]: r["metrics"].get(m.key if m.key != "speed" else "") for r in summary["improvement"]
                       if r["config"] == c["config"]}
                w.writerow([c["config"], c["kind"], m.key, m.higher_is_better, s.get("n", 0), s.get("median", ""),
                            *(s.get("median_ci") or ["", ""]), s.get("iqm", ""), *(s.get("iqm_ci") or ["", ""])]
                           + [poi[b]["p"] if poi.get(b) else "" for b in _baselines(summary)]
                           + [poi[b]["ci"][e] if poi.get(b) else "" for b in _baselines(summary) for e in (0, 1)])
    fields = ["name", "config", "kind", "seed", "status", "error"]
    metric_keys = sorted({k for t in trials for k in t.get("metrics", {})
                          if k not in ("config", "trial_id", "date", "experiment_tag")})
    with open(out / "trials.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(fields + metric_keys)
        for t in trials:
            w.writerow([t.get(k) if t.get(k) is not None else "" for k in fields]
                       + [json.dumps(v) if isinstance(v, dict) else ("" if v is None else v)
                          for v in (t.get("metrics", {}).get(k) for k in metric_keys)])
    plot_summary(summary, out / "summary.png")


def _baselines(summary: dict[str, Any]) -> list[str]:
    return list(dict.fromkeys(r["baseline"] for r in summary["improvement"]))


def _json_default(v: Any) -> Any:
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return str(v)


def plot_summary(summary: dict[str, Any], path: Path) -> None:
    """One panel per metric: each learned configuration's seeds (dots) and IQM with its interval
    (bar), each baseline a dashed line; a last panel with the probabilities of improvement."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    learned = [c for c in summary["configs"] if c["kind"] == "learned"]
    baselines = [c for c in summary["configs"] if c["kind"] == "baseline"]
    rows = [(r, k) for r in summary["improvement"] for k in COMPARED if k in r["metrics"]]
    height = 4.2 + (0.6 + 0.16 * len(rows) if rows else 0)
    fig = plt.figure(figsize=(3.3 * len(METRICS), height))
    grid = fig.add_gridspec(2 if rows else 1, len(METRICS), height_ratios=[4.2, 0.6 + 0.16 * len(rows)] if rows else None)
    axes = [fig.add_subplot(grid[0, i]) for i in range(len(METRICS))]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, m in zip(axes, METRICS):
        for i, c in enumerate(learned):
            s = c.get("metrics", {}).get(m.key)
            if not s or "iqm" not in s:
                ax.annotate("n/a", (i, 0), ha="center", fontsize=8, xycoords=("data", "axes fraction"))
                continue
            seeds = [v for v in s["per_seed"] if v is not None]
            ax.scatter(np.full(len(seeds), i) + np.linspace(-0.15, 0.15, len(seeds)), seeds, s=10, color="0.4",
                       zorder=3)
            lo, hi = s["iqm_ci"]
            ax.errorbar(i, s["iqm"], yerr=[[s["iqm"] - lo], [hi - s["iqm"]]], fmt="s", color="tab:blue", capsize=4,
                        zorder=4)
        for j, b in enumerate(baselines):
            s = b.get("metrics", {}).get(m.key)
            if s and "iqm" in s:
                ax.axhline(s["iqm"], ls="--", lw=1, color=colors[(j + 1) % len(colors)], label=b["config"])
        ax.set_xticks(range(len(learned)), [c["config"] for c in learned], rotation=35, ha="right", fontsize=7)
        ax.set_xlim(-0.6, len(learned) - 0.4)
        ax.set_title(m.label, fontsize=9)
        ax.grid(alpha=0.3, axis="y")
    if baselines:
        axes[0].legend(fontsize=7)
    if rows:
        ax = fig.add_subplot(grid[1, :])
        for y, (r, k) in enumerate(rows):
            p, (lo, hi) = r["metrics"][k]["p"], r["metrics"][k]["ci"]
            ax.errorbar(p, y, xerr=[[p - lo], [hi - p]], fmt="o", color=colors[COMPARED.index(k)], capsize=3)
        ax.set_yticks(range(len(rows)), [f"{r['config']} vs {r['baseline']}: {k}" for r, k in rows], fontsize=7)
        ax.set_ylim(len(rows) - 0.5, -0.5)
        ax.axvline(0.5, color="0.5", lw=1, ls=":")
        ax.set_xlim(-0.02, 1.02)
        ax.set_xlabel("probability of improvement over the baseline (a seed does better), 95 % CI", fontsize=9)
        ax.grid(alpha=0.3, axis="x")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------------------------------------
# Running the sweep on Ray


def collect(results: Any, specs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Ray's ResultGrid as trial records in the grid's order (``specs``): the spec, status
    (finished, failed, unfinished), metrics, error."""
    by_name = {s["name"]: s for s in specs}
    trials = []
    for r in results:
        # A trial's folder is named after it (trial_dirname_creator); a restored failed trial has no config.
        spec = (r.config or {}).get("trial") or by_name[str(r.path).rstrip("/").rsplit("/", 1)[-1]]
        metrics = dict(r.metrics or {})
        if r.error is not None:
            status, error = "failed", (str(r.error).strip().splitlines() or [repr(r.error)])[-1]
        elif "success_rate" in metrics:
            status, error = "finished", None
        else:
            status, error = "unfinished", None
        error_file = str(Path(r.path) / "error.txt") if r.error is not None and r.path else None
        trials.append(dict(name=spec["name"], config=spec["config"], kind=spec["kind"], channels=spec["channels"],
                           seed=spec["seed"], status=status, error=error, error_file=error_file,
                           path=r.path, metrics=metrics if status == "finished" else {}))
    seen = {t["name"] for t in trials}
    for spec in specs:  # trials an interrupted sweep had not started yet
        if spec["name"] not in seen:
            trials.append(dict(name=spec["name"], config=spec["config"], kind=spec["kind"], channels=spec["channels"],
                               seed=spec["seed"], status="unfinished", error=None, error_file=None, path=None,
                               metrics={}))
    order = {s["name"]: i for i, s in enumerate(specs)}
    return sorted(trials, key=lambda t: order[t["name"]])


def _start_ray(args: argparse.Namespace) -> Any:
    import ray

    runtime_env = {"working_dir": str(TRAIN_DIR), "excludes": ["__pycache__"],
                   "env_vars": {"RAYON_NUM_THREADS": str(args.cpus_per_trial), "OMP_NUM_THREADS": "1",
                                "PYTHONWARNINGS": "ignore::DeprecationWarning"}}
    cluster = None
    if args.simulate_nodes:
        from ray.cluster_utils import Cluster

        per_node = (args.num_cpus or os.cpu_count() or 1) // args.simulate_nodes
        if per_node < args.cpus_per_trial:
            raise SystemExit(f"--simulate-nodes {args.simulate_nodes}: {per_node} CPUs per node, below "
                             f"--cpus-per-trial {args.cpus_per_trial}")
        node = dict(num_cpus=per_node, object_store_memory=args.object_store_mb * 2**20)
        cluster = Cluster(initialize_head=True, head_node_args=dict(node, include_dashboard=False))
        for _ in range(args.simulate_nodes - 1):
            cluster.add_node(**node)
        cluster.wait_for_nodes()
        ray.init(address=cluster.address, runtime_env=runtime_env)
    elif args.address:
        ray.init(address=args.address, runtime_env=runtime_env)
    else:
        # address="local": a new Ray of our own, even where another one runs on this machine.
        ray.init(address="local", num_cpus=args.num_cpus, include_dashboard=False, runtime_env=runtime_env,
                 object_store_memory=args.object_store_mb * 2**20)
    largest = max((n["Resources"].get("CPU", 0) for n in ray.nodes() if n["Alive"]), default=0)
    if largest < args.cpus_per_trial:
        ray.shutdown()
        if cluster:
            cluster.shutdown()
        raise SystemExit(f"--cpus-per-trial {args.cpus_per_trial}: no Ray node has that many CPUs (largest: {largest:g})")
    return cluster


def run_sweep(args: argparse.Namespace, configs: list[Config] | None = None) -> dict[str, Any]:
    """Runs (or resumes) the sweep and writes its summary; returns the summary with the trials."""
    import ray
    from ray import tune

    specs = trial_specs(args, configs)
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    storage = args.storage or str(out)
    experiment = f"{storage.rstrip('/')}/{args.name}"
    record_path = out / "sweep.json"
    record = json.loads(record_path.read_text()) if record_path.exists() else None
    resume = tune.Tuner.can_restore(experiment)
    if resume and record is not None and record["specs"] != json.loads(json.dumps(specs)):
        raise SystemExit(f"{out} holds a sweep with another grid (sweep.json); pass the same options to resume it, "
                         f"or another --out")
    if record is None or not resume:
        record = dict(specs=specs, runs=[])
    t0 = time.time()
    cluster = _start_ray(args)
    try:
        trainable = tune.with_resources(run_trial, {"cpu": args.cpus_per_trial})
        if resume:
            print(f"resuming the sweep in {experiment}", flush=True)
            tuner = tune.Tuner.restore(experiment, trainable, resume_unfinished=True, resume_errored=False,
                                       restart_errored=args.retry_failed)
        else:
            tuner = tune.Tuner(
                trainable,
                param_space={"trial": tune.grid_search(specs)},
                tune_config=tune.TuneConfig(max_concurrent_trials=args.max_concurrent,
                                            trial_dirname_creator=lambda t: t.config["trial"]["name"],
                                            trial_name_creator=lambda t: t.config["trial"]["name"]),
                run_config=tune.RunConfig(name=args.name, storage_path=storage, verbose=1,
                                          failure_config=tune.FailureConfig(max_failures=0, fail_fast=False),
                                          sync_config=tune.SyncConfig(sync_artifacts=True)),
            )
        results = tuner.fit()
        wall = time.time() - t0
        trials = collect(results, specs)
    finally:
        ray.shutdown()
        if cluster:
            cluster.shutdown()
    record["runs"].append(dict(started=datetime.fromtimestamp(t0, timezone.utc).isoformat(timespec="seconds"),
                               wall_seconds=wall, resumed=resume, address=args.address,
                               simulated_nodes=args.simulate_nodes,
                               finished=[t["name"] for t in trials if t["status"] == "finished"]))
    record_path.write_text(json.dumps(record, indent=2))
    summary = summarize(trials, args.bootstrap_reps, min(args.bootstrap_reps, args.improvement_reps))
    summary.update(wall_seconds=sum(r["wall_seconds"] for r in record["runs"]), runs=len(record["runs"]),
                   experiment=experiment)
    write_summary(summary, trials, out)
    print(summary_table(summary), flush=True)
    print(f"summary: {out}/summary.{{txt,csv,json,png}}, trials.csv; trial folders: {experiment}/", flush=True)
    return dict(summary, trials=trials)


# ------------------------------------------------------------------------------------------------
# Command line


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
    g.add_argument("--num-envs", type=int, default=16, help="sub-environments of each training's vector env (default: 16)")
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
    for name in ("seeds", "num_envs", "eval_seeds", "eval_gait_steps", "cpus_per_trial", "bootstrap_reps",
                 "improvement_reps", "object_store_mb"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be at least 1, got {getattr(args, name)}")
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
