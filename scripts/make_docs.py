"""Writes the documentation's generated parts, so that no number in README.md or docs/ is typed
by hand and the env's documentation has one source:

- README.md: each block between ``<!-- generated:NAME -->`` and ``<!-- /generated:NAME -->``
  (the results tables and the commands' measured times), from the committed bundles in
  ``results/``;
- docs/results.md, whole, from ``results/main-job.json`` (every table of the main job, its
  machine and its command), with its figures ``docs/figures/main_*.png``;
- docs/benchmarks.md's generated blocks, from ``results/env-speed.json``,
  ``results/training-profile.json`` and ``results/learning-curves.json`` (with its figure
  ``docs/figures/learning_curves.png``);
- docs/MODEL.md's measured tables, from ``results/numerical_ends.json`` and
  ``results/nmpc_label_gap.json``;
- docs/training.md's distillation tables, from ``results/distillation.json``,
  ``results/pair-distillation.json`` and ``results/pair-distillation-thrust-weight.json``;
- docs/study.md, whole, from ``results/reproduce.json`` (every block of the complete study), once
  that bundle is committed;
- docs/environment.md, whole, from the docstring of ``thruster_biped.env.ThrusterBipedEnv``
  (from ``## Description`` on), as Gymnasium generates its environment pages.

    python scripts/make_docs.py            # write them
    python scripts/make_docs.py --check    # exit 1 if a committed file differs from what it would write

The check compares the text files (the figures are redrawn only when writing: their bytes depend
on the installed matplotlib).
"""

from __future__ import annotations

import re
import sys
import textwrap
from pathlib import Path
from typing import Callable

from thruster_biped.train import bundle, report, select_policy
from thruster_biped.train import curves as learning_curves
from thruster_biped.train.behaviour_cloning import BehaviourCloning
from thruster_biped.train.policy_spec import BASELINES, short_name
from thruster_biped.train.scenarios import SCENARIOS
from thruster_biped.train.sweep.report import plot_summary

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "results"


def _minutes(seconds: float) -> str:
    return f"{seconds / 60:.0f} min" if seconds >= 90 else f"{seconds:.0f} s"


def commands_block(main: dict, tests: dict | None) -> str:
    test_time = (f"{_minutes(tests['wall_seconds']['total'])} ({tests['where']})" if tests else "not measured")
    return "\n".join([
        "| what | command | wall time, installs included (2 cores) |",
        "| --- | --- | --- |",
        f"| the main job: train, benchmark against the NMPCs, print the table, write the figures | "
        f"`bash scripts/main-job.sh` | {_minutes(main['wall_seconds']['total'])} |",
        f"| all tests | `bash scripts/test-all.sh` | {test_time} |",
        "| the complete study: every block, 5 training seeds, every scenario | `bash scripts/reproduce.sh` | "
        + (f"{_minutes(reproduce['wall_seconds']['total'])} (every block's tables: [docs/study.md](docs/study.md))"
           if (reproduce := _bundle("reproduce.json")) else "not yet measured at this version") + " |",
    ])


def _bundle(name: str) -> dict | None:
    path = RESULTS / name
    return bundle.read(path) if path.is_file() else None


def _iqm(main: dict, config: str, metric: str) -> float:
    c = next(c for c in main["paper_channels"]["summary"]["configs"] if c["config"] == config)
    return c["metrics"][metric]["iqm"]


def paper_sentence(main: dict) -> str:
    """What the paper-channel table says, in numbers read from it."""
    learned = next(c["config"] for c in main["paper_channels"]["summary"]["configs"] if c["kind"] == "learned")
    error = _iqm(main, learned, "invariance")
    window, impact = _iqm(main, "nmpc-full", "invariance"), _iqm(main, "nmpc-full-impact", "invariance")
    trials = main["paper_channels"]["trials"]
    latency = {t["config"]: t["metrics"]["latency_single_ms"] for t in trials if t["kind"] == "baseline"}
    learned_latency = report._median([t["metrics"]["latency_single_ms"] for t in trials if t["kind"] == "learned"])
    return (f"The learned policy ends its windows {window / error:.1f}x closer to the zero-dynamics manifold than the "
            f"paper's window-only NMPC, and {error / impact:.0f}x farther than the NMPC that plans across the impact, "
            f"whose decision takes {latency['nmpc-full-impact'] / learned_latency:.0f}x as long.")


