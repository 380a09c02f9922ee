"""The single-support hip-torque limit (the paper's Fig. 9 presets): it holds the single-support
controller only, the DS window keeps the actuator limit ``torque_limit``."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import thruster_biped
from thruster_biped import InvalidParameterError, model


def test_simulate_walk_limits_single_support_only() -> None:
    walk = model.simulate_walk(8, single_support_torque_limit=0.6)
    assert walk["completed_steps"] == 8 and walk["termination_reason"] is None
    ss, window = np.abs(walk["torque"][~walk["in_window"]]), np.abs(walk["torque"][walk["in_window"]])
    assert ss.max() <= 0.6 + 1e-9
    assert ss.max() >= 0.6 - 1e-9, "the limit binds in single support"
    assert window.max() > 1.0, "the window keeps the actuator's 5 N m (the default law needs ~1.5 N m there)"
    # The actuator limit, by contrast, holds the window too.
    both = model.simulate_walk(3, torque_limit=0.6)
    assert np.abs(both["torque"]).max() <= 0.6 + 1e-9


def test_env_keyword_default_and_effect() -> None:
    assert thruster_biped.default_config()["single_support_torque_limit"] == float("inf")
    env = gym.make(thruster_biped.ENV_ID, single_support_torque_limit=0.6, record_trajectory=True, max_gait_steps=4)
    assert env.unwrapped.config["single_support_torque_limit"] == 0.6
    assert env.unwrapped.config["torque_limit"] == 5.0
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.array([-0.2], np.float32))
        done = terminated or truncated
    walk = env.unwrapped.trajectory()
    env.close()
    assert walk["completed_steps"] >= 1
    assert np.abs(walk["torque"][~walk["in_window"]]).max() <= 0.6 + 1e-9
    assert np.abs(walk["torque"][walk["in_window"]]).max() > 0.6
    # None means no limit beyond the actuator's.
    assert thruster_biped.ThrusterBipedEnv(single_support_torque_limit=None).config["single_support_torque_limit"] == float("inf")


@pytest.mark.parametrize("value", [0.0, -0.75, float("nan"), "0.75", True])
def test_bad_single_support_torque_limit_raises_value_error(value: object) -> None:
    with pytest.raises(InvalidParameterError, match="single_support_torque_limit") as err:
        gym.make(thruster_biped.ENV_ID, single_support_torque_limit=value)
    assert isinstance(err.value, ValueError)


@pytest.mark.parametrize("value", [0.0, -1.0, float("nan")])
def test_simulate_walk_refuses_a_bad_single_support_limit(value: float) -> None:
    with pytest.raises(InvalidParameterError, match=r"single_support_torque_limit.*must be > 0"):
        model.simulate_walk(2, single_support_torque_limit=value)
