"""train/study.py, the main job, at toy sizes: both lanes run, the bundle holds the provenance,
the settings, every trial and every robustness point, and the summary and the figures are made
from it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from thruster_biped.train import report, study


def test_the_main_job_writes_its_bundle_table_and_figures(tmp_path: Path, capsys) -> None:
    out = tmp_path / "main"
    data = study.main(["--smoke", "--out", str(out), "--reference", str(tmp_path / "none.json")])
    bundle = json.loads((out / "results.json").read_text())
    assert bundle["study"] == "main-job" and bundle["command"] == "bash scripts/main-job.sh"
    prov = bundle["provenance"]
    assert len(prov["commit"]["sha"]) == 40 and prov["machine"]["cores"] >= 1
    assert prov["packages"]["thruster-biped"] and prov["packages"]["stable-baselines3"]
    assert bundle["settings"]["paper_seeds"] == study.SMOKE.paper_seeds
    trials = bundle["paper_channels"]["trials"]
    learned = [t for t in trials if t["kind"] == "learned"]
    assert [t["seed"] for t in learned] == list(range(study.SMOKE.paper_seeds))
    assert all(t["status"] == "finished" and t["metrics"]["train_seconds"] > 0 for t in learned)
    assert {t["config"] for t in trials if t["kind"] == "baseline"} == set(study.SMOKE.paper_baselines)
    points = {(r["scenario"], r["value"]) for r in bundle["robustness"]["results"]}
    assert ("nominal", 0.0) in points and ("strong-pushes", 0.12) in points
    policies = {r["policy"] for r in bundle["robustness"]["results"]}
    assert len(policies) == 1 + len(study.SMOKE.robust_baselines)
    assert bundle["wall_seconds"]["total"] >= bundle["wall_seconds"]["lanes"] > 0
    # The progress files of every training, which the job's progress display reads.
    done, total = study.training_progress(out, study.SMOKE)
    assert done >= total > 0
    printed = capsys.readouterr().out
    assert report.summary(bundle).splitlines()[2] in printed
    assert (out / "figures" / "paper_channels.png").stat().st_size > 0
    assert (out / "figures" / "robustness.png").stat().st_size > 0
    assert data["study"] == "main-job"
    # A second run into the same folder is refused rather than mixed with the first.
    with pytest.raises(SystemExit, match="not empty"):
        study.main(["--smoke", "--out", str(out)])


def test_the_complete_studys_bundle_times_each_block_and_collects_its_results(tmp_path: Path) -> None:
    """``train/bundle.py collect`` as scripts/reproduce.sh calls it: one wall time per block (from
    the block starts the script writes), the install before the first, and every result file."""
    from thruster_biped.train import bundle

    out = tmp_path / "reproduce"
    (out / "full" / "benchmark").mkdir(parents=True)
    (out / "full" / "benchmark" / "results.json").write_text(json.dumps([{"policy": "nmpc", "success_rate": 1.0}]))
    (out / "blocks.tsv").write_text("1\t110.5\tthe sweep\n2\t150.0\tseed 0 against every baseline\n")
    bundle.main(["collect", str(out), "--study", "reproduce", "--command", "bash scripts/reproduce.sh",
                 "--started", "100", "--blocks", str(out / "blocks.tsv"), "--settings", "timesteps=600000",
                 "held_out_seeds=50"])
    data = json.loads((out / "results.json").read_text())
    wall = data["wall_seconds"]
    assert wall["install"] == pytest.approx(10.5) and wall["1. the sweep"] == pytest.approx(39.5)
    assert wall["total"] == pytest.approx(wall["install"] + wall["1. the sweep"] + wall["2. seed 0 against every baseline"])
    assert data["settings"] == {"timesteps": 600000, "held_out_seeds": 50}
    assert data["results"] == {"full/benchmark/results.json": [{"policy": "nmpc", "success_rate": 1.0}]}