def robustness_sentence(main: dict) -> str:
    """What the robustness table says at its strongest push, in numbers read from it."""
    rows = [r for r in main["robustness"]["results"] if r["scenario"] != "nominal"]
    top = max(r["value"] for r in rows if "pushes" in r["scenario"])
    at = {r["policy"]: r for r in rows if "pushes" in r["scenario"] and r["value"] == top}
    learned = next(r for p, r in at.items() if p.endswith(".zip"))
    nmpc = next(r for p, r in at.items() if p.startswith("nmpc"))
    alone = next(r for p, r in at.items() if p.startswith("default"))
    n = learned["episodes"]
    walked = lambda r: round(r["success_rate"] * n)  # noqa: E731
    return (f"At pushes of up to {top:g} N s the learned policy walks {walked(learned)} of {n} seeds, the NMPC "
            f"{walked(nmpc)} and the policy's reference alone {walked(alone)}: the corrections, not the reference, "
            f"make the difference, although the shield applies the reference's input in "
            f"{100 * learned['shielded_fraction']:.0f} % of the learned policy's steps.")


def distillation_sentence(d: dict) -> str:
    """The README's line on distillation, from results/distillation.json."""
    by_role = {r["role"]: r for r in d["summary"]}
    expert, student, tuned = by_role["expert"], by_role["distilled"], by_role["fine-tuned"]
    err = student["mean_invariance"]
    return (f"Distilled from the NMPC that plans across the impact (`train/distill.py`, behaviour cloning then "
            f"DAgger; {student['seeds']} seeds in {student['train_seconds'] / 60:.0f} min each), a network ends its "
            f"windows at {err['iqm']:.4f} [{err['low']:.4f}, {err['high']:.4f}] rad against the expert's "
            f"{expert['mean_invariance']['iqm']:.4f}; the worst seed walks {student['worst_success']:.0%} of the held-out "
            f"seeds, and it decides {expert['latency_single_ms']['iqm'] / student['latency_single_ms']['iqm']:.0f}x faster "
            f"than the expert; "
            + _fine_tuning_clause(d, tuned)
            + f" ([docs/training.md](docs/training.md), `{d['command']}`).")


def _fine_tuning_clause(d: dict, tuned: dict) -> str:
    """The README's words on the fine-tuned policies: their nominal error and, where the study ran
    them, their success under mismatch and sensor noise against the distilled networks' and the expert's."""
    scenario = d["settings"].get("fine_tune_scenario", "nominal")
    under = "" if scenario == "nominal" else f" under `{scenario}`"
    text = f"PPO fine-tuning{under} ends at {tuned['mean_invariance']['iqm']:.4f}"

    def success(role: str, name: str) -> float | None:
        rates = [p["success_rate"] for r in d["rows"] if r["role"] == role for p in r.get("scenarios", [])
                 if p["scenario"] == name]
        return sum(rates) / len(rates) if rates else None

    parts = []
    for name, what in (("mismatch", "on mismatched plants"), ("noise", "under sensor noise")):
        rates = [success(role, name) for role in ("fine-tuned", "distilled", "expert")]
        if None not in rates:
            parts.append(f"{rates[0]:.0%} {what} (distilled {rates[1]:.0%}, expert {rates[2]:.0%})")
    return text + (f" and walks {' and '.join(parts)}, means over seeds" if parts else "")


