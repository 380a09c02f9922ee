"""Compare learned policies with baselines point by point in a benchmark's results, and pick one
policy among training seeds by a rule fixed before their results are seen.

    python train/select_policy.py runs/main/robust-gait/validation/results.json \\
        --candidates runs/main/robust-gait/seed0/final_model.zip runs/main/robust-gait/seed1/final_model.zip \\
        --references "nmpc:thrusters=pair,thrust_phases=gait" "nmpc-full:thrusters=pair,thrust_phases=gait" \\
        --copy-to runs/main/robust-gait/selected

``results.json`` is what train/benchmark.py writes: one row per policy and scenario point. A
point is a scenario and its value on the scenario's axis. At each point the bar is the best
success of the ``--references``. A candidate *misses* a point where its success is below the bar.
It is *ahead* where its success is above it. The rule ranks the candidates by, in turn:

1. the fewest misses;
2. the largest sum over the points of success minus the bar (more success where it ties on misses);
3. the order given (the lowest training seed, when they are given in seed order).

The first candidate is the selection. Use the rule on **validation** seeds
(``benchmark.py --seed-base 20000``), disjoint from the benchmark's seeds (10000 on), and report
the selected policy on the benchmark's seeds. Run on the benchmark's own results without
``--copy-to``, it prints the same point-by-point comparison there, as a report and not as a choice.

``--copy-to`` copies the selected checkpoint with its VecNormalize statistics and ``run.json`` into
that folder, and writes ``selection.json`` there: the rule, each candidate's misses and margin,
the selection. Prints the table of every point (bar, candidates' successes, ``-`` for a miss and
``+`` where it is ahead) and the ranking.

**Paired counts** (a report beside the rule, which they do not change). Every policy of one
benchmark meets the same plant and start on each seed, so a candidate's episodes pair up with the
best reference's (``episode_success`` in the results; the first given of the references with the
best success at the point). At each point the report counts the seeds the reference walks and the
candidate does not (*lost*) and the reverse (*won*), with the exact two-sided sign test's p-value
on them (McNemar's test: under "the two policies walk alike" each of the ``lost + won`` discordant
seeds goes either way with probability 1/2), and the 95 % Wilson interval of each success rate.
One slip in 40 (0.975 against 1.00) has p = 1: such a miss is not evidence that the candidate walks
worse; a p below 0.05 with more lost than won is.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
from pathlib import Path
from typing import Any

from thruster_biped.train.benchmark import learned_vecnormalize_path
from thruster_biped.train.policy_spec import short_name
from thruster_biped.train.scenarios import SCENARIOS

RULE = ("fewest points below the best reference's success; then the largest sum of success minus that best; "
        "then the order given")


def condition(pt: tuple[str, float]) -> Any:
    """What a point runs under: its env keywords in train/scenarios.py, so that two names of one
    condition (``strong-pushes 0.06`` and ``pushes 0.06``) count once; the name for an unknown one."""
    for point in SCENARIOS[pt[0]].points if pt[0] in SCENARIOS else ():
        if point.value == pt[1]:
            return tuple(sorted(point.env_kwargs.items()))
    return pt


def points(rows: list[dict[str, Any]]) -> list[tuple[str, float]]:
    """The scenario points of ``rows`` in their order of appearance, one per condition."""
    firsts: dict[Any, tuple[str, float]] = {}
    for r in rows:
        firsts.setdefault(condition((r["scenario"], r["value"])), (r["scenario"], r["value"]))
    return list(firsts.values())


def success_table(rows: list[dict[str, Any]], policies: list[str]) -> dict[str, dict[tuple[str, float], float]]:
    """``policy -> point -> success rate``; every policy must have a row at every point."""
    first = {condition(pt): pt for pt in points(rows)}
    table: dict[str, dict[tuple[str, float], float]] = {p: {} for p in policies}
    for r in rows:
        if r["policy"] in table:
            table[r["policy"]].setdefault(first[condition((r["scenario"], r["value"]))], r["success_rate"])
    for p in policies:
        missing = [point_name(pt) for pt in points(rows) if pt not in table[p]]
        if missing:
            raise SystemExit(f"{p}: no results at {', '.join(missing) if table[p] else 'any point'} (policies in the file: "
                             f"{', '.join(dict.fromkeys(r['policy'] for r in rows))})")
    return table


def compare(rows: list[dict[str, Any]], candidates: list[str], references: list[str]) -> list[dict[str, Any]]:
    """Each candidate's misses, points ahead and margin against the best reference, ranked by the rule."""
    table = success_table(rows, candidates + references)
    pts = points(rows)
    bar = {pt: max(table[r][pt] for r in references) for pt in pts}
    scores = []
    for order, c in enumerate(candidates):
        scores.append({
            "policy": c,
            "misses": [list(pt) for pt in pts if table[c][pt] < bar[pt]],
            "ahead": [list(pt) for pt in pts if table[c][pt] > bar[pt]],
            "margin": sum(table[c][pt] - bar[pt] for pt in pts),
            "order": order,
        })
    # Successes are multiples of 1/episodes: a margin's rounding error is far below one episode.
    return sorted(scores, key=lambda s: (len(s["misses"]), -round(s["margin"], 9), s["order"]))


