"""Bad input raises the documented exceptions; Rust panics never take Python down."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import thruster_biped
from thruster_biped import (
    InternalError,
    InvalidParameterError,
    NumericalError,
    SimulationStateError,
    ThrusterBipedError,
    _core,
)


def test_exception_hierarchy() -> None:
    assert issubclass(InvalidParameterError, ThrusterBipedError)
    assert issubclass(InvalidParameterError, ValueError)
    assert issubclass(NumericalError, ArithmeticError)
    assert issubclass(SimulationStateError, RuntimeError)
    assert issubclass(InternalError, RuntimeError)
    assert InvalidParameterError.__module__ == "thruster_biped"


@pytest.mark.parametrize(
    "action",
    [
        np.array([np.nan], np.float32),
        np.array([np.inf], np.float32),
        np.array([-np.inf]),
        np.zeros(2, np.float32),
        np.zeros((1, 1), np.float32),
        np.float32(0.0),
        ["a"],
        None,
    ],
)
def test_bad_actions_raise_value_error_and_leave_the_state(env: thruster_biped.ThrusterBipedEnv, action: object) -> None:
    env.reset(seed=0)
    before = env.state()
    with pytest.raises(ValueError) as err:
        env.step(action)
    assert isinstance(err.value, InvalidParameterError)
    after = env.state()
    np.testing.assert_array_equal(before["qe"], after["qe"])
    assert before["time"] == after["time"]
    env.step(np.zeros(1, np.float32))  # still usable


def test_core_refuses_bad_actions_itself() -> None:
    sim = _core.Simulator(seed=0)
    sim.reset()
    with pytest.raises(InvalidParameterError, match="non-finite"):
        sim.step(np.array([np.nan]))
    with pytest.raises(InvalidParameterError, match="entries"):
        sim.step(np.zeros(3))


def test_step_before_reset_and_after_the_end() -> None:
    env = thruster_biped.ThrusterBipedEnv(max_gait_steps=1)
    with pytest.raises(SimulationStateError):
        env.step(np.zeros(1, np.float32))
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.zeros(1, np.float32))
        done = terminated or truncated
    with pytest.raises(SimulationStateError, match="reset"):
        env.step(np.zeros(1, np.float32))


def test_unknown_keyword_raises_type_error_listing_valid_ones() -> None:
    with pytest.raises(TypeError) as err:
        gym.make(thruster_biped.ENV_ID, max_gait_stpes=3)
    message = str(err.value)
    assert "max_gait_stpes" in message
    for key in ["max_gait_steps", "reset_noise_scale", "action_mode", "step_bonus"]:
        assert key in message
    with pytest.raises(TypeError, match="valid ones"):
        gym.make_vec(thruster_biped.ENV_ID, num_envs=2, bogus=1)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"max_gait_steps": 0},
        {"max_gait_steps": -1},
        {"max_gait_steps": 2.5},
        {"reset_noise_scale": -0.1},
        {"reset_noise_scale": 1.5},
        {"reset_noise_scale": float("nan")},
        {"thrust_weight": "big"},
        {"friction_margin_threshold": 0.0},
        {"step_bonus": True},
    ],
)
def test_bad_keyword_values_raise_value_error(kwargs: dict) -> None:
    with pytest.raises(ValueError) as err:
        gym.make(thruster_biped.ENV_ID, **kwargs)
    assert isinstance(err.value, InvalidParameterError)
    assert next(iter(kwargs)) in str(err.value)


def test_bad_modes_list_the_valid_values() -> None:
    with pytest.raises(ValueError, match="'thrust'"):
        thruster_biped.ThrusterBipedEnv(action_mode="torque")
    with pytest.raises(ValueError, match="render_mode"):
        thruster_biped.ThrusterBipedEnv(render_mode="depth_array")


def test_bad_seeds(env: thruster_biped.ThrusterBipedEnv) -> None:
    with pytest.raises(Exception):
        env.reset(seed=-1)  # gymnasium refuses negative seeds
    with pytest.raises(InvalidParameterError):
        _core.Simulator(seed=-3)
    with pytest.raises(InvalidParameterError):
        _core.VecSimulator(0)


def test_rust_panic_becomes_internal_error() -> None:
    with pytest.raises(InternalError, match="deliberate panic"):
        _core._panic_for_tests()
    # The interpreter and the extension keep working.
    sim = _core.Simulator(seed=0)
    assert sim.reset().shape == (16,)


def test_vector_env_bad_actions() -> None:
    envs = thruster_biped.ThrusterBipedVectorEnv(num_envs=3)
    envs.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        envs.step(np.zeros((2, 1)))
    with pytest.raises(InvalidParameterError, match="row 1"):
        envs.step(np.array([[0.0], [np.nan], [0.0]]))
    obs, *_ = envs.step(np.zeros((3, 1)))  # nothing moved before: still at interval 1
    assert np.allclose(obs[:, 6], 0.018)