def readme_blocks(main: dict, distillation: dict) -> dict[str, str]:
    s = main["settings"]
    pushes = report.survived(main)
    learned = next(p for p in pushes if p.endswith(".zip"))
    nmpc = next(p for p in pushes if p.startswith("nmpc"))
    return {
        "commands": commands_block(main, _bundle("test-command.json")),
        "paper-table": "\n\n".join([
            f"The paper's robot and channels: {s['paper_seeds']} training seeds of {s['timesteps']:,} env steps, "
            f"{s['eval_seeds']} held-out seeds of {s['gait_steps']} gait steps each.",
            report.paper_table(main), paper_sentence(main)]),
        "distillation": distillation_sentence(distillation),
        "robustness-table": "\n\n".join([
            f"Two thrusters through the whole gait: success on {s['robust_seeds']} held-out seeds per condition "
            f"[95 % Wilson interval]. The largest push walked on 90 % of seeds: {pushes[learned]:g} N s for the "
            f"learned policy, {pushes[nmpc]:g} N s for the NMPC.",
            report.robustness_table(main), robustness_sentence(main)]),
        "machine": f"Measured by `bash scripts/main-job.sh` on {report.machine(main)}; every table of that run is "
                   f"in [docs/results.md](docs/results.md).",
    }


def results_page(main: dict) -> str:
    s = main["settings"]
    return "\n\n".join([
        "# Results",
        "<!-- Generated by scripts/make_docs.py from results/main-job.json: edit those, not this page. -->",
        f"From `{main['command']}` on {report.machine(main)}. The bundle, `results/main-job.json`, holds every "
        "number below and the commit, seeds, settings and package versions of the run.",
        "## The paper's channels",
        f"PPO with train/train.py's defaults (residual actions around the built-in reference), {s['paper_seeds']} "
        f"training seeds of {s['timesteps']:,} env steps each, against the NMPCs of the same channels and the default "
        f"thrust law, on {s['eval_seeds']} held-out seeds (from {s['seed_base']}) of {s['gait_steps']} gait steps. "
        "The learned row is the interquartile mean over training seeds with its 95 % stratified-bootstrap interval "
        "(rliable); a baseline is deterministic, one value. The training time is each seed's wall time in the job, "
        "where every training shares the two cores. The window-end error is the invariance error of "
        "docs/MODEL.md §9 at each window's end; the cost of transport counts the hip motors' work and the "
        "thrusters' energy (docs/MODEL.md §15).",
        report.paper_table(main),
        "The probability that a training seed does better than the baseline (rliable's P(X > Y)), "
        "with its 95 % interval:",
        report.improvement_table(main),
        "![The paper's channels](figures/main_paper_channels.png)",
        "## Robustness",
        f"The robot with two thrusters acting through the whole gait. One PPO policy (training seed "
        f"{s['pair_seed']}, {s['pair_timesteps']:,} env steps) trained under model mismatch and pushes: residual actions around the NMPC baseline's "
        "stance guard, applied only where they keep the guard's margins (the shield). Beside it, its reference "
        "alone (what the policy adds to it) and the same robot's full NMPC with its stance guard. "
        f"Success on {s['robust_seeds']} held-out seeds per condition, with 95 % Wilson intervals; the shield's "
        "share of the learned policy's steps in the last column.",
        report.robustness_table(main),
        "On the nominal gait:",
        report.behaviour_table(main),
        "![Robustness](figures/main_robustness.png)",
        "## Wall time",
        report.wall_table(main),
    ]) + "\n"


def _study_label(policy: str) -> str:
    """A policy's name in the complete study's tables: a baseline's short label; a checkpoint by
    its role in scripts/reproduce.sh's folders."""
    if not policy.endswith(".zip"):
        return BASELINES[policy].short_label if policy in BASELINES else policy
    folder, _, run = short_name(policy).rpartition("/")
    roles = {"full": "PPO, paper's channels (seed 0)", "thrust": "PPO, thrust only (seed 0)",
             "robust": "PPO under mismatch + pushes"}
    if run in roles:
        return roles[run]
    seed = run.removeprefix("seed")
    return {"robust-gait": f"PPO around the guard, shielded, seed {seed}", "gait": f"PPO, all thrust, seed {seed}",
            "selected": "PPO around the guard, shielded (selected)"}.get(folder, short_name(policy))


def _walked(r: dict) -> str:
    return f"{round(r['success_rate'] * r['episodes'])}/{r['episodes']}"


