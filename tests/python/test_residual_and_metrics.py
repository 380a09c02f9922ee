"""Residual actions, the rewards that do not pay a policy to fall, and the benchmark's metrics
(speed, cost of transport, the invariance error's parts) for policies that walk and that fail."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import thruster_biped
from thruster_biped import DefaultLawPolicy, InvalidParameterError, NmpcPolicy, Residual, ThrusterBipedEnv
from thruster_biped.train import benchmark


@pytest.mark.parametrize("mode", ["thrust", "full"])
def test_zero_residual_is_the_default_law_bit_for_bit(mode: str) -> None:
    """A zero residual action reproduces DefaultLawPolicy on the absolute thrust env (built-in
    torques) exactly: states, observations' physical entries and rewards, over whole episodes."""
    residual = ThrusterBipedEnv(residual=Residual(), action_mode=mode, reset_noise_scale=0.05, max_gait_steps=6)
    absolute = ThrusterBipedEnv(action_mode="thrust", reset_noise_scale=0.05, max_gait_steps=6)
    law = DefaultLawPolicy(absolute)
    for seed in (0, 7):
        obs_r, _ = residual.reset(seed=seed)
        obs_a, _ = absolute.reset(seed=seed)
        steps = 0
        while True:
            action, _ = law.predict(obs_a)
            assert action.dtype == np.float64
            obs_r, rew_r, term_r, trunc_r, info_r = residual.step(np.zeros(residual.action_space.shape))
            obs_a, rew_a, term_a, trunc_a, info_a = absolute.step(action)
            steps += 1
            s_r, s_a = residual.state(), absolute.state()
            assert np.array_equal(s_r["qe"], s_a["qe"]) and np.array_equal(s_r["qde"], s_a["qde"])
            assert np.array_equal(obs_r[:15], obs_a[:15])
            assert rew_r == rew_a and info_r["thrust"].tolist() == info_a["thrust"].tolist()
            assert (term_r, trunc_r) == (term_a, trunc_a)
            if term_r or trunc_r:
                break
        assert trunc_r and steps == 60
    # In the residual env the default law is the zero action.
    obs_r, _ = residual.reset(seed=1)
    assert np.array_equal(DefaultLawPolicy(residual).predict(obs_r)[0], np.zeros(residual.action_space.shape))


def test_residual_corrections_are_bounded_and_act() -> None:
    env = ThrusterBipedEnv(residual=Residual(thrust_scale=5.0, torque_scale=0.2), action_mode="full")
    law_env = ThrusterBipedEnv(action_mode="thrust")
    env.reset(seed=3)
    law_env.reset(seed=3)
    law_thrust = 30.0 * (1.0 + DefaultLawPolicy(law_env).predict(None)[0][0])
    _, _, _, _, info = env.step(np.array([1.0, 0.0, 0.0]))
    assert info["thrust"][0] == pytest.approx(law_thrust + 5.0, abs=1e-9)
    env.reset(seed=3)
    _, _, _, _, info = env.step(np.array([-3.0, 0.0, 0.0]))  # clipped to -1
    assert info["thrust"][0] == pytest.approx(law_thrust - 5.0, abs=1e-9)
    # Torque corrections change the motion.
    a, b = ThrusterBipedEnv(residual=Residual(), action_mode="full"), ThrusterBipedEnv(residual=Residual(), action_mode="full")
    a.reset(seed=1)
    b.reset(seed=1)
    a.step(np.array([0.0, 0.5, -0.5]))
    b.step(np.array([0.0, 0.0, 0.0]))
    assert np.abs(a.state()["qde"] - b.state()["qde"]).max() > 1e-3


@pytest.mark.parametrize("kwargs", [dict(residual=dict(thrust_scale=0.0)), dict(residual=dict(torque_scale=-1.0)),
                                    dict(residual=dict(thrust_scale=float("nan"))), dict(termination_penalty=-1.0),
                                    dict(speed_weight=float("inf"))])
def test_new_keywords_are_validated(kwargs) -> None:
    with pytest.raises(InvalidParameterError):
        ThrusterBipedEnv(**kwargs)
    with pytest.raises(InvalidParameterError, match="residual"):
        ThrusterBipedEnv(residual=1)


