"""The NMPC that plans across the impact (``NmpcPolicy(env, horizon="impact")``)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import thruster_biped
from thruster_biped import InvalidParameterError, NmpcPolicy

from helpers import nmpc_rollout


def window_end_errors(env: gym.Env, policy: NmpcPolicy, seed: int, steps: int) -> list[float]:
    """The window-end errors of an NMPC rollout with no fallback decision."""
    errors, reports = nmpc_rollout(env, policy, seed, steps)
    assert not any(r["nmpc_fallback"] for r in reports), [r["nmpc_status"] for r in reports]
    return errors


def test_impact_horizon_lowers_the_window_end_error_in_full_mode() -> None:
    means = {}
    for horizon in ("window", "impact"):
        env = gym.make(thruster_biped.ENV_ID, action_mode="full", max_gait_steps=4)
        errors = window_end_errors(env, NmpcPolicy(env, horizon=horizon), seed=3, steps=60)
        assert len(errors) >= 4
        means[horizon] = float(np.mean(errors))
    assert means["impact"] < 0.5 * means["window"], means


@pytest.mark.parametrize("mode", ["thrust", "full"])
def test_impact_horizon_on_the_vector_env_matches_single_envs(mode: str) -> None:
    envs = gym.make_vec(thruster_biped.ENV_ID, num_envs=2, action_mode=mode)
    policy = NmpcPolicy(envs, horizon="impact")
    obs, _ = envs.reset(seed=20)
    singles = [thruster_biped.ThrusterBipedEnv(action_mode=mode) for _ in range(2)]
    single_policies = [NmpcPolicy(e, horizon="impact") for e in singles]
    single_obs = [e.reset(seed=20 + i)[0] for i, e in enumerate(singles)]
    for _ in range(12):
        actions, _ = policy.predict(obs)
        assert actions.dtype == np.float32 and actions.shape[0] == 2
        for i, e in enumerate(singles):
            a, _ = single_policies[i].predict(single_obs[i])
            assert a.dtype == np.float32
            np.testing.assert_array_equal(a, actions[i])
            single_obs[i], *_ = e.step(a)
        obs, *_ = envs.step(actions)
    assert policy.last_info["nmpc_status"].dtype == object


def test_bad_horizon_names_are_refused() -> None:
    env = thruster_biped.ThrusterBipedEnv(action_mode="full")
    with pytest.raises(InvalidParameterError):
        NmpcPolicy(env, horizon="impacts")
    env.reset(seed=1)
    with pytest.raises(InvalidParameterError):
        env.unwrapped._sim.nmpc_action("impacts")
