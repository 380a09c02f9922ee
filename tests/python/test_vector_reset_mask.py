"""The native vector env's partial reset (gymnasium's ``reset_mask`` option) and autoreset DISABLED."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from thruster_biped import InvalidParameterError, SimulationStateError, ThrusterBipedEnv, ThrusterBipedVectorEnv


def step_many(envs, steps: int, seed: int) -> list[bytes]:
    rng = np.random.default_rng(seed)
    return [envs.step(rng.uniform(-0.2, 0.2, envs.action_space.shape))[0].tobytes() for _ in range(steps)]


def test_reset_mask_resets_only_the_masked_sub_envs() -> None:
    envs = ThrusterBipedVectorEnv(num_envs=4, reset_noise_scale=0.05)
    envs.reset(seed=0)
    step_many(envs, 7, seed=1)
    untouched = copy.deepcopy(envs)
    mask = np.array([True, False, True, False])
    obs, info = envs.reset(seed=50, options={"reset_mask": mask})
    assert info == {}
    # The masked sub-envs are the single env reset with seed 50 + i ...
    for i in (0, 2):
        single = ThrusterBipedEnv(reset_noise_scale=0.05)
        assert np.array_equal(obs[i], single.reset(seed=50 + i)[0])
    # ... and the others went on untouched: their next steps are those of a copy never reset.
    rng_actions = np.random.default_rng(2).uniform(-0.2, 0.2, (12, *envs.action_space.shape))
    for a in rng_actions:
        o1 = envs.step(a)[0]
        o2 = untouched.step(a)[0]
        assert np.array_equal(o1[[1, 3]], o2[[1, 3]])
    # Without a seed the masked sub-envs' generators go on (no reseeding), the others still untouched.
    before = envs.get_state()
    obs2, _ = envs.reset(options={"reset_mask": np.array([False, True, False, False])})
    after = envs.get_state()
    assert [after["envs"][i] == before["envs"][i] for i in range(4)] == [True, False, True, True]
    assert obs2.shape == (4, envs.single_observation_space.shape[0])


def test_bad_reset_masks_are_refused() -> None:
    envs = ThrusterBipedVectorEnv(num_envs=3)
    envs.reset(seed=0)
    for bad in [[True, False], np.array([1, 0, 1]), "yes", np.ones((3, 1), bool)]:
        with pytest.raises(InvalidParameterError):
            envs.reset(options={"reset_mask": bad})
    with pytest.raises(InvalidParameterError):
        envs.reset(options={"reset_mask": np.ones(3, bool), "other": 1})
    with pytest.raises(InvalidParameterError):
        envs.reset(seed=[1, 2], options={"reset_mask": np.ones(3, bool)})


def test_autoreset_disabled_waits_for_the_caller() -> None:
    envs = ThrusterBipedVectorEnv(num_envs=3, max_gait_steps=1, autoreset_mode=AutoresetMode.DISABLED)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.DISABLED
    envs.reset(seed=4)
    zeros = np.zeros(envs.action_space.shape)
    done = np.zeros(3, bool)
    for _ in range(100):
        _, _, terminated, truncated, _ = envs.step(zeros)
        done = terminated | truncated
        if done.any():
            break
    assert done.any(), "a one-gait-step episode ends within 100 env steps"
    with pytest.raises(SimulationStateError, match="reset_mask"):
        envs.step(zeros)
    obs, _ = envs.reset(options={"reset_mask": done})
    _, rewards, terminated, truncated, info = envs.step(zeros)
    # No sub-env was reset by the step: every one stepped (its info is present).
    assert info["_time"].all()
    assert np.all(np.isfinite(rewards))
