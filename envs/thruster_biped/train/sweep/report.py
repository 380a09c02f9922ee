"""The sweep's outputs: the summary table (summary.txt), summary.csv, summary.json, trials.csv and
the summary figure (summary.png)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from thruster_biped.train.policy_spec import BASELINES
from thruster_biped.train.scenarios import TRAINING
from thruster_biped.train.sweep.statistics import COMPARED, METRICS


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


#: The action channels in words, for the figure's labels.
CHANNEL_WORDS = {"full": "thrust + hip torques", "thrust": "thrust only"}
#: The compared metrics in words, for the figure's legend.
COMPARED_WORDS = {"success": "success", "invariance": "window-end error", "speed_error": "|speed error|",
                  "cot": "cost of transport"}


def config_label(config: str, kind: str) -> str:
    """A configuration's name as the figure shows it: a baseline's short label (policy_spec), a
    learned configuration's algorithm, channels, reference and (when not nominal) training
    scenario and extra env keywords in words, one per line."""
    if kind == "baseline":
        return BASELINES[config].short_label if config in BASELINES else config
    algo, channels, reference, rest = (config.split("-", 3) + ["", "", "", ""])[:4]
    scenario = max((s for s in TRAINING if rest == s or rest.startswith(f"{s}-")), key=len, default=rest)
    extra = rest[len(scenario) + 1:]
    words = [algo.upper(), CHANNEL_WORDS.get(channels, channels), f"{reference} actions"]
    words += [f"trained: {scenario}"] if scenario != "nominal" else []
    return "\n".join(words + ([extra] if extra else []))


def plot_summary(summary: dict[str, Any], path: Path) -> None:
    """Top row, one panel per metric: each learned configuration's seeds (dots) and IQM with its
    interval (square), each baseline a dashed line, under one legend. Below, one panel per learned
    configuration: the probability that its seed improves on each baseline of its channels, a row
    per baseline and a marker per compared metric."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    learned = [c for c in summary["configs"] if c["kind"] == "learned"]
    baselines = [c for c in summary["configs"] if c["kind"] == "baseline"]
    improvement = {c["config"]: [r for r in summary["improvement"] if r["config"] == c["config"] and r["metrics"]]
                   for c in learned}
    faceted = [c for c in learned if improvement[c["config"]]]
    columns = min(len(faceted), 2 if len(faceted) <= 4 else 3)
    facet_rows = -(-len(faceted) // columns) if faceted else 0
    facet_height = max((len(improvement[c["config"]]) for c in faceted), default=0) * 0.5 + 1.6
    top_height, legend_height = 4.8, 1.5
    fig = plt.figure(figsize=(3.3 * len(METRICS), top_height + legend_height + facet_rows * facet_height))
    grid = fig.add_gridspec(2 + facet_rows, 1, hspace=0.05,
                            height_ratios=[top_height, legend_height, *[facet_height] * facet_rows])
    top = grid[0].subgridspec(1, len(METRICS), wspace=0.35)
    axes = [fig.add_subplot(top[0, i]) for i in range(len(METRICS))]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    baseline_color = {b["config"]: colors[(j + 1) % len(colors)] for j, b in enumerate(baselines)}
    ticks = [config_label(c["config"], "learned") for c in learned]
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
        for b in baselines:
            s = b.get("metrics", {}).get(m.key)
            if s and "iqm" in s:
                ax.axhline(s["iqm"], ls="--", lw=1, color=baseline_color[b["config"]])
        ax.set_xticks(range(len(learned)), ticks, fontsize=7)
        ax.set_xlim(-0.6, len(learned) - 0.4)
        ax.set_title(m.label, fontsize=9)
        ax.grid(alpha=0.3, axis="y")
    handles = [Line2D([], [], ls="", marker="o", ms=3, color="0.4", label="a training seed"),
               Line2D([], [], ls="", marker="s", color="tab:blue", label="IQM over the seeds, 95 % CI")]
    handles += [Line2D([], [], ls="--", lw=1, color=baseline_color[b["config"]], label=config_label(b["config"], "baseline"))
                for b in baselines]
    band = fig.add_subplot(grid[1])
    band.axis("off")
    band.add_artist(band.legend(handles=handles, fontsize=8, ncol=min(len(handles), 3), loc="lower left",
                                bbox_to_anchor=(0.0, 0.3), frameon=False))
    if faceted:
        metrics = [Line2D([], [], ls="-", marker="o", ms=4, color=colors[j], label=COMPARED_WORDS[k])
                   for j, k in enumerate(COMPARED)]
        band.legend(handles=metrics, fontsize=8, ncol=2, loc="lower right", bbox_to_anchor=(1.0, 0.3), frameon=False,
                    title="probability of improvement (below) on", title_fontsize=8)
    if faceted:
        below = grid[2:].subgridspec(facet_rows, columns, wspace=0.45, hspace=0.8)
        for n, c in enumerate(faceted):
            ax = fig.add_subplot(below[n // columns, n % columns])
            rows = improvement[c["config"]]
            for y, r in enumerate(rows):
                for j, k in enumerate(COMPARED):
                    if k not in r["metrics"]:
                        continue
                    p, (lo, hi) = r["metrics"][k]["p"], r["metrics"][k]["ci"]
                    offset = (j - (len(COMPARED) - 1) / 2) * 0.15
                    ax.errorbar(p, y + offset, xerr=[[p - lo], [hi - p]], fmt="o", ms=4, color=colors[j], capsize=2)
            ax.set_yticks(range(len(rows)), [f"vs {config_label(r['baseline'], 'baseline')}" for r in rows], fontsize=7)
            ax.set_ylim(len(rows) - 0.5, -0.5)
            ax.axvline(0.5, color="0.5", lw=1, ls=":")
            ax.set_xlim(-0.02, 1.02)
            ax.set_title(config_label(c["config"], "learned").replace("\n", ", "), fontsize=8)
            ax.set_xlabel("P(a seed does better than the baseline), 95 % CI", fontsize=8)
            ax.grid(alpha=0.3, axis="x")
    fig.subplots_adjust(left=0.12, right=0.97, top=0.96, bottom=0.06)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> Path:
    """``python -m thruster_biped.train.sweep.report SUMMARY.json OUT.png``: redraws a sweep's
    summary figure from its ``summary.json`` (scripts/make_docs.py draws
    docs/figures/main_sweep_summary.png from the main job's bundle the same way)."""
    import argparse

    p = argparse.ArgumentParser(description=main.__doc__)
    p.add_argument("summary", type=Path, help="a sweep's summary.json")
    p.add_argument("out", type=Path, help="the PNG to write")
    args = p.parse_args(argv)
    plot_summary(json.loads(args.summary.read_text()), args.out)
    print(f"wrote {args.out}")
    return args.out


if __name__ == "__main__":
    main()
