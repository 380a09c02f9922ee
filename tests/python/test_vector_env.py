"""The native Rust vector env: make_vec, autoreset NEXT_STEP, equality with single envs."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import VectorEnv

import thruster_biped


def test_make_vec_returns_the_native_vector_env() -> None:
    envs = gym.make_vec(thruster_biped.ENV_ID, num_envs=8)
    assert isinstance(envs.unwrapped, thruster_biped.ThrusterBipedVectorEnv)
    assert isinstance(envs, VectorEnv)
    assert envs.num_envs == 8
    assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    single = thruster_biped.ThrusterBipedEnv()
    assert envs.single_observation_space == single.observation_space
    assert envs.single_action_space == single.action_space
    obs, info = envs.reset(seed=0)
    assert obs.shape == (8, 16) and obs.dtype == np.float32
    assert obs in envs.observation_space
    obs, rewards, terminated, truncated, info = envs.step(envs.action_space.sample())
    assert rewards.shape == (8,) and terminated.dtype == np.bool_ and truncated.dtype == np.bool_
    assert info["stance_force"].shape == (8, 2) and info["_stance_force"].all()
    envs.close()


def test_make_vec_passes_keywords() -> None:
    envs = gym.make_vec(thruster_biped.ENV_ID, num_envs=2, max_gait_steps=3, step_bonus=2.0)
    assert envs.unwrapped.config["max_gait_steps"] == 3
    assert envs.unwrapped.config["step_bonus"] == 2.0


def _single_rollouts(num: int, seed: int, actions: np.ndarray, **kwargs: object) -> list[list[tuple]]:
    """What `num` single envs seeded seed+i produce under the NEXT_STEP autoreset convention."""
    out = []
    for i in range(num):
        env = thruster_biped.ThrusterBipedEnv(**kwargs)
        obs, _ = env.reset(seed=seed + i)
        rows = [(obs, 0.0, False, False)]
        pending = False
        for t in range(actions.shape[0]):
            if pending:
                obs, _ = env.reset()
                rows.append((obs, 0.0, False, False))
                pending = False
                continue
            obs, reward, terminated, truncated, _ = env.step(actions[t, i])
            rows.append((obs, reward, terminated, truncated))
            pending = terminated or truncated
        out.append(rows)
    return out


@pytest.mark.parametrize("num_envs", [1, 5])
def test_vector_equals_single_envs_bit_for_bit(num_envs: int) -> None:
    seed, steps = 11, 200
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.2, 1.2, size=(steps, num_envs, 1)).astype(np.float32)
    kwargs = {"max_gait_steps": 4, "reset_noise_scale": 0.05}
    expected = _single_rollouts(num_envs, seed, actions, **kwargs)
    envs = thruster_biped.ThrusterBipedVectorEnv(num_envs=num_envs, **kwargs)
    obs, _ = envs.reset(seed=seed)
    got = [[(obs[i], 0.0, False, False)] for i in range(num_envs)]
    resets = 0
    for t in range(steps):
        obs, rewards, terminated, truncated, info = envs.step(actions[t])
        resets += int((~info["_time"]).sum())
        for i in range(num_envs):
            got[i].append((obs[i], rewards[i], bool(terminated[i]), bool(truncated[i])))
    assert resets > 0, "the rollout should exercise the autoreset"
    for i in range(num_envs):
        for (eo, er, et, etr), (go, gr, gt, gtr) in zip(expected[i], got[i]):
            assert eo.tobytes() == go.tobytes()
            assert er == gr and et == gt and etr == gtr


def test_autoreset_next_step_and_info_masks() -> None:
    envs = thruster_biped.ThrusterBipedVectorEnv(num_envs=2)
    envs.reset(seed=0)
    # Thrust off fails within a couple of gait steps; run until sub-env 0 ends.
    for _ in range(1000):
        obs, rewards, terminated, truncated, info = envs.step(np.full((2, 1), -1.0, np.float32))
        if terminated[0] or truncated[0]:
            break
    else:
        pytest.fail("thrust off should end the episode")
    if terminated[0]:
        assert info["_termination_reason"][0]
        assert info["termination_reason"][0] in {"fall", "stance_liftoff", "slip", "stalled", "numerical"}
    # The next step resets sub-env 0, whatever its action (even NaN).
    action = np.array([[np.nan], [-1.0]]) if not (terminated[1] or truncated[1]) else np.array([[np.nan], [np.nan]])
    obs, rewards, terminated, truncated, info = envs.step(action)
    assert rewards[0] == 0.0 and not terminated[0] and not truncated[0]
    assert not info["_time"][0]
    assert obs[0, 6] == pytest.approx(0.02)  # a fresh window


def test_vector_reset_with_a_list_of_seeds() -> None:
    envs = thruster_biped.ThrusterBipedVectorEnv(num_envs=3)
    a, _ = envs.reset(seed=[4, 5, 6])
    b, _ = envs.reset(seed=4)
    assert a.tobytes() == b.tobytes()


def test_native_vector_env_matches_gymnasium_sync_vector_env() -> None:
    """An independent check of the autoreset convention: Gymnasium's own SyncVectorEnv (NEXT_STEP)
    over single envs gives the same observations, rewards and flags."""
    num_envs, steps, seed = 3, 150, 21
    kwargs = {"max_gait_steps": 3}
    native = gym.make_vec(thruster_biped.ENV_ID, num_envs=num_envs, **kwargs)
    sync = gym.make_vec(thruster_biped.ENV_ID, num_envs=num_envs, vectorization_mode="sync", **kwargs)
    assert isinstance(sync, gym.vector.SyncVectorEnv)
    o1, _ = native.reset(seed=seed)
    o2, _ = sync.reset(seed=seed)
    assert o1.tobytes() == o2.tobytes()
    rng = np.random.default_rng(1)
    ended = 0
    for _ in range(steps):
        actions = rng.uniform(-1.0, 1.0, size=(num_envs, 1)).astype(np.float32)
        r1 = native.step(actions)
        r2 = sync.step(actions)
        assert r1[0].tobytes() == r2[0].tobytes()
        np.testing.assert_array_equal(r1[1], r2[1])
        np.testing.assert_array_equal(r1[2], r2[2])
        np.testing.assert_array_equal(r1[3], r2[3])
        ended += int(np.sum(r1[2] | r1[3]))
    assert ended > 0
    native.close()
    sync.close()


def test_same_step_autoreset_matches_gymnasiums_sync_vector_env() -> None:
    from gymnasium.vector import AutoresetMode, SyncVectorEnv

    n, kwargs = 3, {"max_gait_steps": 2}
    native = thruster_biped.ThrusterBipedVectorEnv(num_envs=n, autoreset_mode=AutoresetMode.SAME_STEP, **kwargs)
    assert native.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    sync = SyncVectorEnv(
        [lambda: thruster_biped.ThrusterBipedEnv(**kwargs) for _ in range(n)], autoreset_mode=AutoresetMode.SAME_STEP
    )
    obs_a, _ = native.reset(seed=5)
    obs_b, _ = sync.reset(seed=5)
    np.testing.assert_array_equal(obs_a, obs_b)
    rng = np.random.default_rng(1)
    ended = 0
    for _ in range(60):
        actions = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
        a, b = native.step(actions), sync.step(actions)
        for x, y in zip(a[:4], b[:4]):
            np.testing.assert_array_equal(x, y)
        if "_final_obs" in b[4]:
            ended += int(b[4]["_final_obs"].sum())
            np.testing.assert_array_equal(a[4]["_final_obs"], b[4]["_final_obs"])
            for i in np.flatnonzero(b[4]["_final_obs"]):
                np.testing.assert_array_equal(a[4]["final_obs"][i], b[4]["final_obs"][i])
                assert a[4]["final_info"]["gait_steps"][i] == b[4]["final_info"]["gait_steps"][i]
    assert ended >= n, "episodes should end within 60 steps"


def _assert_same_info(native: dict, sync: dict) -> None:
    """Every key of SyncVectorEnv's info is in the native one, with the same mask and values
    (None / 0 where the mask is False); the native info has no reason where none terminated."""
    for key, expected in sync.items():
        if key in ("final_obs", "final_info"):
            continue
        assert key in native, key
        got = native[key]
        if expected.dtype == object:
            assert list(got) == list(expected), (key, got, expected)
        else:
            np.testing.assert_array_equal(got, expected, err_msg=key)


@pytest.mark.parametrize("mode", ["NEXT_STEP", "SAME_STEP"])
def test_time_limit_and_info_match_gymnasiums_sync_vector_env(mode: str) -> None:
    """`make_vec(..., max_episode_steps=n)` works in the native mode as in the sync one, and the
    infos agree key by key: `termination_reason` absent (None) where nothing terminated, and a
    sub-env reset in the step carries its reset's (empty) info at the top level."""
    from gymnasium.vector import AutoresetMode, SyncVectorEnv

    autoreset = getattr(AutoresetMode, mode)
    n, limit, kwargs = 3, 7, {"max_gait_steps": 50, "action_mode": "full"}  # full: random torques can slip
    native = gym.make_vec(thruster_biped.ENV_ID, num_envs=n, max_episode_steps=limit, autoreset_mode=autoreset, **kwargs)
    assert native.unwrapped.max_episode_steps == limit and native.unwrapped.autoreset_mode == autoreset
    sync = SyncVectorEnv([lambda: gym.make(thruster_biped.ENV_ID, max_episode_steps=limit, **kwargs) for _ in range(n)],
                         autoreset_mode=autoreset)
    obs_a, _ = native.reset(seed=9)
    obs_b, _ = sync.reset(seed=9)
    np.testing.assert_array_equal(obs_a, obs_b)
    rng = np.random.default_rng(3)
    truncations = terminations = 0
    for _ in range(80):
        actions = rng.uniform(-0.6, 0.6, (n, 3)).astype(np.float32)
        a, b = native.step(actions), sync.step(actions)
        for x, y in zip(a[:4], b[:4]):
            np.testing.assert_array_equal(x, y)
        _assert_same_info(a[4], b[4])
        if "final_info" in b[4]:
            _assert_same_info(a[4]["final_info"], b[4]["final_info"])
        truncations += int(np.sum(a[3] & ~a[2]))
        terminations += int(np.sum(a[2]))
    assert truncations > 0 and terminations > 0


def test_max_episode_steps_is_validated() -> None:
    for bad in [0, -1, 2.5, True]:
        with pytest.raises(thruster_biped.InvalidParameterError, match="max_episode_steps"):
            thruster_biped.ThrusterBipedVectorEnv(num_envs=2, max_episode_steps=bad)
