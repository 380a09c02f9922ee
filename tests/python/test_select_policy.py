"""train/select_policy.py: the rule that picks a policy among training seeds on validation results,
and its point-by-point comparison with the baselines."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from thruster_biped.train import benchmark
from thruster_biped.train import select_policy as select


def rows(table: dict[str, list[float]], pts: list[tuple[str, float]]) -> list[dict]:
    """Benchmark rows (only the fields the rule reads): ``policy -> success at each point``."""
    return [{"policy": p, "scenario": sc, "value": v, "success_rate": succ[i]}
            for i, (sc, v) in enumerate(pts) for p, succ in table.items()]


PTS = [("nominal", 0.0), ("pushes", 0.06), ("pushes", 0.12), ("friction", 0.24)]


def test_the_rule_ranks_by_misses_then_margin_then_order() -> None:
    table = {
        "ref-a": [1.0, 0.9, 0.5, 1.0],
        "ref-b": [1.0, 0.8, 0.6, 0.9],  # the bar: 1.0, 0.9, 0.6, 1.0
        "s0": [1.0, 1.0, 0.55, 1.0],  # one miss (0.12), margin +0.05
        "s1": [1.0, 1.0, 0.9, 0.95],  # one miss (mu), margin +0.35
        "s2": [1.0, 0.9, 0.6, 1.0],  # ties everywhere: no miss, margin 0
        "s3": [1.0, 0.9, 0.6, 1.0],  # the same as s2, later in the order
    }
    ranked = select.compare(rows(table, PTS), ["s0", "s1", "s2", "s3"], ["ref-a", "ref-b"])
    assert [s["policy"] for s in ranked] == ["s2", "s3", "s1", "s0"]
    assert ranked[0]["misses"] == [] and ranked[0]["ahead"] == []
    by_name = {s["policy"]: s for s in ranked}
    assert by_name["s1"]["misses"] == [["friction", 0.24]] and by_name["s1"]["ahead"] == [["pushes", 0.06], ["pushes", 0.12]]
    assert by_name["s0"]["margin"] == pytest.approx(0.05) and by_name["s1"]["margin"] == pytest.approx(0.35)
    # More success where a candidate does not miss breaks a tie on misses.
    table["s3"] = [1.0, 1.0, 0.6, 1.0]
    ranked = select.compare(rows(table, PTS), ["s0", "s1", "s2", "s3"], ["ref-a", "ref-b"])
    assert [s["policy"] for s in ranked][:2] == ["s3", "s2"]


def test_a_policy_without_every_point_is_refused() -> None:
    data = rows({"ref": [1.0, 1.0, 1.0, 1.0], "s0": [1.0, 1.0, 1.0, 1.0]}, PTS)
    with pytest.raises(SystemExit, match="nmpc: no results at any point"):
        select.compare(data, ["s0"], ["nmpc"])
    data = [r for r in data if not (r["policy"] == "s0" and r["scenario"] == "friction")]
    with pytest.raises(SystemExit, match="s0: no results at friction 0.24 "):
        select.compare(data, ["s0"], ["ref"])


def test_the_selection_is_copied_with_its_statistics_and_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    paths = []
    for seed in (0, 1):
        run = tmp_path / f"seed{seed}"
        run.mkdir()
        (run / "final_model.zip").write_bytes(b"model %d" % seed)
        (run / "final_model_vecnormalize.pkl").write_bytes(b"stats %d" % seed)
        (run / "run.json").write_text(json.dumps({"seed": seed}))
        paths.append(str(run / "final_model.zip"))
    results = tmp_path / "results.json"
    results.write_text(json.dumps(rows({"ref": [1.0, 0.8, 0.5, 1.0], paths[0]: [1.0, 0.9, 0.4, 1.0],
                                        paths[1]: [1.0, 0.9, 0.6, 1.0]}, PTS)))
    out = tmp_path / "selected"
    selection = select.main([str(results), "--candidates", *paths, "--references", "ref", "--copy-to", str(out)])
    assert selection["selected"] == paths[1]
    assert (out / "final_model.zip").read_bytes() == b"model 1"
    assert (out / "final_model_vecnormalize.pkl").read_bytes() == b"stats 1"
    assert json.loads((out / "run.json").read_text()) == {"seed": 1}
    saved = json.loads((out / "selection.json").read_text())
    assert saved["selected"] == paths[1] and [s["policy"] for s in saved["ranked"]] == [paths[1], paths[0]]
    printed = capsys.readouterr().out
    assert "pushes 0.12" in printed and "0.400-" in printed and "0.600+" in printed
    # Without --copy-to it only reports.
    select.main([str(results), "--candidates", *paths, "--references", "ref"])
    assert sorted(p.name for p in out.iterdir()) == ["final_model.zip", "final_model_vecnormalize.pkl", "run.json", "selection.json"]


def test_it_reads_the_benchmarks_results(tmp_path: Path) -> None:
    """On a real benchmark file: the default law against the NMPC on two scenarios."""
    benchmark.main(["--policies", "default", "zero", "nmpc", "--seeds", "2", "--gait-steps", "3",
                    "--scenario", "nominal", "friction", "--out", str(tmp_path)])
    ranked = select.main([str(tmp_path / "results.json"), "--candidates", "zero", "default", "--references", "nmpc"])["ranked"]
    assert [s["policy"] for s in ranked] == ["default", "zero"]
    zero = ranked[1]
    assert ["nominal", 0.0] in zero["misses"] and len(zero["misses"]) >= 2


def test_two_names_of_one_condition_count_once() -> None:
    """``strong-pushes 0.06`` is ``pushes 0.06`` and ``mismatch-scale 1`` is ``mismatch``."""
    pts = [("pushes", 0.06), ("mismatch", 0.0), ("strong-pushes", 0.06), ("mismatch-scale", 1.0), ("strong-pushes", 0.08)]
    data = rows({"ref": [1.0, 1.0, 1.0, 1.0, 0.5], "s0": [0.9, 1.0, 0.9, 1.0, 0.6]}, pts)
    assert select.points(data) == [("pushes", 0.06), ("mismatch", 0.0), ("strong-pushes", 0.08)]
    (s0,) = select.compare(data, ["s0"], ["ref"])
    assert s0["misses"] == [["pushes", 0.06]] and s0["ahead"] == [["strong-pushes", 0.08]]
    assert s0["margin"] == pytest.approx(0.0)


def test_paired_counts_compare_the_same_seeds_with_an_exact_sign_test(capsys: pytest.CaptureFixture[str]) -> None:
    assert select.sign_test(0, 0) == 1.0 and select.sign_test(1, 0) == 1.0
    assert select.sign_test(5, 0) == pytest.approx(2 / 32) and select.sign_test(0, 6) == pytest.approx(2 / 64)
    assert select.sign_test(3, 3) == 1.0 and select.sign_test(7, 2) == pytest.approx(2 * (1 + 9 + 36) / 512)
    lo, hi = select.wilson_interval(39, 40)
    assert lo == pytest.approx(0.8712, abs=1e-4) and hi == pytest.approx(0.9956, abs=1e-4)
    assert select.wilson_interval(40, 40)[1] == 1.0 and select.wilson_interval(0, 0) == (0.0, 1.0)

    def row(policy: str, outcomes: list[bool], seed_base: int = 10_000) -> dict:
        return {"policy": policy, "scenario": "mismatch", "value": 0.0, "success_rate": sum(outcomes) / len(outcomes),
                "seed_base": seed_base, "episode_success": outcomes}

    n = 40
    ref_a = [True] * n
    ref_b = [i != 3 for i in range(n)]
    one_slip = [i != 7 for i in range(n)]  # 0.975: lost 1 against ref-a, p = 1
    many = [i >= 8 for i in range(n)]  # lost 8: worse
    data = [row("ref-b", ref_b), row("ref-a", ref_a), row("s0", one_slip), row("s1", many), row("s2", ref_a, seed_base=20_000)]
    pairs = select.paired(data, ["s0", "s1", "s2"], ["ref-b", "ref-a"])
    assert [(q["policy"], q["reference"], q["lost"], q["won"]) for q in pairs] == [("s0", "ref-a", 1, 0), ("s1", "ref-a", 8, 0)]
    assert pairs[0]["p_value"] == 1.0 and pairs[1]["p_value"] == pytest.approx(2 / 256)
    # Against ref-b alone, s0's slip and ref-b's are on different seeds: one lost, one won.
    (q,) = select.paired(data, ["s0"], ["ref-b"])
    assert (q["lost"], q["won"], q["p_value"]) == (1, 1, 1.0)
    text = select.paired_report(pairs)
    assert "lost   8 won   0 p 0.008" in text and text.count("worse (p < 0.05)") == 1
    # Rows without episodes (results of an older benchmark) are left out, and the report says so.
    assert select.paired([{k: v for k, v in r.items() if k != "episode_success"} for r in data], ["s0"], ["ref-a"]) == []
    assert "record no episodes" in select.paired_report([])