def test_nmpc_refuses_a_residual_env() -> None:
    env = ThrusterBipedEnv(residual=Residual())
    obs, _ = env.reset(seed=0)
    with pytest.raises(InvalidParameterError, match="residual"):
        NmpcPolicy(env).predict(obs)


def test_falling_costs_the_termination_penalty_and_speed_is_tracked() -> None:
    env = ThrusterBipedEnv(action_mode="full", termination_penalty=7.0)
    env.reset(seed=0)
    total = 0.0
    for _ in range(10):
        _, reward, terminated, _, info = env.step(np.array([-1.0, 1.0, 1.0]))  # no thrust, full torques: slips at once
        total += reward
        if terminated:
            break
    assert terminated and info["reward_termination"] == -7.0
    assert reward == pytest.approx(sum(info[k] for k in info if k.startswith("reward_")), rel=1e-12)
    # Walking: the speed term is charged at each gait step on that step's mean hip speed.
    walk = ThrusterBipedEnv(residual=Residual(), speed_weight=3.0, max_gait_steps=2)
    walk.reset(seed=0)
    x0, t0 = walk.state()["qe"][3], walk.state()["time"]
    advance = 0.0
    for _ in range(20):
        _, _, _, _, info = walk.step(np.zeros(1))
        advance += info["hip_advance"]
        if info["step_completed"]:
            break
    expected = (walk.state()["qe"][3] - x0) / (walk.state()["time"] - t0)
    assert info["gait_step_speed"] == pytest.approx(expected, rel=1e-12)
    assert advance == pytest.approx(walk.state()["qe"][3] - x0, rel=1e-12)
    relative = (expected - walk.nominal_speed) / walk.nominal_speed
    assert info["reward_speed"] == pytest.approx(-3.0 * relative**2, rel=1e-12)
    assert 0.9 < walk.nominal_speed < 1.2 and info["hip_work"] > 0 and info["thrust_energy"] >= 0


def test_invariance_parts_add_up_to_the_invariance_error() -> None:
    env = ThrusterBipedEnv(reset_noise_scale=0.05)
    env.reset(seed=5)
    law = DefaultLawPolicy(env)
    seen = 0
    obs = None
    while seen < 3:
        obs, _, _, _, info = env.step(law.predict(obs)[0])
        if info["window_end"]:
            seen += 1
            total = info["invariance_output_error"] ** 2 + (0.1 * info["phase_velocity_error"]) ** 2
            assert info["invariance_error"] == pytest.approx(total, rel=1e-9)
        else:
            assert info["invariance_output_error"] == 0.0 and info["phase_velocity_error"] == 0.0


def test_thrust_energy_follows_the_power_model() -> None:
    """``thrust_energy`` is P(F) = F^1.5 / (FM sqrt(2 rho A)) held over the 2 ms interval."""
    env = ThrusterBipedEnv()
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.0]))  # 30 N
    area, fm, rho = math.pi * 0.035**2, 0.7, 1.225
    assert info["thrust_energy"] == pytest.approx(30.0**1.5 / (fm * math.sqrt(2 * rho * area)) * 0.002, rel=1e-12)


