"""train/sweep.py: the summary's statistics, its command line, the smoke sweep on a local Ray with a
resume, an interrupted sweep that resumes, and a sweep on a simulated two-node Ray cluster with a
failing configuration."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import stable_baselines3  # noqa: F401
import ray.tune  # noqa: F401
import rliable  # noqa: F401

from helpers import TRAIN
from thruster_biped.train.sweep import cli, grid, ray_runner, report, statistics


def record(name: str, config: str, kind: str, seed, channels: str = "full", status: str = "finished",
           **figures) -> dict:
    """A trial record as ``ray_runner.collect`` makes it."""
    metrics = dict(success_rate=1.0, mean_invariance=0.01, speed=1.06, speed_error=0.0, cost_of_transport=38.0,
                   node_id="node-a", hostname="h", started=0.0, finished=10.0)
    metrics.update(figures)
    return dict(name=name, config=config, kind=kind, channels=channels, seed=seed, status=status,
                error="ValueError: boom" if status == "failed" else None, error_file=None, path=None,
                metrics=metrics if status == "finished" else {})


def learned(values: dict[str, list], config: str = "ppo-full-residual-nominal", channels: str = "full") -> list[dict]:
    n = len(next(iter(values.values())))
    return [record(f"{config}_seed{i}", config, "learned", i, channels, **{k: v[i] for k, v in values.items()})
            for i in range(n)]


def stat(summary: dict, config: str, metric: str) -> dict:
    return next(c for c in summary["configs"] if c["config"] == config)["metrics"][metric]


def poi(summary: dict, config: str, baseline: str, metric: str) -> dict:
    row = next(r for r in summary["improvement"] if (r["config"], r["baseline"]) == (config, baseline))
    return row["metrics"][metric]


def test_summary_statistics_on_known_scores() -> None:
    """IQM and median over seeds as defined, intervals around them and inside the data's range,
    and the probability of improvement over a deterministic baseline as the share of seeds that beat
    it (a tie one half), lower being better for the errors and the cost of transport."""
    import scipy.stats

    inv = [0.010, 0.020, 0.030, 0.040, 0.500]
    trials = learned(dict(mean_invariance=inv, success_rate=[1.0, 1.0, 0.9, 1.0, 0.8],
                          speed_error=[-0.05, 0.01, 0.02, -0.005, 0.0], cost_of_transport=[37, 38, 39, 40, 41]))
    trials.append(record("baseline_nmpc-full", "nmpc-full", "baseline", None, mean_invariance=0.025,
                         success_rate=1.0, speed_error=-0.012, cost_of_transport=38.0))
    summary = statistics.summarize(trials, reps=2000, poi_reps=300)
    s = stat(summary, "ppo-full-residual-nominal", "invariance")
    assert s["n"] == 5 and s["iqm"] == pytest.approx(scipy.stats.trim_mean(inv, 0.25))
    assert s["median"] == pytest.approx(0.03)
    for key in ("iqm", "median"):
        lo, hi = s[f"{key}_ci"]
        assert min(inv) <= lo <= s[key] <= hi <= max(inv) and lo < hi
    # IQM is robust to the outlier seed (0.5), the mean is not.
    assert s["iqm"] < 0.05 < np.mean(inv)
    # Lower is better: 2 of 5 seeds below the NMPC's 0.025.
    assert poi(summary, "ppo-full-residual-nominal", "nmpc-full", "invariance")["p"] == pytest.approx(0.4)
    # Higher is better: 3 ties (1.0 = 1.0) and 2 worse -> 3 * 0.5 / 5.
    assert poi(summary, "ppo-full-residual-nominal", "nmpc-full", "success")["p"] == pytest.approx(0.3)
    # |speed error| against the NMPC's 0.012: seeds 0.01, 0.005 and 0 improve on it.
    assert poi(summary, "ppo-full-residual-nominal", "nmpc-full", "speed_error")["p"] == pytest.approx(0.6)
    # Cost of transport 37 < 38, a tie at 38, three above.
    assert poi(summary, "ppo-full-residual-nominal", "nmpc-full", "cot")["p"] == pytest.approx(0.3)
    for row in summary["improvement"]:
        for r in row["metrics"].values():
            assert 0.0 <= r["ci"][0] <= r["p"] <= r["ci"][1] <= 1.0
    base = stat(summary, "nmpc-full", "invariance")
    assert base["n"] == 1 and base["iqm"] == base["median"] == base["iqm_ci"][0] == base["iqm_ci"][1] == 0.025
    # The summary is reproducible (seeded bootstrap) and leaves numpy's global generator as it was.
    state = np.random.get_state()[1].copy()
    again = statistics.summarize(trials, reps=2000, poi_reps=300)
    assert stat(again, "ppo-full-residual-nominal", "invariance") == s
    np.testing.assert_array_equal(np.random.get_state()[1], state)


def test_summary_pairs_baselines_by_channels_and_handles_missing_figures() -> None:
    """A thrust configuration is compared with the thrust NMPC only, the default law with both; a
    seed that never ended a window (no invariance error) is left out of its statistics and counts
    as worse than the baseline in the probability of improvement; failed trials are listed."""
    trials = (learned(dict(mean_invariance=[0.001, 0.002, 0.003])) +
              learned(dict(mean_invariance=[0.2, None, 0.3]), "ppo-thrust-residual-nominal", "thrust") +
              [record("ppo-thrust-residual-nominal_seed3", "ppo-thrust-residual-nominal", "learned", 3, "thrust",
                      status="failed"),
               record("baseline_nmpc-full", "nmpc-full", "baseline", None, "full", mean_invariance=0.02),
               record("baseline_nmpc", "nmpc", "baseline", None, "thrust", mean_invariance=0.1),
               record("baseline_default", "default", "baseline", None, "any", mean_invariance=0.1)])
    summary = statistics.summarize(trials, reps=500, poi_reps=200)
    pairs = {(r["config"], r["baseline"]) for r in summary["improvement"]}
    assert pairs == {("ppo-full-residual-nominal", "nmpc-full"), ("ppo-full-residual-nominal", "default"),
                     ("ppo-thrust-residual-nominal", "nmpc"), ("ppo-thrust-residual-nominal", "default")}
    assert poi(summary, "ppo-full-residual-nominal", "nmpc-full", "invariance")["p"] == 1.0
    thrust = stat(summary, "ppo-thrust-residual-nominal", "invariance")
    assert thrust["n"] == 2 and thrust["per_seed"] == [0.2, None, 0.3]
    assert thrust["iqm"] == pytest.approx(0.25)
    assert stat(summary, "ppo-thrust-residual-nominal", "success")["n"] == 3
    assert poi(summary, "ppo-thrust-residual-nominal", "nmpc", "invariance")["p"] == 0.0
    assert [f["name"] for f in summary["failed"]] == ["ppo-thrust-residual-nominal_seed3"]
    c = next(c for c in summary["configs"] if c["config"] == "ppo-thrust-residual-nominal")
    assert (c["trials"], c["finished"], c["failed"]) == (4, 3, 1)
    text = report.summary_table(summary)
    assert "failed trials (1)" in text and "ValueError: boom" in text


def test_the_summary_figure_names_configurations_and_baselines_in_words(tmp_path: Path) -> None:
    assert report.config_label("ppo-full-residual-nominal", "learned") == "PPO\nthrust + hip torques\nresidual actions"
    assert report.config_label("sac-thrust-absolute-robust-gait-strong-pushes-friction=0.26", "learned") == (
        "SAC\nthrust only\nabsolute actions\ntrained: robust-gait-strong-pushes\nfriction=0.26")
    assert report.config_label("nmpc-full-impact", "baseline") == "NMPC (across impact)"
    # Every plain baseline at once: one dashed line each per metric, one row each per facet.
    trials = learned(dict(mean_invariance=[0.01, 0.02]), "ppo-full-residual-nominal", "full")
    trials += [record(f"baseline_{b}", b, "baseline", None, channels) for b, channels in grid.BASELINES.items()]
    report.plot_summary(statistics.summarize(trials, reps=100, poi_reps=50), tmp_path / "summary.png")
    assert (tmp_path / "summary.png").stat().st_size > 0


@pytest.mark.parametrize("argv, message", [
    (["--seeds", "0"], "--seeds must be at least 1"),
    (["--timesteps", "a2c=100"], "unknown algorithm 'a2c'"),
    (["--timesteps", "lots"], "--timesteps expects N or ALGO=N"),
    (["--timesteps", "-5"], "--timesteps must be positive"),
    (["--algos", "dqn"], "invalid choice: 'dqn'"),
    (["--address", "127.0.0.1:6379", "--simulate-nodes", "2"], "exclude each other"),
    (["--num-cpus", "1", "--cpus-per-trial", "2"], "below --cpus-per-trial"),
    (["--eval-scenario", "pushes"], "invalid choice: 'pushes'"),
])
def test_bad_command_line_input_is_refused(argv: list[str], message: str, capsys) -> None:
    with pytest.raises(SystemExit) as e:
        cli.parse_args(argv)
    assert e.value.code == 2 and message in capsys.readouterr().err


@pytest.mark.parametrize("train_args, message", [
    ("--seed 3", "set by the sweep's grid"),
    ("--n-steps many", "train/train.py refuses"),
    ("--env novalue", "--env expects KEY=VALUE"),
    ("--torch-threads 2", "exceeds --cpus-per-trial 1"),
])
def test_bad_train_args_are_refused_before_ray_starts(train_args: str, message: str, capsys) -> None:
    args = cli.parse_args(["--train-args", train_args, "--seeds", "1"])
    with pytest.raises(SystemExit) as e:
        grid.trial_specs(args)
    assert message in str(e.value.code) + capsys.readouterr().err


def test_grid_covers_every_combination_and_the_paper_nmpc_of_each_channel_set() -> None:
    args = cli.parse_args(["--algos", "ppo", "sac", "--channels", "full", "thrust", "--seeds", "3",
                             "--timesteps", "1000", "sac=500"])
    specs = grid.trial_specs(args)
    learned_specs = [s for s in specs if s["kind"] == "learned"]
    assert len(learned_specs) == 12 and len({s["name"] for s in specs}) == len(specs)
    assert {(s["algo"], s["channels"], s["seed"]) for s in learned_specs} == {
        (a, c, k) for a in ("ppo", "sac") for c in ("full", "thrust") for k in range(3)}
    sac = next(s for s in learned_specs if s["algo"] == "sac")
    assert sac["train_argv"][sac["train_argv"].index("--timesteps") + 1] == "500"
    assert [s["policy"] for s in specs if s["kind"] == "baseline"] == ["nmpc-full", "nmpc"]


def _summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def _check_smoke_summary(summary: dict) -> None:
    names = {c["config"]: c for c in summary["configs"]}
    assert set(names) == {"ppo-full-residual-nominal", "nmpc-full"}
    assert names["ppo-full-residual-nominal"]["finished"] == 2 and names["nmpc-full"]["finished"] == 1
    for c in summary["configs"]:
        for key in ("success", "invariance", "speed", "speed_error", "cot"):
            s = c["metrics"][key]
            assert s["iqm_ci"][0] <= s["iqm"] <= s["iqm_ci"][1]
            assert s["median_ci"][0] <= s["median"] <= s["median_ci"][1]
    (row,) = summary["improvement"]
    assert row["baseline"] == "nmpc-full" and set(row["metrics"]) == {"success", "invariance", "speed_error", "cot"}
    assert all(0.0 <= r["ci"][0] <= r["p"] <= r["ci"][1] <= 1.0 for r in row["metrics"].values())
    assert summary["failed"] == [] and summary["unfinished"] == []


def test_smoke_sweep(tmp_path: Path) -> None:
    """``python train/sweep.py --smoke``: 2 learned trials and the NMPC on a local Ray, within 3
    minutes; each trial keeps its model, checkpoints and TensorBoard logs; its vector env's rayon
    pool had the trial's one CPU; the two seeds differ."""
    out = tmp_path / "smoke"
    cmd = [sys.executable, str(TRAIN / "sweep.py"), "--smoke", "--out", str(out)]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, timeout=300)
    assert time.perf_counter() - t0 < 180
    summary = _summary(out)
    _check_smoke_summary(summary)
    for name in ("summary.txt", "summary.csv", "trials.csv", "summary.png", "sweep.json"):
        assert (out / name).stat().st_size > 100, name
    assert "probability of improvement" in (out / "summary.txt").read_text()
    learned_trials = [t for t in summary["trials"] if t["kind"] == "learned"]
    for t in learned_trials:
        run = out / "trials" / t["name"] / "run"
        assert (run / "final_model.zip").exists() and (run / "final_model_vecnormalize.pkl").exists()
        assert sorted(p.name for p in (run / "checkpoints").glob("ppo_*_steps.zip"))
        assert list((run / "tb").rglob("events.out.tfevents.*"))
        assert json.loads((run / "run.json").read_text())["total_timesteps"] >= 4096
        assert json.loads((run / "benchmark" / "results.json").read_text())[0]["episodes"] == 4
        assert t["metrics"]["rayon_threads"] == 1 and t["metrics"]["torch_threads"] == 1
    assert learned_trials[0]["metrics"]["mean_invariance"] != learned_trials[1]["metrics"]["mean_invariance"]


