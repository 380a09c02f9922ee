"""Observations always lie inside the observation space, whatever the actions."""

from __future__ import annotations

import numpy as np
import pytest

import thruster_biped

from helpers import run_episodes


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_observations_inside_space_with_random_actions(seed: int) -> None:
    env = thruster_biped.ThrusterBipedEnv(reset_noise_scale=0.05)
    observations, rewards = run_episodes(env, seed=seed, steps=300, action_seed=seed)
    for obs in observations:
        assert obs.dtype == np.float32 and obs.shape == env.observation_space.shape
        assert np.all(np.isfinite(obs))
        assert obs in env.observation_space
    assert np.all(np.isfinite(rewards))


@pytest.mark.parametrize("action", [-1.0, 0.0, 1.0, 5.0, -5.0])
def test_observations_inside_space_with_constant_actions(action: float) -> None:
    env = thruster_biped.ThrusterBipedEnv()
    obs, _ = env.reset(seed=3)
    assert obs in env.observation_space
    for _ in range(400):
        obs, _, terminated, truncated, _ = env.step(np.array([action], dtype=np.float32))
        assert obs in env.observation_space
        if terminated or truncated:
            obs, _ = env.reset()
            assert obs in env.observation_space
