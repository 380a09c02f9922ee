"""The NMPC baseline from Python, and the full action mode."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import thruster_biped
from thruster_biped import InvalidParameterError, NmpcPolicy

from helpers import nmpc_rollout as rollout




def test_full_mode_spaces_and_checker() -> None:
    env = thruster_biped.ThrusterBipedEnv(action_mode="full")
    assert env.action_space.shape == (3,)
    assert env.observation_space.shape == (18,)
    check_env(env, skip_render_check=True)


def test_nmpc_policy_walks_and_full_mode_beats_thrust_only() -> None:
    results = {}
    for mode in ("thrust", "full"):
        env = gym.make(thruster_biped.ENV_ID, action_mode=mode, max_gait_steps=4)
        policy = NmpcPolicy(env)
        errors, reports = rollout(env, policy, seed=3, steps=60)
        assert len(errors) >= 4
        assert not any(r["nmpc_fallback"] for r in reports)
        assert all(r["nmpc_solve_time"] > 0 for r in reports)
        results[mode] = float(np.mean(errors))
    # Thrust cannot move the joint outputs (exact feedback linearisation); torques can.
    assert results["full"] < 0.25 * results["thrust"], results


def test_nmpc_policy_on_the_vector_env_matches_single_envs() -> None:
    envs = gym.make_vec(thruster_biped.ENV_ID, num_envs=3, action_mode="full")
    policy = NmpcPolicy(envs)
    obs, _ = envs.reset(seed=10)
    singles = [thruster_biped.ThrusterBipedEnv(action_mode="full") for _ in range(3)]
    single_obs = [e.reset(seed=10 + i)[0] for i, e in enumerate(singles)]
    for _ in range(12):
        actions, _ = policy.predict(obs)
        assert actions.shape == (3, 3) and actions.dtype == np.float32
        for i, e in enumerate(singles):
            a, _ = NmpcPolicy(e).predict(single_obs[i])
            np.testing.assert_array_equal(a, actions[i])
            single_obs[i], *_ = e.step(a)
        obs, *_ = envs.step(actions)
        np.testing.assert_array_equal(obs, np.stack(single_obs))
    assert policy.last_info["nmpc_fallback"].shape == (3,)


def test_nmpc_policy_refuses_foreign_envs_and_unstarted_episodes() -> None:
    with pytest.raises(InvalidParameterError):
        NmpcPolicy(gym.make("CartPole-v1"))
    env = thruster_biped.ThrusterBipedEnv()
    with pytest.raises(thruster_biped.SimulationStateError):
        NmpcPolicy(env).predict(np.zeros(16, np.float32))
