"""The Stable-Baselines3 adapter over the native batch."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import stable_baselines3 as sb3
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.env_checker import check_env  # noqa: E402
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize  # noqa: E402

import thruster_biped  # noqa: E402
from thruster_biped.sb3 import GroupedVecEnv, ThrusterBipedVecEnv  # noqa: E402


def test_sb3_check_env_passes_without_warnings() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(thruster_biped.ThrusterBipedEnv(), warn=True)


def run_until_done(venv: ThrusterBipedVecEnv, steps: int = 80):
    action = np.full((venv.num_envs, 1), -1.0, np.float32)  # -1 is zero thrust
    for _ in range(steps):
        obs, rewards, dones, infos = venv.step(action)
        assert obs.shape == (venv.num_envs, 16) and rewards.dtype == np.float32
        if dones.any():
            return obs, dones, infos
    raise AssertionError(f"no episode ended in {steps} steps")


@pytest.mark.parametrize(("max_gait_steps", "truncated"), [(1, True), (5, False)])
def test_same_step_autoreset_with_terminal_observation(max_gait_steps: int, truncated: bool) -> None:
    venv = ThrusterBipedVecEnv(num_envs=2, seed=4, max_gait_steps=max_gait_steps)
    obs = venv.reset()
    reference = thruster_biped.ThrusterBipedVectorEnv(num_envs=2, max_gait_steps=max_gait_steps)
    np.testing.assert_array_equal(obs, reference.reset(seed=4)[0])
    # Zero thrust: the robot completes one gait step and stalls in the next single support.
    obs, dones, infos = run_until_done(venv)
    assert dones.all()
    for i in range(2):
        info = infos[i]
        assert info["TimeLimit.truncated"] is truncated
        assert ("termination_reason" in info) is not truncated
        if not truncated:
            assert info["termination_reason"] == "stalled"
        assert info["terminal_observation"].shape == (16,)
        assert not np.array_equal(info["terminal_observation"], obs[i])
        # The returned observation is the first of a new episode: at the start of the first window.
        assert obs[i][6] == pytest.approx(0.02)


def test_ppo_runs_under_vec_monitor_and_vec_normalize(tmp_path) -> None:
    venv = VecNormalize(VecMonitor(ThrusterBipedVecEnv(num_envs=4, seed=0)))
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=256)
    model.save(tmp_path / "ppo")
    venv.save(str(tmp_path / "vecnormalize.pkl"))
    loaded = PPO.load(tmp_path / "ppo", device="cpu")
    obs = venv.reset()
    actions, _ = loaded.predict(obs, deterministic=True)
    assert actions.shape == (4, 1)
    assert np.all(np.abs(actions) <= 1.0)


def test_per_env_attribute_and_method_access() -> None:
    venv = ThrusterBipedVecEnv(num_envs=2, seed=0, max_gait_steps=3)
    venv.reset()
    specs = venv.get_attr("spec")
    assert len(specs) == 2 and specs[0].id == thruster_biped.ENV_ID and specs[0].kwargs["max_gait_steps"] == 3
    assert venv.get_attr("config", indices=[1])[0]["max_gait_steps"] == 3
    venv.set_attr("tag", "shared")
    assert venv.get_attr("tag") == ["shared", "shared"]
    assert venv.env_method("get_wrapper_attr", "config")[0]["max_gait_steps"] == 3
    actions = venv.env_method("nmpc_actions", indices=[0, 1])
    assert len(actions) == 2 and actions[0][0].shape == (2, 1)
    with pytest.raises(AttributeError):
        venv.env_method("no_such_method")
    with pytest.raises(AttributeError):
        venv.get_attr("no_such_attribute")


def test_grouped_vec_env_is_its_groups_side_by_side() -> None:
    """Sub-env i of the grouped env is sub-env i - start of its group, seeded s + i as one batch
    would be, stepped with its rows of the actions; SB3's per-index methods answer from the group."""
    frictions = (0.3, 0.26)
    grouped = GroupedVecEnv([ThrusterBipedVecEnv(num_envs=2, friction=mu, max_gait_steps=2) for mu in frictions], seed=7)
    alone = [ThrusterBipedVecEnv(num_envs=2, friction=mu, max_gait_steps=2, seed=7 + 2 * k) for k, mu in enumerate(frictions)]
    assert grouped.num_envs == 4
    np.testing.assert_array_equal(grouped.reset(), np.concatenate([g.reset() for g in alone]))
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(60):
        actions = rng.uniform(-1, 1, (4, 1)).astype(np.float32)
        obs, rewards, dones, infos = grouped.step(actions)
        parts = [g.step(actions[2 * k:2 * k + 2]) for k, g in enumerate(alone)]
        np.testing.assert_array_equal(obs, np.concatenate([p[0] for p in parts]))
        np.testing.assert_array_equal(rewards, np.concatenate([p[1] for p in parts]))
        np.testing.assert_array_equal(dones, np.concatenate([p[2] for p in parts]))
        assert [i.get("termination_reason") for i in infos] == [i.get("termination_reason") for p in parts for i in p[3]]
        ended += int(dones.sum())
    assert ended > 0  # the autoreset was exercised
    spec = grouped.get_attr("spec")
    assert [s.kwargs["friction"] for s in spec] == [0.3, 0.3, 0.26, 0.26]
    with pytest.raises(ValueError, match="share"):
        GroupedVecEnv([ThrusterBipedVecEnv(num_envs=1), ThrusterBipedVecEnv(num_envs=1, action_mode="full")])
