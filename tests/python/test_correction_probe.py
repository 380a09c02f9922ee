"""scripts/correction_probe.py: the replay of a residual policy's last intervals, and its window starts."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
from thruster_biped.train import training as train


SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "correction_probe.py"


def probe_module():
    spec = importlib.util.spec_from_file_location("correction_probe", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_probe_replays_the_last_intervals_three_ways(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = train.parse_args(["--thrusters", "pair", "--thrust-phases", "gait", "--residual-single-support", "guard",
                             "--residual-shield", "--timesteps", "256", "--n-steps", "64", "--batch-size", "64",
                             "--num-envs", "4", "--out", str(tmp_path / "run"), "--no-progress-bar"])
    train.train(args)
    probe = probe_module()
    probe.main([str(tmp_path / "run" / "final_model.zip"), "--seed", "3", "--scenario", "fig9", "--value", "0.75",
                "--steps", "2", "--max-steps", "300", "--window-starts"])
    out = capsys.readouterr().out
    assert out.count("window start at interval") >= 2 and "window start at interval 0:" in out
    assert out.count("-- interval") == 2
    for label in ("policy", "zero (reference)", "thrust entries -1"):
        assert out.count(f"  {label}") == 2
    # A zero action is the reference: never overridden by the shield.
    assert all("shielded False" in line for line in out.splitlines() if line.startswith("  zero (reference)"))
    with pytest.raises(SystemExit, match="no point 0.5"):
        probe.main([str(tmp_path / "run" / "final_model.zip"), "--scenario", "fig9", "--value", "0.5"])
    with pytest.raises(SystemExit, match="unknown scenario"):
        probe.main([str(tmp_path / "run" / "final_model.zip"), "--scenario", "bogus"])
