"""``NmpcPolicy.predict`` decides once per env step, checks its observation, and ``label`` is a
function of the state (issue 36)."""

from __future__ import annotations

import copy
import itertools

import numpy as np
import pytest

import thruster_biped
from thruster_biped import InvalidParameterError, NmpcPolicy

#: Every NMPC option a predict can differ by: (horizon, action_mode, thrusters, thrust_phases, single_support).
OPTIONS = [
    (horizon, mode, thrusters, phases, support)
    for horizon, mode, thrusters in itertools.product(("window", "impact"), ("thrust", "full"), ("paper", "pair"))
    for phases, support in (("window", "guard"), ("gait", "guard"), ("gait", "off"))
]

#: Env steps per rollout: a whole window (and, with thrust_phases="gait", single-support steps).
STEPS = 14


def _rollout(option: tuple[str, ...], calls_per_step: int, vectorized: bool) -> list[np.ndarray]:
    """The actions of a seeded NMPC rollout with ``calls_per_step`` predicts at each env step
    (all of which must agree)."""
    horizon, mode, thrusters, phases, support = option
    kwargs = dict(action_mode=mode, thrusters=thrusters, thrust_phases=phases, max_gait_steps=3)
    env = thruster_biped.ThrusterBipedVectorEnv(num_envs=2, **kwargs) if vectorized else thruster_biped.ThrusterBipedEnv(**kwargs)
    policy = NmpcPolicy(env, horizon=horizon, single_support=support)
    obs, _ = env.reset(seed=11)
    actions = []
    for _ in range(STEPS):
        first, _ = policy.predict(obs)
        for _ in range(calls_per_step - 1):
            again, _ = policy.predict(obs)
            np.testing.assert_array_equal(again, first, err_msg=f"{option}: a second predict at the same env step differs")
        actions.append(first)
        obs, _, terminated, truncated, _ = env.step(first)
        if not vectorized and (terminated or truncated):
            break
    return actions


@pytest.mark.parametrize("option", OPTIONS, ids=["-".join(o) for o in OPTIONS])
def test_predict_twice_at_one_step_is_the_same_and_the_plan_advances_with_the_env(option: tuple[str, ...]) -> None:
    for vectorized in (False, True):
        once = _rollout(option, 1, vectorized)
        thrice = _rollout(option, 3, vectorized)
        # The calls between steps do not advance the plan: the rollouts are the same.
        assert len(once) == len(thrice)
        for k, (a, b) in enumerate(zip(once, thrice)):
            np.testing.assert_array_equal(a, b, err_msg=f"{option} vectorized={vectorized}: step {k}")


def test_stale_or_foreign_observations_raise_in_both_paths() -> None:
    env = thruster_biped.ThrusterBipedEnv(action_mode="full")
    policy = NmpcPolicy(env, horizon="impact")
    first, _ = env.reset(seed=100)
    obs, *_ = env.step(policy.predict(first)[0])
    for bad in (first, np.zeros(5), np.zeros_like(obs), obs[None, :].repeat(2, axis=0), np.array(["x"] * obs.size), obs + 1e-3):
        with pytest.raises(InvalidParameterError):
            policy.predict(bad)
    # The current observation, alone or as a batch of one, float32 or float64.
    a, _ = policy.predict(obs)
    b, _ = policy.predict(obs.astype(np.float64)[None, :])
    np.testing.assert_array_equal(b[0], a)

    venv = thruster_biped.ThrusterBipedVectorEnv(num_envs=3, action_mode="full")
    vpolicy = NmpcPolicy(venv)
    vfirst, _ = venv.reset(seed=5)
    vobs, *_ = venv.step(vpolicy.predict(vfirst)[0])
    for bad in (vfirst, vobs[:2], vobs[0], vobs[::-1].copy()):
        with pytest.raises(InvalidParameterError):
            vpolicy.predict(bad)
    vpolicy.predict(vobs)


@pytest.mark.parametrize("horizon", ["window", "impact"])
def test_the_label_depends_on_the_state_only(horizon: str) -> None:
    env = thruster_biped.ThrusterBipedEnv(action_mode="full", thrusters="pair")
    policy = NmpcPolicy(env, horizon=horizon)
    obs, _ = env.reset(seed=100)
    for _ in range(3):
        obs, *_ = env.step(policy.predict(obs)[0])
    label, info = policy.label(obs)
    assert info["nmpc_label_converged"] and info["nmpc_label_iterations"] >= 1, info
    assert info["nmpc_label_last_change"] <= 1e-6
    assert label.shape == env.action_space.shape and np.all(np.abs(label) <= 1.0)
    # A copy of the env, with no NMPC history, labels its state the same way; so does the same
    # env after more predicts and another label.
    twin = copy.deepcopy(env)
    np.testing.assert_array_equal(NmpcPolicy(twin, horizon=horizon).label(obs)[0], label)
    policy.predict(obs)
    np.testing.assert_array_equal(policy.label(obs)[0], label)
    with pytest.raises(InvalidParameterError):
        policy.label(np.zeros_like(obs))
    for bad in (0.0, -1.0, float("nan"), True, "x"):
        with pytest.raises(InvalidParameterError):
            policy.label(obs, tolerance=bad)
    for bad in (0, -3, 1.5, True, 10**9):
        with pytest.raises(InvalidParameterError):
            policy.label(obs, max_iterations=bad)


def test_a_label_leaves_the_running_nmpc_as_it_was() -> None:
    runs = []
    for with_labels in (False, True):
        env = thruster_biped.ThrusterBipedEnv(action_mode="thrust")
        policy = NmpcPolicy(env, horizon="impact")
        obs, _ = env.reset(seed=3)
        actions = []
        for _ in range(12):
            if with_labels:
                policy.label(obs)
            a, _ = policy.predict(obs)
            actions.append(a)
            obs, *_ = env.step(a)
        runs.append(np.array(actions))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_vector_labels_are_the_single_envs_labels() -> None:
    venv = thruster_biped.ThrusterBipedVectorEnv(num_envs=2, action_mode="full")
    vpolicy = NmpcPolicy(venv)
    vobs, _ = venv.reset(seed=[4, 9])
    labels, info = vpolicy.label(vobs)
    assert labels.shape == (2, 3) and info["nmpc_label_converged"].shape == (2,)
    for i, seed in enumerate((4, 9)):
        env = thruster_biped.ThrusterBipedEnv(action_mode="full")
        obs, _ = env.reset(seed=seed)
        np.testing.assert_array_equal(NmpcPolicy(env).label(obs)[0], labels[i])
