"""train/curves.py: the learning curves' statistics (IQM, the time to the target) and one tiny run
of every recipe end to end (checkpoints with their wall times, evaluated; the bundle; the figure)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from thruster_biped.train import curves, training


def test_iqm_is_the_mean_of_the_middle_half() -> None:
    assert curves.iqm([1.0, 2.0, 3.0]) == 2.0  # too few to trim
    assert curves.iqm([100.0, 1.0, 2.0, 3.0, -50.0, 4.0, 5.0, 6.0]) == pytest.approx(3.5)  # 2 cut from each end
    assert np.isnan(curves.iqm([]))


def test_the_shipped_recipe_is_train_py_defaults() -> None:
    assert curves.RECIPES["shipped"] == ()
    d = training.parse_args([])
    assert curves.recipe_label(()).startswith(f"{d.num_envs} envs x {d.n_steps} steps, minibatch {d.batch_size}")
    previous = training.parse_args(list(curves.RECIPES["previous"]))
    assert (previous.num_envs, previous.n_steps, previous.batch_size) == (16, 256, 256)


def _run(recipe: str, seed: int, points: list[tuple[int, float, float, float]]) -> dict:
    curve = [dict(timesteps=t, seconds=s, window_error=e, success_rate=ok, speed=0.5, cost_of_transport=1.0)
             for t, s, e, ok in points]
    return dict(recipe=recipe, seed=seed, train_seconds=points[-1][1], timesteps=points[-1][0],
                env_steps_per_second=points[-1][0] / points[-1][1], curve=curve,
                held_out=dict(success_rate=points[-1][3], window_error=points[-1][2], speed=0.5, cost_of_transport=1.0))


def test_time_to_target_needs_every_seed_walking_and_the_iqm_below_the_target() -> None:
    runs = [
        _run("shipped", 0, [(100, 10.0, 0.010, 1.0), (200, 20.0, 0.005, 1.0), (300, 30.0, 0.004, 1.0)]),
        # Seed 1 is below the target at 200 steps but falls on a validation seed there.
        _run("shipped", 1, [(100, 12.0, 0.009, 1.0), (200, 22.0, 0.006, 0.95), (300, 32.0, 0.005, 1.0)]),
        _run("shipped", 2, [(100, 11.0, 0.008, 1.0), (200, 21.0, 0.006, 1.0), (300, 31.0, 0.006, 1.0)]),
        _run("previous", 0, [(100, 50.0, 0.02, 1.0), (200, 100.0, 0.01, 1.0)]),
    ]
    by_recipe = {s["recipe"]: s for s in curves.summarize(runs, target=0.0068)}
    shipped = by_recipe["shipped"]
    assert [c["timesteps"] for c in shipped["curve"]] == [100, 200, 300]
    assert shipped["curve"][1]["success_rate"] == 0.95 and shipped["curve"][1]["window_error"] == pytest.approx(0.017 / 3)
    assert (shipped["steps_to_target"], shipped["time_to_target"]) == (300, 31.0)  # the median of the seeds' times
    assert shipped["held_out_success"] == 1.0 and shipped["held_out_window_error"] == pytest.approx(0.005)
    assert by_recipe["previous"]["time_to_target"] is None and by_recipe["previous"]["steps_to_target"] is None


def test_a_tiny_run_of_every_recipe_writes_its_curves_and_figure(tmp_path: Path) -> None:
    rollout = max(training.parse_args(list(flags)).num_envs * training.parse_args(list(flags)).n_steps
                  for flags in curves.RECIPES.values())
    data = curves.main(["--seeds", "1", "--timesteps", str(rollout), "--checkpoint-every", str(rollout // 2),
                        "--eval-seeds", "2", "--held-out-seeds", "2", "--gait-steps", "2",
                        "--json", str(tmp_path / "curves.json"), "--plot", str(tmp_path / "curves.png")])
    assert [r["recipe"] for r in data["runs"]] == list(curves.RECIPES)
    for r in data["runs"]:
        seconds = [p["seconds"] for p in r["curve"]]
        assert len(r["curve"]) == 2 and seconds == sorted(seconds) and seconds[-1] <= r["train_seconds"] + 1e-6
        assert r["curve"][-1]["timesteps"] == r["timesteps"] == rollout
        assert all(0.0 <= p["success_rate"] <= 1.0 and np.isfinite(p["window_error"]) for p in r["curve"])
    assert json.loads((tmp_path / "curves.json").read_text())["study"] == "learning-curves"
    assert (tmp_path / "curves.png").stat().st_size > 10_000
