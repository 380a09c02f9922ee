"""The benchmark's scenarios (train/scenarios.py): each runs for a few seeds and means what its
name says; robust training takes one."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import thruster_biped
from thruster_biped.train import benchmark, scenarios
from thruster_biped.train import training as train


def test_every_scenario_point_builds_a_valid_env_and_runs(tmp_path: Path) -> None:
    for sc in scenarios.SCENARIOS.values():
        for point in sc.points:
            env = thruster_biped.ThrusterBipedEnv(**point.env_kwargs)
            for key, value in point.env_kwargs.items():
                assert env.config[key] == value
    results = benchmark.main(["--policies", "default", "zero", "--seeds", "2", "--gait-steps", "4", "--scenario", "all",
                              "--out", str(tmp_path)])
    expected = sum(len(sc.points) for sc in scenarios.SCENARIOS.values()) * 2
    assert len(results) == expected
    saved = json.loads((tmp_path / "results.json").read_text())
    assert {r["scenario"] for r in saved} == set(scenarios.SCENARIOS)
    for sweep in ("pushes", "mismatch-scale", "masses", "friction", "fig9"):
        assert (tmp_path / f"curve_{sweep}.png").stat().st_size > 5000
    # A thruster-assisted gait: with the thrust off it stalls in almost every condition.
    zero = np.mean([r.success_rate for r in results if r.policy == "zero"])
    default = np.mean([r.success_rate for r in results if r.policy == "default"])
    assert zero < 0.5 < default
    assert benchmark.survived_impulse(results, "zero") < benchmark.survived_impulse(results, "default")


def test_pushes_are_harder_than_nominal_and_friction_matters() -> None:
    strong = benchmark.evaluate("default", seeds=8, gait_steps=6, env_kwargs={"push_probability": 1.0, "push_impulse": 0.06},
                                time_single_call=False)
    nominal = benchmark.evaluate("default", seeds=8, gait_steps=6, time_single_call=False)
    slippery = benchmark.evaluate("default", seeds=8, gait_steps=6, env_kwargs={"friction": 0.18}, time_single_call=False)
    assert nominal.success_rate == 1.0
    assert strong.success_rate < nominal.success_rate
    assert slippery.success_rate < nominal.success_rate and "slip" in slippery.failures
    assert np.isnan(strong.latency_single_ms)


def test_episode_outcomes_are_recorded_by_seed() -> None:
    """``episode_success[i]`` is the episode of seed ``seed_base + i``: run alone, each seed ends as
    it did in the batch (what train/select_policy.py's paired counts rely on)."""
    kwargs = {"push_probability": 1.0, "push_impulse": 0.025}  # some of these seeds slip, some walk
    batch = benchmark.evaluate("default", seeds=8, gait_steps=6, seed_base=500, env_kwargs=kwargs, time_single_call=False)
    assert len(batch.episode_success) == 8 and batch.seed_base == 500
    assert np.mean(batch.episode_success) == batch.success_rate and 0 < batch.success_rate < 1
    alone = [benchmark.evaluate("default", seeds=1, gait_steps=6, seed_base=500 + i, env_kwargs=kwargs,
                                time_single_call=False).episode_success[0] for i in range(8)]
    assert alone == batch.episode_success


def test_robust_training_takes_a_scenario(tmp_path: Path) -> None:
    args = train.parse_args(["--scenario", "robust", "--timesteps", "256", "--num-envs", "2", "--n-steps", "128",
                             "--batch-size", "64", "--out", str(tmp_path), "--no-progress-bar"])
    train.train(args)
    kwargs = json.loads((tmp_path / "run.json").read_text())["env_kwargs"]
    assert kwargs["randomize_masses"] == 0.2 and kwargs["push_probability"] == 1.0 and kwargs["residual"] is not None
    # The benchmark rebuilds the policy's channels, not its training conditions.
    assert "randomize_masses" not in benchmark.LearnedPolicy(tmp_path / "final_model.zip").env_kwargs
    with pytest.raises(SystemExit):
        train.parse_args(["--scenario", "moon"])


def test_a_policy_around_the_guard_is_benchmarked_around_the_guard(tmp_path: Path) -> None:
    """The residual reference is one of a policy's channels: train.py records it and the benchmark
    rebuilds the policy's env with it (it once dropped it, and scored such policies on the
    thrusters-off reference)."""
    args = train.parse_args(["--thrusters", "pair", "--thrust-phases", "gait", "--scenario", "hard-pushes",
                             "--residual-single-support", "guard", "--residual-thrust-scale", "5", "--timesteps", "256",
                             "--num-envs", "2", "--n-steps", "128", "--batch-size", "64", "--out", str(tmp_path),
                             "--no-progress-bar"])
    train.train(args)
    kwargs = benchmark.LearnedPolicy(tmp_path / "final_model.zip").env_kwargs
    assert kwargs["residual"]["single_support"] == "guard" and kwargs["residual"]["thrust_scale"] == 5.0
    assert thruster_biped.ThrusterBipedEnv(**kwargs).config["residual"]["single_support"] == "guard"
    with pytest.raises(SystemExit):
        train.parse_args(["--residual-single-support", "always"])


def test_a_grouped_training_scenario_trains_on_its_groups(tmp_path: Path) -> None:
    """robust-gait-strong-pushes trains groups of envs on a ground of lower friction that the
    controllers know, with stronger pushes and with single-support torque limits: run.json records
    every group, each env is built on its group's keywords, and the benchmark still rebuilds only
    the channels."""
    flags = ["--thrusters", "pair", "--thrust-phases", "gait", "--scenario", "robust-gait-strong-pushes",
             "--residual-single-support", "guard", "--timesteps", "256", "--n-steps", "32", "--batch-size", "64",
             "--out", str(tmp_path), "--no-progress-bar"]
    args = train.parse_args([*flags, "--num-envs", "8"])
    venv = train.make_env(args)
    specs = [s.kwargs for s in venv.get_attr("spec")]
    assert [(k["friction"], k.get("single_support_torque_limit"), k["push_impulse"]) for k in specs] == [
        (0.3, None, 0.06), (0.3, None, 0.06), (0.3, None, 0.12), (0.26, None, 0.06), (0.26, None, 0.06),
        (0.26, None, 0.06), (0.3, 0.8, 0.06), (0.3, 0.7, 0.06)]
    assert [c["push_impulse"] for c in venv.get_attr("config")] == [0.06] * 2 + [0.12] + [0.06] * 5
    assert [c["single_support_torque_limit"] for c in venv.get_attr("config")] == [math.inf] * 6 + [0.8, 0.7]
    assert all(k["push_probability"] == 1.0 and k["randomize_masses"] == 0.2 for k in specs)
    train.train(args)
    run = json.loads((tmp_path / "run.json").read_text())
    groups = scenarios.TRAINING_GROUPS["robust-gait-strong-pushes"]
    assert [g["friction"] for g in run["env_groups"]] == [g["friction"] for g in groups]
    assert all(g["randomize_friction"] == 0.2 for g in run["env_groups"])
    assert "friction" not in benchmark.LearnedPolicy(tmp_path / "final_model.zip").env_kwargs
    with pytest.raises(SystemExit, match="multiple of 8"):
        train.make_env(train.parse_args([*flags, "--num-envs", "12"]))


def test_the_nmpc_plans_on_the_nominal_model_unless_asked_for_the_plant() -> None:
    """Under domain randomisation the default NMPC works from the nominal model: its decisions
    differ from those of an NMPC given the episode's plant, and equal those of an NMPC on the
    nominal model when the plant is nominal."""
    from thruster_biped import InvalidParameterError, NmpcPolicy

    kwargs = dict(randomize_masses=0.3, randomize_thrust_limit=0.3, action_mode="full")
    decisions = {}
    for model in ("nominal", "true"):
        env = thruster_biped.ThrusterBipedEnv(**kwargs)
        obs, _ = env.reset(seed=3)
        policy = NmpcPolicy(env, model=model)
        decisions[model] = [policy.predict(obs)[0]]
        obs, *_ = env.step(decisions[model][0])
        decisions[model].append(policy.predict(obs)[0])
    assert np.abs(decisions["nominal"][0] - decisions["true"][0]).max() > 1e-4
    plain = thruster_biped.ThrusterBipedEnv(action_mode="full")
    obs, _ = plain.reset(seed=3)
    assert np.array_equal(NmpcPolicy(plain).predict(obs)[0], NmpcPolicy(plain, model="true").predict(obs)[0])
    with pytest.raises(InvalidParameterError):
        NmpcPolicy(plain, model="oracle")
    # Choices of the wrong type are refused as bad keywords are, for one env and a vector env.
    vector = thruster_biped.ThrusterBipedVectorEnv(num_envs=2, action_mode="full")
    vector.reset(seed=3)
    for bad in (dict(model=1), dict(horizon=2.0), dict(single_support=b"guard"), dict(design_push="big"),
                dict(design_push=True), dict(friction_backoff="big"), dict(friction_backoff=1.0)):
        with pytest.raises(InvalidParameterError):
            plain.unwrapped.nmpc_action(**bad)
        with pytest.raises(InvalidParameterError):
            vector.nmpc_actions(**bad)


def test_a_baseline_that_cannot_be_built_for_the_plant_is_a_failed_row() -> None:
    """On ground too slippery for the window-only NMPC to walk from the nominal start, the
    across-impact NMPC cannot find its periodic orbit: every episode counts as failed, and the
    benchmark goes on."""
    result = benchmark.evaluate("nmpc-full-impact", seeds=3, gait_steps=3, env_kwargs={"friction": 0.18})
    assert result.success_rate == 0.0 and result.failures == {"controller_unavailable": 3}
    assert np.isnan(result.mean_invariance) and np.isnan(result.latency_single_ms)


def test_baseline_names_take_the_robot_and_the_nmpc_guard() -> None:
    assert benchmark.policy_env_kwargs("nmpc-full") == {"action_mode": "full"}
    assert benchmark.policy_env_kwargs("nmpc-full:thrusters=pair,thrust_phases=gait") == {
        "action_mode": "full", "thrusters": "pair", "thrust_phases": "gait"}
    assert benchmark.policy_env_kwargs("default:thrusters=trio") == {"action_mode": "thrust", "thrusters": "trio"}
    env = thruster_biped.ThrusterBipedEnv(**benchmark.policy_env_kwargs("nmpc:thrusters=pair,thrust_phases=gait"))
    policy = benchmark.make_policy("nmpc:thrusters=pair,thrust_phases=gait,single_support=off", env)
    assert (policy.horizon, policy.single_support) == ("window", "off")
    assert benchmark.make_policy("nmpc-full-impact:thrusters=pair", env).single_support == "guard"
    assert benchmark.make_policy("nmpc:thrusters=pair,design_push=0.06", env).design_push == 0.06
    assert benchmark.make_policy("nmpc:thrusters=pair,friction_backoff=0.2", env).friction_backoff == 0.2
    assert benchmark.short_name("nmpc-full:thrusters=pair,thrust_phases=gait") == "nmpc-full:pair,gait"
    # The guard earns its keep: under 0.04 N s pushes the pair robot's NMPC walks with it and
    # slips without it, on the same seeds.
    pushes = {"push_probability": 1.0, "push_impulse": 0.04}
    guarded = benchmark.evaluate("nmpc-full:thrusters=pair,thrust_phases=gait", seeds=6, gait_steps=5, env_kwargs=pushes,
                                 time_single_call=False)
    window_only = benchmark.evaluate("nmpc-full:thrusters=pair,thrust_phases=gait,single_support=off", seeds=6, gait_steps=5,
                                     env_kwargs=pushes, time_single_call=False)
    assert guarded.success_rate > 0.8 > 0.2 > window_only.success_rate


def test_the_default_law_with_the_guard_is_the_residual_policies_reference() -> None:
    """``default:...,single_support=guard`` runs a zero correction in the residual env around the
    guard: the same walk as that env under zero actions, and as the plain default law in the window."""
    name = "default:thrusters=pair,thrust_phases=gait,single_support=guard"
    kwargs = benchmark.policy_env_kwargs(name)
    assert kwargs == {"action_mode": "thrust", "thrusters": "pair", "thrust_phases": "gait",
                      "residual": thruster_biped.Residual(single_support="guard").as_dict()}
    assert benchmark.policy_env_kwargs("default:thrusters=pair,single_support=off") == {"action_mode": "thrust", "thrusters": "pair"}
    env = thruster_biped.ThrusterBipedEnv(**kwargs)
    policy = benchmark.make_policy(name, env)
    obs, _ = env.reset(seed=2)
    plain = thruster_biped.ThrusterBipedEnv(**benchmark.policy_env_kwargs("default:thrusters=pair,thrust_phases=gait"))
    default = benchmark.make_policy("default:thrusters=pair,thrust_phases=gait", plain)
    plain_obs, _ = plain.reset(seed=2)
    thrust_in_single_support = 0.0
    for _ in range(300):
        action, _ = policy.predict(obs)
        assert not action.any()
        obs, _, term, trunc, info = env.step(action)
        if obs[6] > 0 or info["window_end"]:
            continue
        thrust_in_single_support += float(info["thrust"].sum())
        if term or trunc:
            break
    assert thrust_in_single_support > 0, "the guard thrusts in single support, where the plain default law does not"
    # In the first window, before any single support, the two walk alike (the observations differ
    # in their last-action entries: a zero correction against the law's absolute action).
    obs, _ = env.reset(seed=2)
    for _ in range(5):
        obs, *_ = env.step(policy.predict(obs)[0])
        plain_obs, *_ = plain.step(default.predict(plain_obs)[0])
        np.testing.assert_allclose(env.state()["qe"], plain.state()["qe"], atol=1e-6)
