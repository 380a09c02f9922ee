"""Gymnasium's own API checks, with every warning an error."""

from __future__ import annotations

import contextlib
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import thruster_biped

from helpers import display_available


def test_check_env_passes_without_warnings() -> None:
    env = gym.make(thruster_biped.ENV_ID)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # check_env makes the env in every render mode; "human" needs a display (test_render.py
        # checks the rgb_array frames either way).
        check_env(env.unwrapped, skip_render_check=not display_available())
    env.close()


def test_check_env_with_its_defaults_passes_with_or_without_a_display() -> None:
    """check_env makes the env in every render mode: "human" opens no window before its first
    render, and without a display that render only warns."""
    env = gym.make(thruster_biped.ENV_ID)
    headless = contextlib.nullcontext() if display_available() else pytest.warns(UserWarning, match="needs a display")
    with headless:
        check_env(env.unwrapped)
    env.close()


def test_wrapped_env_runs_an_episode_under_the_passive_checker() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(thruster_biped.ENV_ID, max_gait_steps=2)
        obs, info = env.reset(seed=0)
        assert info == {}
        done = False
        while not done:
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            assert isinstance(reward, float)
            done = terminated or truncated
        env.close()


def test_registration_and_spaces() -> None:
    spec = gym.spec(thruster_biped.ENV_ID)
    assert spec.entry_point == "thruster_biped.env:ThrusterBipedEnv"
    assert spec.vector_entry_point == "thruster_biped.vector_env:ThrusterBipedVectorEnv"
    env = gym.make(thruster_biped.ENV_ID).unwrapped
    assert isinstance(env, thruster_biped.ThrusterBipedEnv)
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    space = env.observation_space
    assert space.dtype == np.float32 and space.shape == (16,)
    assert np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))
    assert len(env.obs_names) == 16 and env.obs_names[-1] == "last_action_0"
    assert env.config == thruster_biped.default_config()
