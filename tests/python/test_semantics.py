"""The documented step, action, reward and episode-end semantics."""

from __future__ import annotations

import math

import numpy as np
import pytest

import thruster_biped
from thruster_biped import InvalidParameterError

ACTIONS_WALK = np.zeros(1, np.float32)  # 30 N through every window: walks several steps


def test_action_is_scaled_affinely_and_clipped(env: thruster_biped.ThrusterBipedEnv) -> None:
    for action, thrust in [(-1.0, 0.0), (0.0, 30.0), (1.0, 60.0), (3.0, 60.0), (-7.0, 0.0), (0.5, 45.0)]:
        env.reset(seed=0)
        obs, _, _, _, info = env.step(np.array([action], np.float32))
        assert info["thrust"][0] == pytest.approx(thrust)
        assert obs[-1] == pytest.approx(np.clip(action, -1, 1))


def test_one_step_is_one_ds_interval_and_windows_chain() -> None:
    env = thruster_biped.ThrusterBipedEnv(reset_noise_scale=0.0)
    obs, _ = env.reset(seed=0)
    assert obs[6] == pytest.approx(0.02) and obs[7] == 1.0
    for k in range(1, 10):
        obs, _, terminated, _, info = env.step(ACTIONS_WALK)
        assert not terminated and not info["window_end"]
        assert info["time"] == pytest.approx(0.002 * k)
        assert obs[6] == pytest.approx(0.02 - 0.002 * k)
        assert info["reward_invariance"] == 0.0 and info["reward_step"] == 0.0
    obs, reward, terminated, _, info = env.step(ACTIONS_WALK)
    assert not terminated
    assert info["window_end"] and info["step_completed"] and info["gait_steps"] == 1
    assert obs[6] == pytest.approx(0.02)  # first observation of the next window
    assert info["time"] > 0.1  # single support ran
    assert info["invariance_error"] > 0.0
    assert info["reward_invariance"] == pytest.approx(-100.0 * info["invariance_error"])
    assert info["reward_step"] == 1.0
    parts = sum(info[k] for k in ("reward_invariance", "reward_friction", "reward_thrust", "reward_step", "reward_speed",
                                  "reward_termination"))
    assert reward == pytest.approx(parts)
    assert info["reward_speed"] < 0.0 and info["reward_termination"] == 0.0  # the default law walks slow
    assert env.state()["phase"] == "window:0"


def test_truncation_after_max_gait_steps() -> None:
    env = thruster_biped.ThrusterBipedEnv(max_gait_steps=3, reset_noise_scale=0.0)
    env.reset(seed=0)
    steps = 0
    while True:
        _, _, terminated, truncated, info = env.step(ACTIONS_WALK)
        steps += 1
        if terminated or truncated:
            break
    assert truncated and not terminated
    assert info["gait_steps"] == 3 and steps == 30
    assert "termination_reason" not in info


def test_termination_reports_a_reason() -> None:
    env = thruster_biped.ThrusterBipedEnv()
    env.reset(seed=0)
    for _ in range(1000):
        _, _, terminated, truncated, info = env.step(np.array([-1.0], np.float32))  # thrust off
        if terminated or truncated:
            break
    assert terminated
    assert info["termination_reason"] in {"fall", "stance_liftoff", "slip", "stalled", "numerical"}


def test_reward_terms_follow_their_weights() -> None:
    base = thruster_biped.ThrusterBipedEnv(reset_noise_scale=0.0)
    heavy = thruster_biped.ThrusterBipedEnv(reset_noise_scale=0.0, thrust_weight=1.0, friction_weight=0.0)
    base.reset(seed=0)
    heavy.reset(seed=0)
    a = np.array([1.0], np.float32)
    _, _, _, _, i1 = base.step(a)
    _, r2, _, _, i2 = heavy.step(a)
    assert i1["reward_thrust"] == pytest.approx(-0.05) and i2["reward_thrust"] == pytest.approx(-1.0)
    assert i2["reward_friction"] == 0.0
    assert r2 == pytest.approx(-1.0)
    assert i1["reward_friction"] <= 0.0


def test_the_friction_penalty_on_a_backed_off_cone() -> None:
    """``friction_reward_backoff=b`` charges the smaller of the plant's friction margin and
    ``(1 - b) mu N - |T|`` of the feet in contact at the step's end (``mu`` the nominal model's),
    on a randomised plant too; the walk itself is unchanged, and 0 is the plain penalty."""
    kwargs = dict(thrusters="pair", thrust_phases="gait", residual=thruster_biped.Residual(), randomize_friction=0.2, reset_noise_scale=0.05)
    plain = thruster_biped.ThrusterBipedEnv(**kwargs)
    backed = thruster_biped.ThrusterBipedEnv(**kwargs, friction_reward_backoff=0.2)
    assert thruster_biped.ThrusterBipedEnv(**kwargs, friction_reward_backoff=0.0).config["friction_reward_backoff"] == 0.0
    o1, _ = plain.reset(seed=4)
    o2, _ = backed.reset(seed=4)
    a = np.zeros(plain.action_space.shape, np.float32)
    threshold, mu = 0.1, 0.8 * 0.3
    weight = thruster_biped.ThrusterBipedVectorEnv(num_envs=1, **kwargs).robot_weight

    def cost(margin: float) -> float:
        return float(np.clip(1.0 - margin / weight / threshold, 0.0, 2.0)) ** 2

    charged = 0
    for _ in range(400):
        o1, _, t1, _, i1 = plain.step(a)
        o2, _, t2, _, i2 = backed.step(a)
        np.testing.assert_array_equal(o1, o2)
        if t1:
            break
        feet = [i2["stance_force"]] + ([i2["rear_force"]] if i2["rear_contact"] else [])
        design = min(mu * f[1] - abs(f[0]) for f in feet)
        margin = min(i2["min_friction_margin"], design)
        assert i2["reward_friction"] == pytest.approx(-0.1 * (cost(margin) + cost(i2["min_stance_normal"])), abs=1e-12)
        assert i2["reward_friction"] <= i1["reward_friction"]
        charged += i2["reward_friction"] < i1["reward_friction"]
    assert charged > 10, "the backed-off cone binds where the plant's does not"
    for bad in (1.0, -0.1, math.nan):
        with pytest.raises(InvalidParameterError, match="friction_reward_backoff"):
            thruster_biped.ThrusterBipedEnv(friction_reward_backoff=bad)


def test_info_contents(env: thruster_biped.ThrusterBipedEnv) -> None:
    env.reset(seed=0)
    _, _, _, _, info = env.step(ACTIONS_WALK)
    for key in [
        "stance_force", "rear_force", "rear_contact", "min_friction_margin", "min_stance_normal",
        "invariance_error", "gait_steps", "window_end", "time", "thrust",
    ]:
        assert key in info
    assert info["stance_force"].shape == (2,) and info["stance_force"][1] > 0.0
    assert np.isfinite(info["min_friction_margin"])
