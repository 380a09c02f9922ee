"""Behaviour pinned across refactors: digests of long seeded rollouts of the single and the vector
env, both action modes, with domain randomisation, pushes and reset noise on.

The digests were recorded before the env moved from the binding into the Rust core (issue 14) and
are asserted after it: moving code must not change a single bit of an episode. Each digest covers
the observations (float32 bytes), rewards, both flags and a fixed set of info values (float64
bytes, in a fixed key order), over 10,000 env steps with a reset (a new seed) at every episode end.

``OBS14`` digests leave observation entry 14 (the phase-velocity error) out: its definition was
unified with the reward's (issue 14, Version History), which changed only that entry; the digest
without it was recorded before the unification and still holds after it.

The digests are bit-exact on one platform (x86_64, this Rust toolchain); another libm may differ
in the last bit, and then these tests say so rather than pass.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from thruster_biped import ThrusterBipedEnv, ThrusterBipedVectorEnv

STEPS = 10_000
KWARGS = dict(
    reset_noise_scale=0.05,
    randomize_masses=0.1,
    randomize_lengths=0.05,
    randomize_friction=0.1,
    randomize_thrust_limit=0.1,
    push_probability=0.5,
    push_impulse=0.02,
)
# Info values every version of the env reports (added keys do not change the digest).
INFO_KEYS = (
    "reward_invariance", "reward_friction", "reward_thrust", "reward_step", "reward_speed", "reward_termination",
    "stance_force", "rear_force", "rear_contact", "min_friction_margin", "min_stance_normal", "push", "window_end",
    "invariance_error", "invariance_output_error", "phase_velocity_error", "gait_step_speed", "hip_advance", "hip_work",
    "thrust_energy", "gait_steps", "step_completed", "time", "thrust",
)

EXPECTED = {
    ("single", "thrust"): "8d79584d20dd660be686ec37caf746bb1a0234e4698756e2eb155ba5a68a4557",
    ("single", "full"): "68f1f5dc115e93c0c5025fa2ca5dfd4fc8ff1d34055331b19b5d0bc77f0da660",
    ("vector", "thrust"): "b868185593be1c57fbac19727683edfb9ae7a4da78e8d250f2346c0299c57108",
    ("vector", "full"): "2f77abaa97c33b250194bad637aef2e5f6d2d0708e59e513209cc512ca403019",
}
EXPECTED_WITHOUT_OBS14 = {
    ("single", "thrust"): "4c03396b7155ea25810e1ef23f8d187675502cf14a5a28b33ed325150922acda",
    ("single", "full"): "f8d12948cfa03a88370cb14a9b17b9d295e7b22a804e0fed28ab969296f3fa00",
    ("vector", "thrust"): "b2153f9961c9768676d0d538f5fabda45880aa5e34c00f399c83533fb651c162",
    ("vector", "full"): "7016356093d92836d8bd0eefb897b260c6da86abba7ea27327a050e6c106566e",
}


class Digest:
    def __init__(self) -> None:
        self.full = hashlib.sha256()
        self.without_obs14 = hashlib.sha256()

    def add_obs(self, obs: np.ndarray) -> None:
        obs = np.ascontiguousarray(obs, dtype=np.float32)
        self.full.update(obs.tobytes())
        self.without_obs14.update(np.delete(obs, 14, axis=-1).tobytes())

    def add(self, *values: object) -> None:
        for v in values:
            b = np.ascontiguousarray(np.asarray(v, dtype=np.float64)).tobytes()
            self.full.update(b)
            self.without_obs14.update(b)


def actions(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    # Small corrections around the middle of the range: episodes both walk and fail.
    return rng.uniform(-0.4, 0.4, size=shape)


def single_digest(mode: str) -> Digest:
    env = ThrusterBipedEnv(action_mode=mode, **KWARGS)
    rng = np.random.default_rng(7)
    d = Digest()
    seed = 100
    obs, _ = env.reset(seed=seed)
    d.add_obs(obs)
    for _ in range(STEPS):
        obs, reward, terminated, truncated, info = env.step(actions(rng, env.action_space.shape))
        d.add_obs(obs)
        d.add(reward, terminated, truncated, *(info[k] for k in INFO_KEYS))
        if terminated or truncated:
            seed += 1
            obs, _ = env.reset(seed=seed)
            d.add_obs(obs)
    return d


def vector_digest(mode: str) -> Digest:
    n = 8
    envs = ThrusterBipedVectorEnv(num_envs=n, action_mode=mode, **KWARGS)
    rng = np.random.default_rng(11)
    d = Digest()
    obs, _ = envs.reset(seed=200)
    d.add_obs(obs)
    for _ in range(STEPS // n):
        obs, reward, terminated, truncated, info = envs.step(actions(rng, envs.action_space.shape))
        d.add_obs(obs)
        d.add(reward, terminated, truncated, *(info[k] for k in INFO_KEYS))
    return d


@pytest.mark.parametrize("mode", ["thrust", "full"])
@pytest.mark.parametrize("kind", ["single", "vector"])
def test_rollout_digest_is_unchanged(kind: str, mode: str) -> None:
    d = single_digest(mode) if kind == "single" else vector_digest(mode)
    assert d.without_obs14.hexdigest() == EXPECTED_WITHOUT_OBS14[(kind, mode)]
    assert d.full.hexdigest() == EXPECTED[(kind, mode)]
