"""State save/restore, pickling and deep copies of the single and the vector env (issue 16)."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest

from thruster_biped import InvalidParameterError, ThrusterBipedEnv, ThrusterBipedVectorEnv

# Every source of randomness on: reset noise, domain randomisation, pushes, sensor noise, delay.
KWARGS = dict(
    action_mode="full",
    reset_noise_scale=0.05,
    randomize_masses=0.1,
    randomize_friction=0.1,
    push_probability=0.5,
    push_impulse=0.02,
    observation_noise_scale=0.01,
    action_delay=1,
)


def rollout(env, steps: int, seed: int) -> list[tuple]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-0.3, 0.3, env.action_space.shape))
        out.append((obs.tobytes(), reward, terminated, truncated, info["time"], info.get("termination_reason")))
        if terminated or truncated:
            obs, _ = env.reset()
            out.append((obs.tobytes(),))
    return out


def vector_rollout(envs, steps: int, seed: int) -> list[tuple]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(steps):
        obs, reward, terminated, truncated, info = envs.step(rng.uniform(-0.3, 0.3, envs.action_space.shape))
        out.append((obs.tobytes(), reward.tobytes(), terminated.tobytes(), truncated.tobytes(), info["time"].tobytes()))
    return out


def test_set_state_continues_bit_for_bit() -> None:
    env = ThrusterBipedEnv(**KWARGS)
    env.reset(seed=3)
    rollout(env, 17, seed=0)  # mid-window, mid-episode
    saved = env.get_state()
    assert isinstance(saved, bytes)
    first = rollout(env, 120, seed=1)  # crosses gait steps, terminations and resets
    env.set_state(saved)
    assert rollout(env, 120, seed=1) == first
    # Another env of the same keywords continues the same way.
    other = ThrusterBipedEnv(**KWARGS)
    other.set_state(saved)
    assert rollout(other, 120, seed=1) == first


def test_pickle_and_deepcopy_of_the_single_env() -> None:
    env = ThrusterBipedEnv(**KWARGS)
    env.reset(seed=5)
    rollout(env, 23, seed=2)
    clone = copy.deepcopy(env)
    unpickled = pickle.loads(pickle.dumps(env))
    expected = rollout(env, 80, seed=3)
    assert rollout(clone, 80, seed=3) == expected
    assert rollout(unpickled, 80, seed=3) == expected
    assert unpickled.config == env.config and unpickled.action_space == env.action_space


def test_the_nmpc_works_after_a_restore() -> None:
    env = ThrusterBipedEnv(action_mode="full")
    env.reset(seed=1)
    for _ in range(5):
        env.step(env.nmpc_action()[0])
    saved = env.get_state()
    env.step(env.nmpc_action()[0])
    env.set_state(saved)
    action, info = env.nmpc_action()
    assert not info["nmpc_fallback"] and np.all(np.isfinite(action))
    _, _, terminated, _, _ = env.step(action)
    assert not terminated


def test_bad_states_are_refused_and_change_nothing() -> None:
    env = ThrusterBipedEnv(**KWARGS)
    env.reset(seed=0)
    before = env.get_state()
    for bad in [b"", b"garbage", before[:-1], before + b"x"]:
        with pytest.raises(InvalidParameterError):
            env.set_state(bad)
        assert env.get_state() == before
    with pytest.raises(InvalidParameterError):
        env.set_state("not bytes")  # type: ignore[arg-type]
    thrust_only = ThrusterBipedEnv()
    with pytest.raises(InvalidParameterError, match="size"):
        thrust_only.set_state(before)
    plain = ThrusterBipedEnv(action_mode="full")
    with pytest.raises(InvalidParameterError, match="randomisation"):
        plain.set_state(before)


@pytest.mark.parametrize("limit", [None, 7])
def test_vector_env_state_pickle_and_deepcopy(limit: int | None) -> None:
    envs = ThrusterBipedVectorEnv(num_envs=4, max_episode_steps=limit, **KWARGS)
    envs.reset(seed=11)
    vector_rollout(envs, 13, seed=4)
    saved = envs.get_state()
    clone = copy.deepcopy(envs)
    unpickled = pickle.loads(pickle.dumps(envs))
    expected = vector_rollout(envs, 60, seed=5)
    assert vector_rollout(clone, 60, seed=5) == expected
    assert vector_rollout(unpickled, 60, seed=5) == expected
    envs.set_state(saved)
    assert vector_rollout(envs, 60, seed=5) == expected
    with pytest.raises(InvalidParameterError):
        envs.set_state({"envs": [b"x"] * 4, "pending_reset": [False] * 4, "episode_steps": [0] * 4})
    with pytest.raises(InvalidParameterError):
        envs.set_state({"envs": saved["envs"][:3], "pending_reset": [False] * 3, "episode_steps": [0] * 4})
    with pytest.raises(InvalidParameterError):
        envs.set_state("nope")  # type: ignore[arg-type]
