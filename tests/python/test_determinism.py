"""Seeded resets reproduce trajectories bit for bit."""

from __future__ import annotations

import numpy as np

import thruster_biped

from helpers import run_episodes


def test_same_seed_is_bit_identical_over_200_steps() -> None:
    a, ra = run_episodes(thruster_biped.ThrusterBipedEnv(), seed=42, steps=200)
    b, rb = run_episodes(thruster_biped.ThrusterBipedEnv(), seed=42, steps=200)
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert x.dtype == np.float32
        assert x.tobytes() == y.tobytes()
    assert ra == rb


def test_reseeding_the_same_env_repeats_the_episode() -> None:
    env = thruster_biped.ThrusterBipedEnv()
    first, _ = run_episodes(env, seed=7, steps=60)
    again, _ = run_episodes(env, seed=7, steps=60)
    assert all(x.tobytes() == y.tobytes() for x, y in zip(first, again))


def test_different_seeds_give_different_starts() -> None:
    env = thruster_biped.ThrusterBipedEnv()
    o1, _ = env.reset(seed=1)
    o2, _ = env.reset(seed=2)
    assert not np.array_equal(o1, o2)
    # Positions are not perturbed, only velocities.
    np.testing.assert_array_equal(o1[:3], o2[:3])


def test_unseeded_resets_continue_the_generator() -> None:
    env = thruster_biped.ThrusterBipedEnv()
    o1, _ = env.reset(seed=5)
    o2, _ = env.reset()
    assert not np.array_equal(o1, o2)
    env2 = thruster_biped.ThrusterBipedEnv()
    env2.reset(seed=5)
    o2b, _ = env2.reset()
    assert o2.tobytes() == o2b.tobytes()


def test_zero_noise_gives_the_nominal_start() -> None:
    env = thruster_biped.ThrusterBipedEnv(reset_noise_scale=0.0)
    o1, _ = env.reset(seed=1)
    o2, _ = env.reset(seed=2)
    assert o1.tobytes() == o2.tobytes()


def test_envs_in_threads_match_sequential_runs() -> None:
    """The GIL is released inside the simulation calls; envs stepped from several threads at once
    must still reproduce the sequential results."""
    import threading

    expected = [run_episodes(thruster_biped.ThrusterBipedEnv(), seed=s, steps=150)[0] for s in range(3)]
    results: dict[int, list[np.ndarray]] = {}

    def work(s: int) -> None:
        results[s] = run_episodes(thruster_biped.ThrusterBipedEnv(), seed=s, steps=150)[0]

    threads = [threading.Thread(target=work, args=(s,)) for s in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for s in range(3):
        assert all(x.tobytes() == y.tobytes() for x, y in zip(expected[s], results[s]))