def test_an_interrupted_sweep_resumes_and_keeps_its_finished_trials(tmp_path: Path) -> None:
    """Ctrl-C (SIGINT) after the first trial ended: the sweep stops, says so and exits non-zero;
    the same command then runs only the trials that had not finished (the trial still running when
    interrupted, and the baseline not started yet)."""
    out = tmp_path / "interrupted"
    cmd = [sys.executable, str(TRAIN / "sweep.py"), "--smoke", "--max-concurrent", "1", "--out", str(out)]
    first = out / "trials" / "ppo-full-residual-nominal_seed0" / "result.json"
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 240
        while not (first.exists() and first.stat().st_size > 0):
            assert proc.poll() is None and time.monotonic() < deadline, "the first trial never finished"
            time.sleep(0.2)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode != 0
    partial = _summary(out)
    assert partial["unfinished"], err[-2000:]
    finished_before = {t["name"]: t["metrics"]["started"] for t in partial["trials"] if t["status"] == "finished"}
    assert "ppo-full-residual-nominal_seed0" in finished_before
    subprocess.run(cmd, check=True, capture_output=True, timeout=300)
    summary = _summary(out)
    _check_smoke_summary(summary)
    after = {t["name"]: t["metrics"]["started"] for t in summary["trials"]}
    assert all(after[name] == started for name, started in finished_before.items())  # kept, not rerun
    assert all(after[name] > max(finished_before.values()) for name in partial["unfinished"])
    assert "baseline_nmpc-full" in partial["unfinished"]  # listed although Ray had not created it yet
    runs = json.loads((out / "sweep.json").read_text())["runs"]
    assert [r["resumed"] for r in runs] == [False, True]


