"""scripts/profile_training.py: the parts of a training's time nest as they should (the simulator
inside the env step, inside the rollouts, inside learn) and add up."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_the_training_profile_nests_and_adds_up(tmp_path: Path) -> None:
    spec = importlib.util.spec_from_file_location("profile_training", ROOT / "scripts" / "profile_training.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    data = module.main(["--timesteps", "8192", "--json", str(tmp_path / "profile.json")])
    s = {r["part"]: r["seconds"] for r in data["rows"]}
    assert s["learn"] > 0 and all(v >= 0 for v in s.values())
    assert s["simulator"] <= s["env step"] <= s["rollouts"] <= s["learn"]
    assert s["policy forward"] <= s["rollouts"]
    assert abs(s["wrappers"] - (s["env step"] - s["simulator"])) < 1e-9
    # Rollouts and updates are the loop: together nearly all of learn.
    assert 0.9 * s["learn"] <= s["rollouts"] + s["update"] <= s["learn"] * 1.001
    assert (tmp_path / "profile.json").is_file() and data["provenance"]["commit"]["sha"]
