"""Behaviour pinned across refactors: digests of long seeded rollouts of the single and the vector
env, both action modes, with domain randomisation, pushes and reset noise on.

Each digest covers the observations (float32 bytes), rewards, both flags and a fixed set of info
values (float64 bytes, in a fixed key order), over 10,000 env steps with a reset (a new seed) at
every episode end.

History: the digests were recorded before the env moved from the binding into the Rust core (issue
14) and held after it, but for observation entry 14, whose definition was unified then (Version
History). Issue 15 (thrust through the whole gait, thruster sets) kept them; its landing also fixed
the clock after a push (a push cut an integration step short, and the next step's end time
skipped the rest of the cut step), which changes the time, the hip work and the gait-step speed
after each push, nothing else. So ``EXPECTED_WITHOUT_PUSHES``, the same rollouts with pushes off,
recorded before issue 15, asserts that the new keywords at their defaults change nothing, and
``EXPECTED`` (pushes on) was recorded after the fix.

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
    ("single", "thrust"): "aa007fbfe942434860ef25506665a19210c9214925b8978ea9dbd2d54702e515",
    ("single", "full"): "af25c07a77cb33da4234380c1334bfa842a12d713831ae77a5ec9696d232720d",
    ("vector", "thrust"): "78833d13e9cc09d17f776715e37b8f787b1ab063a949ad8ceec2dc3274a418e4",
    ("vector", "full"): "2a6820a5a72da68aed58cdce77779cd4e1033e4450ff57cf33ba14bbf68fc5ea",
}
EXPECTED_WITHOUT_PUSHES = {
    ("single", "thrust"): "a8cd21f6a304451f8e852156e178919c287ba9d6311580f271e05f3d858cbfef",
    ("single", "full"): "04d23c0d7b38b777c874ac444bb20ca3b57b9800e4bc52a98da6d1b2669d6cbc",
    ("vector", "thrust"): "07e58d2cae4148515d0daa6c5f375117e7f9357ee4fedb7661dc658e8432db63",
    ("vector", "full"): "a026443e0e7b2ecfcb665865cde884aa2da44c5cbdf5a334a3dbffcd767c85f8",
}
NO_PUSHES = {k: v for k, v in KWARGS.items() if not k.startswith("push")}


class Digest:
    def __init__(self) -> None:
        self.full = hashlib.sha256()

    def add_obs(self, obs: np.ndarray) -> None:
        self.full.update(np.ascontiguousarray(obs, dtype=np.float32).tobytes())

    def add(self, *values: object) -> None:
        for v in values:
            self.full.update(np.ascontiguousarray(np.asarray(v, dtype=np.float64)).tobytes())


def actions(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    # Small corrections around the middle of the range: episodes both walk and fail.
    return rng.uniform(-0.4, 0.4, size=shape)


def single_digest(mode: str, kwargs: dict[str, object] = KWARGS) -> Digest:
    env = ThrusterBipedEnv(action_mode=mode, **kwargs)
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


def vector_digest(mode: str, kwargs: dict[str, object] = KWARGS) -> Digest:
    n = 8
    envs = ThrusterBipedVectorEnv(num_envs=n, action_mode=mode, **kwargs)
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
@pytest.mark.parametrize("pushes", [True, False])
def test_rollout_digest_is_unchanged(kind: str, mode: str, pushes: bool) -> None:
    kwargs = KWARGS if pushes else NO_PUSHES
    d = single_digest(mode, kwargs) if kind == "single" else vector_digest(mode, kwargs)
    assert d.full.hexdigest() == (EXPECTED if pushes else EXPECTED_WITHOUT_PUSHES)[(kind, mode)]