def test_sweep_on_a_two_node_cluster_places_trials_on_both_and_reports_a_failed_trial(tmp_path: Path) -> None:
    """A simulated cluster of two one-CPU nodes (Ray's cluster_utils), the sweep joining it with
    --address: the trials run on both nodes; a configuration whose env cannot be built fails its
    trials, which the summary reports, and the other trials finish; a rerun does not retry it."""
    import ray
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args=dict(num_cpus=1, include_dashboard=False,
                                                                object_store_memory=128 * 2**20))
    try:
        cluster.add_node(num_cpus=1, object_store_memory=128 * 2**20)
        cluster.wait_for_nodes()
        node_ids = {n.node_id for n in cluster.list_all_nodes()}
        assert len(node_ids) == 2
        args = cli.parse_args(["--smoke", "--address", cluster.address, "--out", str(tmp_path / "cluster")])
        configs = [grid.Config(), grid.Config(env=("max_thrust=-1",))]
        result = ray_runner.run_sweep(args, configs)
        assert not ray.is_initialized()
        status = {t["name"]: t["status"] for t in result["trials"]}
        assert status == {"ppo-full-residual-nominal_seed0": "finished", "ppo-full-residual-nominal_seed1": "finished",
                          "ppo-full-residual-nominal-max_thrust=-1_seed0": "failed",
                          "ppo-full-residual-nominal-max_thrust=-1_seed1": "failed",
                          "baseline_nmpc-full": "finished"}
        used = {t["metrics"]["node_id"] for t in result["trials"] if t["status"] == "finished"}
        assert used == node_ids
        assert sum(n["trials"] for n in result["nodes"]) == 3 and len(result["nodes"]) == 2
        assert {f["name"] for f in result["failed"]} == {"ppo-full-residual-nominal-max_thrust=-1_seed0",
                                                         "ppo-full-residual-nominal-max_thrust=-1_seed1"}
        assert all("max_thrust" in f["error"] for f in result["failed"]), result["failed"]
        assert all(Path(f["error_file"]).exists() for f in result["failed"])
        text = (tmp_path / "cluster" / "summary.txt").read_text()
        assert "failed trials (2)" in text
        good = stat(result, "ppo-full-residual-nominal", "invariance")
        assert good["n"] == 2 and good["iqm_ci"][0] <= good["iqm"] <= good["iqm_ci"][1]
        bad = next(r for r in result["improvement"] if r["config"].endswith("max_thrust=-1"))
        assert bad["metrics"] == {}  # nothing to compare
        # A rerun keeps the finished trials and, without --retry-failed, the failures.
        again = ray_runner.run_sweep(args, configs)
        assert {t["name"]: t["status"] for t in again["trials"]} == status
        assert ({t["name"]: t["metrics"].get("started") for t in again["trials"]}
                == {t["name"]: t["metrics"].get("started") for t in result["trials"]})
    finally:
        if ray.is_initialized():
            ray.shutdown()
        cluster.shutdown()


def test_rayon_num_threads_bounds_the_native_vector_env_pool() -> None:
    """What a trial relies on: RAYON_NUM_THREADS set before the first parallel step fixes the
    number of threads the native vector env starts."""
    code = "from thruster_biped.train.sweep.trial import rayon_threads_started; print(rayon_threads_started())"
    counts = []
    for n in (1, 2, 3):
        env = dict(os.environ, RAYON_NUM_THREADS=str(n))
        counts.append(int(subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True,
                                         text=True).stdout.split()[-1]))
    assert counts == [1, 2, 3]


def test_no_interval_is_nan_for_a_metric_every_seed_produced() -> None:
    trials = learned(dict(mean_invariance=[0.01, 0.01, 0.01]))  # identical seeds: a zero-width interval
    s = stat(statistics.summarize(trials, reps=200, poi_reps=100), "ppo-full-residual-nominal", "invariance")
    assert s["iqm_ci"] == [0.01, 0.01] and not any(math.isnan(v) for v in s["median_ci"])
