"""Tables and figures from a results bundle (train/bundle.py): what the main job prints and
writes, and what scripts/make_docs.py puts into the README and the docs. Every number shown comes
from the bundle.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from thruster_biped.train.policy_spec import BASELINES

#: The benchmark figures (train/benchmark.py's ``Result``) and training records a bundle keeps per trial.
TRIAL_FIELDS = ("success_rate", "mean_invariance", "p95_invariance", "mean_output_error", "mean_phase_velocity_error",
                "speed", "speed_error", "cost_of_transport", "cot_hip", "cot_thrust", "min_friction_margin",
                "violation_fraction", "thrust_impulse_per_step", "latency_ms", "latency_single_ms", "failures",
                "shielded_fraction", "episodes", "seed_base", "train_seconds", "total_timesteps", "benchmark_seconds")

#: The learned policies' names in the main job's tables: the paper's channels' and the pair robot's.
LEARNED_PAPER = "PPO, residual actions"
LEARNED_PAIR = "PPO around the stance guard, shielded"


def label(policy: str) -> str:
    """A recorded policy's name in a table: a registered baseline's label (policy_spec.BASELINES),
    the pair robot's learned policy for a checkpoint, the name itself otherwise."""
    if policy.endswith(".zip"):
        return LEARNED_PAIR
    return BASELINES[policy].label if policy in BASELINES else policy


def _num(v: float | None, digits: int) -> str:
    return "–" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{digits}f}"


def _ci(stat: dict[str, Any] | None, digits: int) -> str:
    """``IQM [lo, hi]`` of a sweep metric; the value alone for a baseline (one run)."""
    if not stat or "iqm" not in stat:
        return "–"
    if stat["n"] == 1:
        return _num(stat["iqm"], digits)
    lo, hi = stat["iqm_ci"]
    return f"{_num(stat['iqm'], digits)} [{_num(lo, digits)}, {_num(hi, digits)}]"