def _points_table(rows: list[dict], policies: list[str]) -> str:
    """Success (seeds walked of seeds run) at every scenario point of ``rows``, one column per policy;
    a condition that two scenarios share (a push of 0.06 N s) once."""
    by = {(r["scenario"], r["value"], r["policy"]): r for r in rows}
    body = [[report.point_name(sc, v), *[_walked(r) if (r := by.get((sc, v, p))) else "–" for p in policies]]
            for sc, v in select_policy.points(rows)]
    return report._table(["condition", *map(_study_label, policies)], body)


def _nominal_table(rows: list[dict]) -> str:
    """What each policy of a benchmark does on the nominal gait."""
    body = [[_study_label(r["policy"]), _walked(r), report._num(r["mean_invariance"], 4), report._num(r["speed"], 3),
             report._num(100 * r["speed_error"], 1), report._num(r["cost_of_transport"], 2),
             report._num(r["min_friction_margin"], 2), report._num(r["shielded_fraction"], 2),
             report._num(r["latency_single_ms"], 4)]
            for r in rows if r["scenario"] == "nominal"]
    return report._table(["policy (nominal gait)", "success", "window-end error [rad]", "speed [m/s]",
                          "speed error [%]", "cost of transport", "min friction margin [N]", "shielded steps",
                          "latency [ms/call]"], body)


def _sweep_table(summary: dict) -> str:
    """Each configuration of a sweep: the IQM over its training seeds [95 % interval], the worst seed's success."""
    body = []
    for c in summary["configs"]:
        m = c.get("metrics", {})
        worst = min(m["success"]["per_seed"]) if "success" in m else None
        name = c["config"] + ("" if c["kind"] == "learned" else " (baseline)")
        body.append([name, f"{m['success']['n'] if 'success' in m else 0}/{c['trials']}", report._num(worst, 2),
                     report._ci(m.get("invariance"), 4), report._ci(m.get("speed"), 3), report._ci(m.get("cot"), 2)])
    return report._table(["configuration", "seeds", "success (worst seed)", "window-end error [rad] (IQM)",
                          "speed [m/s] (IQM)", "cost of transport (IQM)"], body)


def _selection(sel: dict) -> str:
    ranked = [f"{_study_label(c['policy'])}: {len(c['misses'])} points missed, margin {c['margin']:+.2f}"
              for c in sel["ranked"]]
    return (f"Selected on the validation seeds by train/select_policy.py's rule ({sel['rule']}): "
            f"**{_study_label(sel['ranked'][0]['policy'])}**. The ranking: " + "; ".join(ranked) + ".")


