"""render_mode="rgb_array" and "human"."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.utils.passive_env_checker import env_render_passive_checker

import thruster_biped

from helpers import display_available


def test_rgb_array_frames_show_the_robot_and_change_as_it_moves() -> None:
    env = gym.make(thruster_biped.ENV_ID, render_mode="rgb_array").unwrapped
    check_env(env, skip_render_check=not display_available())  # with a display: every render mode
    env_render_passive_checker(env)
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


def test_render_is_none_without_a_render_mode_and_the_vector_env_refuses_human() -> None:
    env = thruster_biped.ThrusterBipedEnv()
    env.reset(seed=0)
    assert env.render() is None
    with pytest.raises(ValueError):  # the vector env renders sub-env 0 in the rgb_array modes only
        thruster_biped.ThrusterBipedVectorEnv(num_envs=2, render_mode="human")


def test_human_mode_plays_the_walk_in_real_time_or_says_it_needs_a_display() -> None:
    """With a display (e.g. under ``xvfb-run``): the window opens at the first render (reset's),
    shows one frame per 20 ms of simulated time, paced to real time, and closes with the env.
    Without one: the env is made all the same (check_env makes it), the first render warns that
    it needs a display and human rendering stays off."""
    if not display_available():
        env = gym.make(thruster_biped.ENV_ID, render_mode="human")
        with pytest.warns(UserWarning, match="needs a display"):
            env.reset(seed=0)
        env.step(np.zeros(1, np.float32))
        assert env.render() is None and env.unwrapped._viewer is None
        env.close()
        return
    import time

    env = gym.make(thruster_biped.ENV_ID, render_mode="human")
    assert env.unwrapped._viewer is None  # no window before the first render
    env.reset(seed=0)
    viewer = env.unwrapped._viewer
    shown: list = [None]  # reset's frame, shown before the count started
    show = viewer.show
    viewer.show = lambda frame: (shown.append(frame.copy()), show(frame))
    t0 = time.perf_counter()
    for _ in range(10):  # one window and the single support after it (~0.25 s simulated)
        assert env.step(np.array([-0.1], np.float32))[0].shape == env.observation_space.shape
    elapsed = time.perf_counter() - t0
    simulated = env.unwrapped.state()["time"]
    assert env.render() is None
    assert abs(len(shown) - (simulated / 0.02 + 1)) <= 2  # one frame per 1 / render_fps of simulated time
    assert all(f.shape == (360, 480, 3) for f in shown[1:]) and not np.array_equal(shown[1], shown[-1])
    assert elapsed > 0.8 * simulated  # paced to real time, not as fast as possible
    env.close()
    assert env.unwrapped._viewer is None