def wilson(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """The 95 % Wilson score interval of a success rate."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def _median(values: list[float]) -> float | None:
    values = sorted(v for v in values if v is not None)
    if not values:
        return None
    mid = len(values) // 2
    return values[mid] if len(values) % 2 else (values[mid - 1] + values[mid]) / 2


def _row(cells: list[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _table(head: list[str], rows: list[list[str]]) -> str:
    return "\n".join([_row(head), _row(["---"] * len(head)), *map(_row, rows)])


def paper_table(b: dict[str, Any]) -> str:
    """The paper's channels: the learned configuration (IQM [95 % CI] over its training seeds) and
    every baseline, on the held-out seeds."""
    pc = b["paper_channels"]
    s = b["settings"]
    rows = []
    for c in pc["summary"]["configs"]:
        runs = [t for t in pc["trials"] if t["config"] == c["config"] and t["status"] == "finished"]
        m = c.get("metrics", {})
        learned = c["kind"] == "learned"
        name = f"{LEARNED_PAPER}, {len(runs)} training seeds: IQM [95 % CI]" if learned else label(c["config"])
        successes = [t["metrics"]["success_rate"] for t in runs]
        success = (f"{min(successes) * s['eval_seeds']:.0f}–{max(successes) * s['eval_seeds']:.0f} of {s['eval_seeds']}"
                   if learned and min(successes) != max(successes) else
                   f"{successes[0] * s['eval_seeds']:.0f}/{s['eval_seeds']}" + (" every seed" if learned else "")
                   if successes else "–")
        margin = min((t["metrics"]["min_friction_margin"] for t in runs), default=None)
        latency = _median([t["metrics"].get("latency_single_ms") for t in runs])
        train = _median([t["metrics"].get("train_seconds") for t in runs]) if learned else None
        rows.append([name, success, _ci(m.get("invariance"), 4), _ci(m.get("speed"), 3), _ci(m.get("cot"), 2),
                     _num(margin, 2), _num(latency, 4), _num(train, 0) if train else "–"])
    head = ["policy", "success", "window-end error [rad]", "speed [m/s]", "cost of transport", "min friction margin [N]",
            "latency [ms/call]", "training (in the job) [s]"]
    return _table(head, rows)


def improvement_table(b: dict[str, Any]) -> str:
    """P(a training seed does better than the baseline) with its 95 % interval, per compared metric."""
    keys = [("invariance", "window-end error"), ("speed_error", "|speed error|"), ("cot", "cost of transport")]
    rows = []
    for r in b["paper_channels"]["summary"]["improvement"]:
        cells = []
        for key, _ in keys:
            m = r["metrics"].get(key)
            cells.append(f"{m['p']:.2f} [{m['ci'][0]:.2f}, {m['ci'][1]:.2f}]" if m else "–")
        rows.append([label(r["baseline"]), *cells])
    return _table(["against", *[k for _, k in keys]], rows)


def _robust_rows(b: dict[str, Any]) -> tuple[list[str], dict[tuple[str, float], dict[str, dict[str, Any]]]]:
    results = b["robustness"]["results"]
    policies = list(dict.fromkeys(r["policy"] for r in results))
    points: dict[tuple[str, float], dict[str, dict[str, Any]]] = {}
    for r in results:
        points.setdefault((r["scenario"], r["value"]), {})[r["policy"]] = r
    return policies, points


POINT_NAMES = {"nominal": "nominal", "strong-pushes": "push of {v:g} N s", "pushes": "push of {v:g} N s",
               "mismatch-scale": "mismatch ×{v:g}", "mismatch": "mismatch", "masses": "masses ±{v:.0%}",
               "friction": "friction {v:g}", "fig9": "single-support torque ≤ {v:g} N m", "noise": "sensor noise",
               "delay": "action delay, one interval"}


def point_name(scenario: str, value: float) -> str:
    """A scenario point's name in a table."""
    return POINT_NAMES.get(scenario, scenario).format(v=value)


def _success(r: dict[str, Any]) -> str:
    n = r["episodes"]
    k = round(r["success_rate"] * n)
    lo, hi = wilson(k, n)
    return f"{k}/{n} [{lo:.2f}, {hi:.2f}]"


def robustness_table(b: dict[str, Any]) -> str:
    """Success per scenario point with its 95 % Wilson interval, for the learned policy, its
    reference alone and the same robot's NMPC; the shield's share of the learned policy's steps."""
    policies, points = _robust_rows(b)
    rows = []
    for (sc, v), by in points.items():
        learned = next((by[p] for p in policies if p.endswith(".zip") and p in by), None)
        rows.append([point_name(sc, v), *[_success(by[p]) if p in by else "–" for p in policies],
                     _num(learned["shielded_fraction"], 2) if learned else "–"])
    return _table(["condition", *[label(p) for p in policies], "shielded steps (learned)"], rows)


def behaviour_table(b: dict[str, Any]) -> str:
    """What the robustness block's policies do on the nominal gait: speed, error, energy."""
    policies, points = _robust_rows(b)
    nominal = points.get(("nominal", 0.0), {})
    rows = [[label(p), _num(r["speed"], 3), _num(100 * r["speed_error"], 1), _num(r["mean_invariance"], 4),
             _num(r["cost_of_transport"], 1), _num(r["min_friction_margin"], 2)]
            for p in policies if (r := nominal.get(p))]
    return _table(["policy (nominal gait)", "speed [m/s]", "speed error [%]", "window-end error [rad]",
                   "cost of transport", "min friction margin [N]"], rows)


def survived(b: dict[str, Any], level: float = 0.9) -> dict[str, float]:
    """The largest push at which each policy walks at least ``level`` of the seeds, every smaller
    push of the block included (0 if none)."""
    policies, points = _robust_rows(b)
    out = {}
    for p in policies:
        best = 0.0
        for (sc, v), by in sorted(points.items(), key=lambda kv: kv[0][1]):
            if sc not in ("pushes", "strong-pushes") or p not in by:
                continue
            if by[p]["success_rate"] < level:
                break
            best = v
        out[p] = best
    return out


def wall_table(b: dict[str, Any]) -> str:
    w = b["wall_seconds"]
    rows = [[k, _minutes(v)] for k, v in w.items() if k not in ("total",)]
    rows.append(["**total, installs included**", f"**{_minutes(w['total'])}**"])
    return _table(["part", "wall time"], rows)


def _minutes(seconds: float) -> str:
    return f"{seconds / 60:.1f} min" if seconds >= 60 else f"{seconds:.0f} s"


def machine(b: dict[str, Any]) -> str:
    """Where and when a bundle's run was made, as the pages say it."""
    p = b["provenance"]
    m, pk = p["machine"], p["packages"]
    # The commit is in the bundle; the pages name the date and the machine.
    return (f"{p['date'][:10]}, {m['cpu']}, {m['cores']} cores, {m['memory_gib']} GiB, Python "
            f"{m['python']}, torch {pk.get('torch')}, stable-baselines3 {pk.get('stable-baselines3')}, "
            f"ray {pk.get('ray')}")


def summary(b: dict[str, Any]) -> str:
    """The main job's summary: every table, as Markdown."""
    s = b["settings"]
    pushes = ", ".join(f"{label(p)} {v:g} N s" for p, v in survived(b).items())
    return "\n\n".join([
        f"The paper's channels: {s['paper_seeds']} training seeds of {s['timesteps']:,} env steps, "
        f"{s['eval_seeds']} held-out seeds of {s['gait_steps']} gait steps",
        paper_table(b),
        "Probability that a training seed does better than the baseline [95 % CI]",
        improvement_table(b),
        f"Robustness, two thrusters through the whole gait: success on {s['robust_seeds']} held-out seeds per "
        f"condition [95 % Wilson interval]",
        robustness_table(b),
        f"Largest push walked on 90 % of seeds: {pushes}",
        behaviour_table(b),
        f"Wall time ({machine(b)})",
        wall_table(b),
    ])


def figures(b: dict[str, Any], out: Path, prefix: str = "") -> list[Path]:
    """``<prefix>paper_channels.png`` (per-seed and IQM figures of the learned policy against the
    baselines) and ``<prefix>robustness.png`` (success against the push and the mismatch, with intervals)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    paths = []
    pc = b["paper_channels"]["summary"]
    panels = [("success", "success rate", False), ("invariance", "window-end error [rad]", True),
              ("speed", "speed [m/s]", False), ("cot", "cost of transport", False)]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig, axes = plt.subplots(1, len(panels), figsize=(3.2 * len(panels), 3.6))
    learned = [c for c in pc["configs"] if c["kind"] == "learned"]
    baselines = [c for c in pc["configs"] if c["kind"] == "baseline"]
    for ax, (key, title, log) in zip(axes, panels):
        for c in learned:
            stat = c["metrics"].get(key)
            if not stat or "iqm" not in stat:
                continue
            seeds = [v for v in stat["per_seed"] if v is not None]
            ax.scatter([0.0] * len(seeds), seeds, s=14, color="0.35", zorder=3, label="training seeds")
            lo, hi = stat["iqm_ci"]
            ax.errorbar([0.0], [stat["iqm"]], yerr=[[stat["iqm"] - lo], [hi - stat["iqm"]]], fmt="s", capsize=5,
                        color=colors[0], zorder=4, label=f"{LEARNED_PAPER}: IQM, 95 % CI")
        for j, c in enumerate(baselines):
            stat = c["metrics"].get(key)
            if stat and "iqm" in stat:
                ax.axhline(stat["iqm"], ls="--", lw=1.2, color=colors[j + 1], label=label(c["config"]))
        ax.set_xticks([])
        ax.set_xlim(-1, 1)
        if log:
            ax.set_yscale("log")
        if key == "success":
            ax.set_ylim(-0.03, 1.05)
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3, axis="y")
    paths.append(_finish(fig, axes[1], 0.12, out / f"{prefix}paper_channels.png"))

    policies, points = _robust_rows(b)
    axes_of = [("push impulse [N s]", ("nominal", "pushes", "strong-pushes")), ("mismatch scale", ("nominal", "mismatch-scale"))]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, (xlabel, scenarios) in zip(axes, axes_of):
        for j, p in enumerate(policies):
            # The nominal gait is the axis's zero: no push, no mismatch.
            pts = sorted(((0.0 if sc == "nominal" else v), r)
                         for (sc, v), by in points.items() if sc in scenarios and (r := by.get(p)))
            if not pts:
                continue
            xs = [v for v, _ in pts]
            ys = [r["success_rate"] for _, r in pts]
            bands = [wilson(round(r["success_rate"] * r["episodes"]), r["episodes"]) for _, r in pts]
            ax.plot(xs, ys, "o-", color=colors[j], label=label(p))
            ax.fill_between(xs, [lo for lo, _ in bands], [hi for _, hi in bands], color=colors[j], alpha=0.15)
        ax.set_xlabel(f"{xlabel} (0: the nominal gait)")
        ax.set_ylabel("success rate")
        ax.set_ylim(-0.03, 1.03)
        ax.grid(alpha=0.3)
    paths.append(_finish(fig, axes[0], 0.1, out / f"{prefix}robustness.png"))
    return paths


def _finish(fig: Any, legend_of: Any, legend_height: float, path: Path) -> Path:
    """The figure's legend (``legend_of``'s lines) in a band of ``legend_height`` under its panels,
    saved to ``path``."""
    import matplotlib.pyplot as plt

    handles, labels_ = legend_of.get_legend_handles_labels()
    fig.legend(handles, labels_, loc="lower center", ncol=3, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, legend_height, 1, 1))
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