def sign_test(lost: int, won: int) -> float:
    """Exact two-sided sign test (McNemar's exact test) of ``lost`` against ``won`` discordant pairs:
    ``min(1, 2 P[X <= min(lost, won)])`` for ``X ~ Binomial(lost + won, 1/2)``; 1 without discordance."""
    n, k = lost + won, min(lost, won)
    return min(1.0, 2.0 * sum(math.comb(n, i) for i in range(k + 1)) / 2.0**n) if n else 1.0


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """The Wilson score interval of a success rate (95 % for the default ``z``); (0, 1) for n = 0."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def episodes_table(rows: list[dict[str, Any]], policies: list[str]) -> dict[str, dict[tuple[str, float], tuple[int, list[bool]]]]:
    """``policy -> point -> (seed_base, episode outcomes)`` for the rows that record their episodes."""
    first = {condition(pt): pt for pt in points(rows)}
    table: dict[str, dict[tuple[str, float], tuple[int, list[bool]]]] = {p: {} for p in policies}
    for r in rows:
        if r["policy"] in table and r.get("episode_success"):
            table[r["policy"]].setdefault(first[condition((r["scenario"], r["value"]))],
                                          (int(r.get("seed_base", 10_000)), [bool(v) for v in r["episode_success"]]))
    return table


def paired(rows: list[dict[str, Any]], candidates: list[str], references: list[str]) -> list[dict[str, Any]]:
    """At each point, each candidate's episodes against the best reference's on the same seeds:
    lost, won, the sign test's p-value and both success rates' Wilson intervals. Points where
    either side has no recorded episodes, or their seeds differ, are left out."""
    success = success_table(rows, candidates + references)
    episodes = episodes_table(rows, candidates + references)
    out = []
    for pt in points(rows):
        best = max(references, key=lambda r: success[r][pt])  # the first of the best
        if pt not in episodes[best]:
            continue
        ref_base, ref_eps = episodes[best][pt]
        for c in candidates:
            if pt not in episodes[c] or episodes[c][pt][0] != ref_base or len(episodes[c][pt][1]) != len(ref_eps):
                continue
            eps = episodes[c][pt][1]
            lost = sum(r and not e for r, e in zip(ref_eps, eps))
            won = sum(e and not r for r, e in zip(ref_eps, eps))
            out.append({"point": list(pt), "policy": c, "reference": best, "episodes": len(eps), "lost": lost, "won": won,
                        "p_value": sign_test(lost, won), "interval": list(wilson_interval(sum(eps), len(eps))),
                        "reference_interval": list(wilson_interval(sum(ref_eps), len(ref_eps)))})
    return out


def paired_report(pairs: list[dict[str, Any]]) -> str:
    if not pairs:
        return "paired counts: the results record no episodes (benchmark.py before episode_success)"
    lines = ["paired against the best reference on the same seeds (lost: the reference walks, the candidate slips; "
             "won: the reverse; p: exact sign test; 95 % Wilson intervals):"]
    for q in pairs:
        lo, hi = q["interval"]
        rlo, rhi = q["reference_interval"]
        flag = "  worse (p < 0.05)" if q["p_value"] < 0.05 and q["lost"] > q["won"] else (
            "  better (p < 0.05)" if q["p_value"] < 0.05 else "")
        lines.append(f"  {point_name(tuple(q['point'])):20} {short_name(q['policy'])[-22:]:>22} vs {short_name(q['reference'])[-22:]:<22} "
                     f"lost {q['lost']:>3} won {q['won']:>3} p {q['p_value']:.3f}  [{lo:.3f}, {hi:.3f}] vs [{rlo:.3f}, {rhi:.3f}]{flag}")
    return "\n".join(lines)


def point_name(pt: tuple[str, float]) -> str:
    scenario, value = pt
    return f"{scenario} {value:g}" if value else scenario


def report(rows: list[dict[str, Any]], candidates: list[str], references: list[str], ranked: list[dict[str, Any]]) -> str:
    table = success_table(rows, candidates + references)
    names = [short_name(p)[-22:] for p in candidates]
    head = f"{'point':22} {'best ref.':>9} " + " ".join(f"{n:>23}" for n in names)
    lines = [f"bar: the best of {', '.join(short_name(r) for r in references)}", head, "-" * len(head)]
    for pt in points(rows):
        bar = max(table[r][pt] for r in references)
        cells = []
        for c in candidates:
            s = table[c][pt]
            cells.append(f"{s:>22.3f}{'-' if s < bar else '+' if s > bar else ' '}")
        lines.append(f"{point_name(pt):22} {bar:>9.3f} " + " ".join(cells))
    lines.append(f"\nranked by the rule ({RULE}):")
    for s in ranked:
        missed = ", ".join(point_name((sc, v)) for sc, v in s["misses"]) or "none"
        n = len(s["misses"])
        lines.append(f"  {short_name(s['policy'])}: {n} miss{'' if n == 1 else 'es'} ({missed}); ahead at {len(s['ahead'])} points; "
                     f"margin {s['margin']:+.3f}")
    return "\n".join(lines)


def copy_checkpoint(policy: Path, out: Path) -> None:
    """The checkpoint, its VecNormalize statistics and its run folder's ``run.json`` into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    shutil.copy2(policy, out / "final_model.zip")
    stats = learned_vecnormalize_path(policy)
    if stats.exists():
        shutil.copy2(stats, out / "final_model_vecnormalize.pkl")
    run = policy.parent / "run.json"
    if run.exists():
        shutil.copy2(run, out / "run.json")


def main(argv: list[str] | None = None) -> dict[str, Any]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("results", type=Path, help="a results.json of train/benchmark.py")
    p.add_argument("--candidates", nargs="+", required=True, help="learned policies (as named in the results), in seed order")
    p.add_argument("--references", nargs="+", required=True, help="baselines whose best success at each point is the bar")
    p.add_argument("--copy-to", type=Path, default=None,
                   help="copy the selected checkpoint here and write selection.json (default: only print the comparison)")
    args = p.parse_args(argv)
    rows = json.loads(args.results.read_text())
    ranked = compare(rows, args.candidates, args.references)
    print(report(rows, args.candidates, args.references, ranked))
    pairs = paired(rows, args.candidates, args.references)
    print("\n" + paired_report(pairs))
    selection = {"results": str(args.results), "rule": RULE, "references": args.references, "ranked": ranked,
                 "selected": ranked[0]["policy"], "paired": pairs}
    if args.copy_to is not None:
        copy_checkpoint(Path(selection["selected"]), args.copy_to)
        (args.copy_to / "selection.json").write_text(json.dumps(selection, indent=2))
        print(f"\nselected: {selection['selected']} (copied to {args.copy_to})")
    return selection


if __name__ == "__main__":
    main()
