"""render_mode="rgb_array"."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import thruster_biped


def test_rgb_array_frames_show_the_robot_and_change_as_it_moves() -> None:
    env = gym.make(thruster_biped.ENV_ID, render_mode="rgb_array").unwrapped
    check_env(env)  # includes gymnasium's render checks
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (360, 480, 3) and first.dtype == np.uint8
    background = np.array([245, 245, 240], np.uint8)
    assert (first != background).any(axis=-1).mean() > 0.01  # something is drawn
    for _ in range(10):  # one window, then single support to the next impact
        env.step(np.array([0.0], np.float32))
    second = env.render()
    assert not np.array_equal(first, second)
    # Thrust (orange) is drawn while thrusting.
    assert (np.abs(second.astype(int) - [230, 120, 20]).sum(axis=-1) == 0).any()


def test_render_is_none_without_a_render_mode_and_the_vector_env_refuses() -> None:
    env = thruster_biped.ThrusterBipedEnv()
    env.reset(seed=0)
    assert env.render() is None
    with pytest.raises(ValueError):
        thruster_biped.ThrusterBipedVectorEnv(num_envs=2, render_mode="rgb_array")