def study_page(rep: dict) -> str:
    """docs/study.md: every block of the complete study, from results/reproduce.json."""
    s, res = rep["settings"], rep["results"]
    full, thrust = res["full/benchmark/results.json"], res["thrust/benchmark/results.json"]
    robust, gait = res["robust/benchmark/results.json"], res["gait/benchmark/results.json"]
    pushes = report.survived({"robustness": {"results": robust}})
    policies = lambda rows: list(dict.fromkeys(r["policy"] for r in rows))  # noqa: E731
    pair = [p for p in policies(robust) if "thrusters=pair" in p or "/robust-gait/" in p]
    paper = [p for p in policies(robust) if p not in pair]
    gait_pushes = report.survived({"robustness": {"results": gait}})
    return "\n\n".join([
        "# The complete study",
        "<!-- Generated by scripts/make_docs.py from results/reproduce.json: edit those, not this page. -->",
        f"From `{rep['command']}` on {report.machine(rep)}: {s['sweep_seeds']} training seeds per configuration of "
        f"{s['timesteps']:,} env steps each; {s['held_out_seeds']} held-out seeds (from {full[0]['seed_base']}) for the "
        f"nominal benchmarks, {s['robust_seeds']} per scenario point for the robustness block, an episode a seed. The "
        "bundle, `results/reproduce.json`, holds every number below with the commit and the package versions; the "
        "[main job](results.md) runs a subset of it.",
        "## Wall time",
        report.wall_table(rep),
        "## 1. The sweep",
        "PPO with train/train.py's defaults in the paper's channels (`full`) and in the thrust-only channel, against "
        "the NMPCs of each channel set, on the held-out seeds (train/sweep.py; IQM over training seeds with 95 % "
        "stratified-bootstrap intervals, a baseline is deterministic: one value).",
        _sweep_table(res["sweep/summary.json"]),
        "## 2. Seed 0 against every baseline",
        "The paper's channels:", _nominal_table(full), "Thrust only:", _nominal_table(thrust),
        "## 3. Robustness: every scenario, both robots",
        f"Seeds walked of {s['robust_seeds']} at each point of every scenario of [scenarios.md](scenarios.md). "
        "The paper's robot (one thruster, window only):",
        _points_table(robust, paper),
        "The pair robot (two thrusters through the whole gait), with every training seed of its learned policy:",
        _points_table(robust, pair),
        _selection(res["robust-gait/selected/selection.json"]),
        "The largest push walked on 90 % of seeds (every smaller push too): "
        + ", ".join(f"{_study_label(p)} {v:g} N s" for p, v in pushes.items()) + ".",
        "On the nominal gait:", _nominal_table(robust),
        "## 4. Thrust through the whole gait, learned without a guard",
        "PPO on the pair robot, thrust only, thrusting through the whole gait: residual actions around the default "
        "law in the window and the whole thrust in single support (no stance guard, no shield), trained under pushes "
        f"(train.py `--scenario hard-pushes`), {s['gait_seeds']} training seeds, beside the pair robot's guarded NMPC "
        f"and the window-only policies, {s['held_out_seeds']} seeds per point:",
        _points_table(gait, policies(gait)),
        "The largest push walked on 90 % of seeds: "
        + ", ".join(f"{_study_label(p)} {v:g} N s" for p, v in gait_pushes.items()) + ".",
        "On the nominal gait:", _nominal_table(gait),
        "## 5. Distillation",
        "With train/distill.py's defaults at the study's commit (in the bundle); "
        "[training.md](training.md#distillation-from-the-nmpc-then-fine-tuning) has the distillation study of the "
        "current defaults.",
        distillation_block(res["distillation/results.json"]),
    ]) + "\n"


def profile_block(profile: dict) -> str:
    m = profile["provenance"]["machine"]
    rows = ["| part | what | seconds | share of `learn` |", "| --- | --- | --- | --- |"]
    rows += [f"| {r['part']} | {r['what']} | {r['seconds']:.1f} | {100 * r['share']:.1f} % |" for r in profile["rows"]]
    return "\n".join([
        f"`{profile['command']}` on {profile['provenance']['date'][:10]}: {m['cpu']}, {m['cores']} cores; the recipe "
        f"{profile['recipe']}; "
        f"{profile['env_steps_per_second']:,.0f} env steps a second under the profiler. The parts nest: the "
        "rollouts hold the env step (the simulator and the wrappers) and the policy's forward pass.", "", *rows])


