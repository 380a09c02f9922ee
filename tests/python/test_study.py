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