class _FallsAtOnce:
    """No thrust and full hip torques: the stance foot slips in the first interval."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(obs)
        return np.tile(np.array([-1.0, 1.0, 1.0], np.float32), (*obs.shape[:-1], 1)), None


def test_benchmark_of_a_policy_that_fails_at_once_writes_everything(tmp_path: Path) -> None:
    results = [benchmark.evaluate("nmpc-full", seeds=2, gait_steps=2, policy_factory=lambda env: _FallsAtOnce()),
               benchmark.evaluate("default", seeds=2, gait_steps=2)]
    fell, walked = results
    assert fell.success_rate == 0.0 and sum(fell.failures.values()) == 2
    assert math.isnan(fell.mean_invariance) and math.isnan(fell.speed) and math.isnan(fell.cost_of_transport)
    assert walked.success_rate == 1.0 and walked.failures == {}
    assert 0.9 < walked.speed < 1.1 and walked.cost_of_transport > walked.cot_hip > 0
    assert walked.cost_of_transport == pytest.approx(walked.cot_hip + walked.cot_thrust, rel=1e-12)
    benchmark.write_results(results, tmp_path)
    saved = json.loads((tmp_path / "results.json").read_text())
    assert saved[0]["mean_invariance"] is None and saved[1]["mean_invariance"] > 0
    csv = (tmp_path / "results.csv").read_text().splitlines()
    assert len(csv) == 3 and ",," in csv[1]
    assert (tmp_path / "benchmark.png").stat().st_size > 1000
    table = benchmark.table(results)
    assert "slip" in table or "stance_liftoff" in table


def test_vector_env_reports_the_new_info_keys() -> None:
    envs = thruster_biped.ThrusterBipedVectorEnv(num_envs=2, residual=Residual(), action_mode="full")
    envs.reset(seed=0)
    for _ in range(10):
        _, rewards, _, _, info = envs.step(np.zeros((2, 3), np.float32))
    for key in ("reward_speed", "reward_termination", "invariance_output_error", "phase_velocity_error",
                "gait_step_speed", "hip_advance", "hip_work", "thrust_energy"):
        assert info[key].shape == (2,) and np.all(np.isfinite(info[key]))
    assert info["window_end"].all() and (info["invariance_output_error"] > 0).all()


def test_action_delay_applies_the_previous_action() -> None:
    """With ``action_delay=1`` step k applies action k-1 (step 0 its own): the same motion as an
    undelayed env given the shifted sequence."""
    rng = np.random.default_rng(4)
    actions = rng.uniform(-0.3, 0.3, size=(25, 3))
    delayed = ThrusterBipedEnv(action_mode="full", residual=Residual(), action_delay=1)
    direct = ThrusterBipedEnv(action_mode="full", residual=Residual())
    delayed.reset(seed=2)
    direct.reset(seed=2)
    shifted = np.vstack([actions[:1], actions[:-1]])
    for a, b in zip(actions, shifted):
        obs_d, rew_d, term_d, trunc_d, _ = delayed.step(a)
        _, rew_u, term_u, trunc_u, _ = direct.step(b)
        assert np.array_equal(delayed.state()["qde"], direct.state()["qde"]) and rew_d == rew_u
        np.testing.assert_allclose(obs_d[-3:], np.clip(a, -1, 1), atol=1e-7)  # the observation shows the command
        if term_d or trunc_d:
            break
    with pytest.raises(InvalidParameterError):
        ThrusterBipedEnv(action_delay=2)
    with pytest.raises(InvalidParameterError):
        ThrusterBipedEnv(action_delay=True)


def test_observation_noise_is_seeded_gaussian_sensor_noise() -> None:
    exact = ThrusterBipedEnv()
    noisy = ThrusterBipedEnv(observation_noise_scale=0.01)
    again = ThrusterBipedEnv(observation_noise_scale=0.01)
    o_exact, _ = exact.reset(seed=1)
    o_noisy, _ = noisy.reset(seed=1)
    o_again, _ = again.reset(seed=1)
    assert np.array_equal(o_noisy, o_again) and not np.array_equal(o_noisy, o_exact)
    angle_errors, velocity_errors = [], []
    for _ in range(300):
        o_exact, _, t1, r1, _ = exact.step(np.zeros(1))
        o_noisy, _, t2, r2, _ = noisy.step(np.zeros(1))
        assert np.array_equal(exact.state()["qe"], noisy.state()["qe"])  # noise does not touch the dynamics
        angle_errors.append(o_noisy[0] - o_exact[0])
        velocity_errors.append(o_noisy[3] - o_exact[3])
        assert o_noisy[7] == o_exact[7]  # contact flags are exact
        if t1 or r1:
            break
    assert np.std(angle_errors) == pytest.approx(0.01, rel=0.2)
    assert np.std(velocity_errors) == pytest.approx(0.1, rel=0.2)
    with pytest.raises(InvalidParameterError):
        ThrusterBipedEnv(observation_noise_scale=0.5)