def curves_block(curves: dict) -> str:
    """The recipes' learning curves, summarised: throughput, the final models on the held-out
    seeds, and the time to the target on the validation seeds."""
    s, m = curves["settings"], curves["provenance"]["machine"]
    rows = ["| recipe | env steps / s | training [s] | held-out error (IQM) | held-out success (worst seed) | "
            "speed [m/s] (IQM) | time to target [s] |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in curves["summary"]:
        reached = (f"{r['time_to_target']:.0f} ({r['steps_to_target']:,} steps)" if r["time_to_target"] is not None
                   else "not reached")
        rows.append(f"| {r['recipe']}: {r['label']} | {r['env_steps_per_second']:,.0f} | {r['train_seconds']:.0f} | "
                    f"{r['held_out_window_error']:.4f} | {r['held_out_success']:.2f} | {r['held_out_speed']:.3f} | {reached} |")
    return "\n".join([
        f"`{curves['command']}` on {curves['provenance']['date'][:10]}: {m['cpu']}, {m['cores']} cores. "
        f"{s['seeds']} training seeds of {s['timesteps']:,} env steps per recipe; held out: {s['held_out_seeds']} "
        f"seeds from {s['held_out_seed_base']}, {s['gait_steps']} gait steps; the time to target is the median "
        f"wall time of the first checkpoint at which every seed walks its {s['eval_seeds']} validation seeds (from "
        f"{s['validation_seed_base']}) and the seeds' IQM window-end error is at most {s['target']:g} rad.",
        "", *rows])


def _interval(v: dict, digits: int) -> str:
    return f"{v['iqm']:.{digits}f} [{v['low']:.{digits}f}, {v['high']:.{digits}f}]"


def _fine_tuning_term(s: dict) -> str:
    """The fine-tuning's behaviour-cloning term of a distillation bundle's settings (``fine_tune_bc``,
    train.py's --bc options; bundles before it had ``fine_tune_bc_weight`` and ``..._half_life``)."""
    if s.get("fine_tune_bc"):
        bc = BehaviourCloning(Path("data"), **BehaviourCloning.parse_options(s["fine_tune_bc"]))
    elif s.get("fine_tune_bc_weight"):
        bc = BehaviourCloning(Path("data"), s["fine_tune_bc_weight"], s["fine_tune_bc_half_life"])
    else:
        return " (PPO alone)"
    return f" with a behaviour-cloning term of weight {bc.weight:g} halving every {bc.half_life:,.0f} env steps"


def _fine_tuning_scenario(s: dict) -> str:
    """The conditions the fine-tuning trained under (bundles before ``fine_tune_scenario``: nominal)."""
    name = s.get("fine_tune_scenario", "nominal")
    return "" if name == "nominal" else f" under train.py's `{name}` scenario"


def _fine_tuning_env(s: dict) -> str:
    """The env keywords of the fine-tuning alone (``fine_tune_env``, train.py's --env items)."""
    items = s.get("fine_tune_env") or []
    return f" with the env's {', '.join(f'`{item}`' for item in items)}" if items else ""


def distillation_block(d: dict) -> str:
    """The expert, the distilled and the fine-tuned policies: the IQM over training seeds with its
    interval, then every seed."""
    s, m = d["settings"], d["provenance"]["machine"]
    rows = ["| policy | seeds | success (worst seed) | window-end error [rad] | speed [m/s] | cost of transport | "
            "ms per decision | training [s] |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in d["summary"]:
        seconds = f"{r['train_seconds']:.0f}" if r["train_seconds"] is not None else "-"
        rows.append(f"| {r['role']} | {r['seeds']} | {r['worst_success']:.2f} | {_interval(r['mean_invariance'], 4)} | "
                    f"{_interval(r['speed'], 3)} | {_interval(r['cost_of_transport'], 2)} | "
                    f"{_interval(r['latency_single_ms'], 4)} | {seconds} |")
    seeds = ["| policy | success | window-end error [rad] | speed [m/s] | cost of transport | smallest friction margin | "
             "training [s] |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in d["rows"]:
        seconds = f"{r['train_seconds']:.0f}" if r["train_seconds"] is not None else "-"
        seeds.append(f"| {r['policy']} | {r['success_rate']:.2f} | {r['mean_invariance']:.4f} | {r['speed']:.3f} | "
                     f"{r['cost_of_transport']:.2f} | {r['min_friction_margin']:.3f} | {seconds} |")
    return "\n".join([
        f"`{d['command']}` on {d['provenance']['date'][:10]}: {m['cpu']}, {m['cores']} cores. The expert "
        f"`{s['expert']}`; {s['seeds']} training seeds, each distilled (train/distill.py's defaults"
        + (f", with `{s['distill_args']}`" if s.get("distill_args") else "")
        + ") and then "
        f"fine-tuned with PPO for {s['fine_tune_steps']:,} env steps{_fine_tuning_scenario(s)}{_fine_tuning_env(s)} at a learning rate of "
        f"{s['fine_tune_learning_rate']:g}"
        + _fine_tuning_term(s)
        + f"; {s['held_out_seeds']} held-out seeds from {s['held_out_seed_base']}, "
        f"{s['gait_steps']} gait steps. The IQM over the training seeds with its 95 % stratified-bootstrap "
        "interval; a decision is one call for one observation; the fine-tuned policies' training time includes "
        "their distillation.", "", *rows, "", "Every seed:", "", *seeds, *_distillation_scenarios(d)])


#: The pair robot's distillation studies in docs/training.md: block name -> bundle in results/.
PAIR_DISTILLATIONS = {"pair-distillation": "pair-distillation.json",
                      "pair-distillation-thrust-weight": "pair-distillation-thrust-weight.json"}


def training_blocks(distillation: dict) -> dict[str, str]:
    """docs/training.md's distillation studies: the paper's robot's, and the pair robot's gait
    thrust (each of its recipes whose bundle is committed)."""
    blocks = {"distillation": distillation_block(distillation)}
    for name, file in PAIR_DISTILLATIONS.items():
        if (pair := _bundle(file)):
            blocks[name] = distillation_block(pair)
    return blocks


def _distillation_scenarios(d: dict) -> list[str]:
    """Every policy's success under the study's robustness scenarios (none in bundles without them)."""
    policies = [r for r in d["rows"] if r.get("scenarios")]
    if not policies:
        return []
    points = [(p["scenario"], p["value"]) for p in policies[0]["scenarios"]]
    lines = ["", f"Success under the robustness scenarios ({{doc}}`scenarios`), on the same {d['settings']['held_out_seeds']} "
             "held-out seeds:", "", "| condition | " + " | ".join(r["policy"] for r in policies) + " |",
             "| --- |" + " --- |" * len(policies)]
    for i, (name, value) in enumerate(points):
        label = name if not SCENARIOS[name].axis else f"{name} {value:g}"  # a sweep's point names its value
        cells = []
        for r in policies:
            p = r["scenarios"][i]
            unbuilt = p["failures"].get("controller_unavailable", 0) == d["settings"]["held_out_seeds"]
            cells.append("cannot be built" if unbuilt else f"{p['success_rate']:.2f}")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def benchmark_blocks(speed: dict, profile: dict, curves: dict) -> dict[str, str]:
    p = speed["provenance"]
    m = p["machine"]
    rows = speed["rows"]
    hopper = next(r for r in rows if r["env"].startswith("Hopper"))["walking"]
    lines = ["| env | walking: env steps / s | vs Hopper-v5 | random actions: env steps / s | vs Hopper-v5 |",
             "| --- | --- | --- | --- | --- |"]
    for r in rows:
        lines.append(f"| {r['env']} | {r['walking']:,.0f} | {r['walking'] / hopper:.1f}x | {r['random']:,.0f} | "
                     f"{r['random'] / hopper:.1f}x |")
    return {"training-profile": profile_block(profile), "learning-curves": curves_block(curves), "env-speed": "\n".join([
        f"`{speed['command']}` on {p['date'][:10]}: {m['cpu']}, {m['cores']} cores, Python "
        f"{m['python']}, gymnasium {p['packages'].get('gymnasium')}. Each figure is the median of "
        f"{speed['repeats']} timed runs.", "", *lines])}


def model_blocks(ends: dict, gap: dict) -> dict[str, str]:
    """docs/MODEL.md's measured tables: the episode ends under random actions, and the running
    NMPC's distance from its history-independent label."""
    rows = ["| action mode | envs | seed | env steps | episode ends | `numerical` | terminations |",
            "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in ends["runs"]:
        reasons = ", ".join(f"{k} {v:,}" for k, v in sorted(r["terminations"].items()))
        rows.append(f"| {r['action_mode']} | {r['num_envs']} | {r['seed']} | {r['env_steps']:,} | {r['episode_ends']:,} | "
                    f"{r['numerical']} | {reasons} |")
    gap_rows = ["| horizon | action mode | episodes | window steps | gap mean | median | p95 | max | labels converged | "
                "iterations (mean) |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in gap["runs"]:
        gap_rows.append(f"| {r['horizon']} | {r['action_mode']} | {r['episodes']} | {r['window_steps']:,} | "
                        f"{r['gap_mean']:.4f} | {r['gap_median']:.4f} | {r['gap_p95']:.4f} | {r['gap_max']:.4f} | "
                        f"{100 * r['label_converged_share']:.0f} % | {r['label_iterations_mean']:.1f} |")
    return {
        "numerical_ends": f"`python {ends['script']}` (`results/numerical_ends.json`):\n\n" + "\n".join(rows),
        "nmpc_label_gap": f"`python {gap['script']}` (`results/nmpc_label_gap.json`, tolerance {gap['tolerance']:g}):\n\n"
                          + "\n".join(gap_rows),
    }


def environment_page() -> str:
    source = (ROOT / "envs" / "thruster_biped" / "env.py").read_text()
    doc = source[source.index("    ## Description"):source.index('    """\n\n    metadata')]
    # Sphinx roles read as literal text on GitHub: keep the name, as code.
    doc = re.sub(r":(?:class|func|meth|attr|mod|data):`~?([^`]+)`", r"`\1`", doc)
    return ("# The environment `ThrusterBiped-v0`\n\n"
            "<!-- Generated by scripts/make_docs.py from the docstring of thruster_biped.env.ThrusterBipedEnv. -->\n\n"
            + textwrap.dedent(doc).rstrip() + "\n")


BLOCK = re.compile(r"(<!-- generated:(?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- /generated:(?P=name) -->)", re.S)


def fill(text: str, blocks: dict[str, str], path: Path) -> str:
    """``text`` with each generated block's body replaced; every block named must be there."""
    found = set()

    def repl(m: re.Match) -> str:
        name = m.group("name")
        if name not in blocks:
            raise SystemExit(f"{path}: no generator for block {name!r}")
        found.add(name)
        return m.group(1) + blocks[name].rstrip("\n") + "\n" + m.group(4)

    out = BLOCK.sub(repl, text)
    missing = set(blocks) - found
    if missing:
        raise SystemExit(f"{path}: missing generated blocks {sorted(missing)}")
    return out


def outputs() -> dict[Path, Callable[[str], str]]:
    """Each generated file and how its new text follows from its current text."""
    main = bundle.read(RESULTS / "main-job.json")
    speed = bundle.read(RESULTS / "env-speed.json")
    profile = bundle.read(RESULTS / "training-profile.json")
    curves = bundle.read(RESULTS / "learning-curves.json")
    distillation = bundle.read(RESULTS / "distillation.json")
    ends, gap = bundle.read(RESULTS / "numerical_ends.json"), bundle.read(RESULTS / "nmpc_label_gap.json")
    return {
        ROOT / "docs" / "MODEL.md": lambda text: fill(text, model_blocks(ends, gap), ROOT / "docs" / "MODEL.md"),
        ROOT / "README.md": lambda text: fill(text, readme_blocks(main, distillation), ROOT / "README.md"),
        ROOT / "docs" / "results.md": lambda text: results_page(main),
        ROOT / "docs" / "benchmarks.md": lambda text: fill(text, benchmark_blocks(speed, profile, curves), ROOT / "docs" / "benchmarks.md"),
        ROOT / "docs" / "environment.md": lambda text: environment_page(),
        ROOT / "docs" / "training.md": lambda text: fill(text, training_blocks(distillation), ROOT / "docs" / "training.md"),
        **({ROOT / "docs" / "study.md": lambda text: study_page(reproduce)} if (reproduce := _bundle("reproduce.json"))
           else {}),
    }


def main(argv: list[str] | None = None) -> int:
    check = "--check" in (argv if argv is not None else sys.argv[1:])
    stale = []
    for path, make in outputs().items():
        old = path.read_text() if path.exists() else ""
        new = make(old)
        if new != old:
            stale.append(path.relative_to(ROOT))
            if not check:
                path.write_text(new)
    if check:
        if stale:
            print(f"out of date: {', '.join(map(str, stale))}: run python scripts/make_docs.py")
            return 1
        return 0
    main_bundle = bundle.read(RESULTS / "main-job.json")
    report.figures(main_bundle, ROOT / "docs" / "figures", prefix="main_")
    # The sweep's own summary figure, of the main job's sweep (its first lane).
    plot_summary(main_bundle["paper_channels"]["summary"], ROOT / "docs" / "figures" / "main_sweep_summary.png")
    learning_curves.plot(bundle.read(RESULTS / "learning-curves.json"), ROOT / "docs" / "figures" / "learning_curves.png")
    print(f"wrote {', '.join(map(str, stale)) or 'nothing new'}; figures docs/figures/main_*.png, learning_curves.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
