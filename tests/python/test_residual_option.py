"""The ``residual`` option (``thruster_biped.Residual`` and ``Shield``, or their dicts), the error
for the old flat keywords, ``upgrade_env_kwargs`` and old run files, and ``NmpcOptions``."""

from __future__ import annotations

import json
import math
import pickle
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import thruster_biped
from thruster_biped import InvalidParameterError, NmpcOptions, NmpcPolicy, Residual, Shield, upgrade_env_kwargs
from thruster_biped.train import benchmark

PAIR = dict(thrusters="pair", thrust_phases="gait", action_mode="full")


def _walk(env: thruster_biped.ThrusterBipedEnv, seed: int, steps: int = 200) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    seen = [obs]
    for _ in range(steps):
        obs, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        seen.append(obs)
        if terminated or truncated:
            break
    return seen


def test_the_dataclass_and_the_dict_are_one_option() -> None:
    """A ``Residual``, its dict and a partial dict (missing fields at their defaults) make the same
    env; the env's config holds the complete dict, which makes it again (and pickles)."""
    option = Residual(window="nmpc", single_support="guard", thrust_scale=5.0, shield=Shield(friction_backoff=0.1))
    as_dict = {"window": "nmpc", "single_support": "guard", "thrust_scale": 5, "shield": {"friction_backoff": 0.1}}
    a = thruster_biped.ThrusterBipedEnv(**PAIR, residual=option)
    b = thruster_biped.ThrusterBipedEnv(**PAIR, residual=as_dict)
    assert a.config["residual"] == b.config["residual"] == option.as_dict()
    assert a.config["residual"]["shield"] == {"friction_backoff": 0.1, "check_default_law": False}
    assert thruster_biped.default_config()["residual"] is None
    assert thruster_biped.ThrusterBipedEnv(residual={}).config["residual"] == Residual().as_dict()
    c = thruster_biped.ThrusterBipedEnv(**{**PAIR, **{k: v for k, v in a.config.items() if k != "action_mode"}})
    walks = [_walk(env, seed=2) for env in (a, b, c)]
    for other in walks[1:]:
        assert len(other) == len(walks[0]) and all(np.array_equal(x, y) for x, y in zip(walks[0], other))
    copy = pickle.loads(pickle.dumps(a))
    assert copy.config == a.config
    vector = thruster_biped.ThrusterBipedVectorEnv(num_envs=2, **PAIR, residual=as_dict)
    assert vector.config["residual"] == option.as_dict()
    assert gym.make("ThrusterBiped-v0", residual=option).unwrapped.config["residual"]["window"] == "nmpc"


@pytest.mark.parametrize("bad, name", [
    (dict(window="mpc"), "window"), (dict(single_support="on"), "single_support"), (dict(thrust_scale=0.0), "thrust_scale"),
    (dict(torque_scale=math.nan), "torque_scale"), (dict(thrust_scale="5"), "thrust_scale"), (dict(shield=True), "shield"),
    (dict(shield=dict(friction_backoff=1.0)), "friction_backoff"), (dict(shield=dict(check_default_law=1)), "check_default_law"),
    (dict(shield=dict(backoff=0.1)), "shield"), (dict(scale=1.0), "residual"),
])
def test_wrong_shapes_and_values_are_refused_by_name(bad: dict, name: str) -> None:
    with pytest.raises(InvalidParameterError, match=name):
        thruster_biped.ThrusterBipedEnv(residual=bad)
    with pytest.raises(InvalidParameterError, match=name):
        thruster_biped.ThrusterBipedVectorEnv(num_envs=1, residual=bad)
    if "scale" not in bad:  # a field of the dataclass: it checks itself the same way
        with pytest.raises(InvalidParameterError, match=name):
            Residual(**bad)


@pytest.mark.parametrize("bad", [True, 1, "nmpc", [("window", "nmpc")]])
def test_a_residual_that_is_no_option_is_refused(bad) -> None:
    with pytest.raises(InvalidParameterError, match="residual"):
        thruster_biped.ThrusterBipedEnv(residual=bad)


def test_the_old_flat_keywords_name_the_new_option() -> None:
    for old in (dict(residual_actions=True), dict(residual_shield_friction_backoff=0.2), dict(residual_window="nmpc")):
        with pytest.raises(TypeError, match=r"residual=thruster_biped\.Residual") as err:
            thruster_biped.ThrusterBipedEnv(**old)
        assert "upgrade_env_kwargs" in str(err.value)
        with pytest.raises(TypeError, match="residual"):
            gym.make("ThrusterBiped-v0", **old)
        with pytest.raises(TypeError, match="residual"):
            thruster_biped.ThrusterBipedVectorEnv(num_envs=1, **old)


def test_upgrade_env_kwargs_keeps_every_old_configuration() -> None:
    """Each valid old flat configuration upgrades to the option that walks bit for bit as it did:
    a backoff above 0 turned the default law's check on."""
    assert upgrade_env_kwargs({"friction": 0.3}) == {"friction": 0.3}
    assert upgrade_env_kwargs({"residual_actions": False, "residual_thrust_scale": 5.0}) == {"residual": None}
    assert upgrade_env_kwargs({"residual_actions": True}) == {"residual": Residual().as_dict()}
    old = dict(residual_actions=True, residual_single_support="guard", residual_shield=True, residual_thrust_scale=5.0,
               residual_torque_scale=0.5, residual_window="nmpc", residual_shield_friction_backoff=0.2, push_impulse=0.04)
    assert upgrade_env_kwargs(old) == {"push_impulse": 0.04, "residual": Residual(
        window="nmpc", single_support="guard", thrust_scale=5.0, torque_scale=0.5,
        shield=Shield(friction_backoff=0.2, check_default_law=True)).as_dict()}
    plain_shield = upgrade_env_kwargs(dict(residual_actions=True, residual_single_support="guard", residual_shield=True))
    assert plain_shield["residual"]["shield"] == {"friction_backoff": 0.0, "check_default_law": False}
    for never_valid in (dict(residual_single_support="guard"), dict(residual_actions=True, residual_shield_friction_backoff=0.2),
                        dict(residual_actions=True, residual=None)):
        with pytest.raises(InvalidParameterError):
            upgrade_env_kwargs(never_valid)


def test_an_old_run_file_loads(tmp_path: Path) -> None:
    """A run.json with the flat keys of an older version: the benchmark rebuilds the policy's
    channels as the ``residual`` option (the shipped pair recipe's keywords)."""
    old = {"action_mode": "full", "thrusters": "pair", "thrust_phases": "gait", "residual_actions": True,
           "residual_thrust_scale": 5.0, "residual_single_support": "guard", "residual_shield": True,
           "friction_reward_backoff": 0.2, "randomize_masses": 0.2}
    (tmp_path / "run.json").write_text(json.dumps({"env_kwargs": old}))
    kwargs = benchmark.run_env_kwargs(tmp_path / "final_model.zip", action_dim=4)
    assert kwargs == {"action_mode": "full", "thrusters": "pair", "thrust_phases": "gait",
                      "residual": Residual(single_support="guard", thrust_scale=5.0, shield=Shield()).as_dict()}
    env = thruster_biped.ThrusterBipedEnv(**kwargs)
    assert env.action_space.shape == (4,)


def test_nmpc_options_and_the_shorthand_are_one() -> None:
    """``NmpcPolicy(env, options=NmpcOptions(...))`` and its keyword shorthand decide the same; both
    at once, and bad options, are refused."""
    env = thruster_biped.ThrusterBipedEnv(**PAIR)
    copy = thruster_biped.ThrusterBipedEnv(**PAIR)
    options = NmpcOptions(horizon="window", single_support="guard", friction_backoff=0.1)
    a, b = NmpcPolicy(env, options=options), NmpcPolicy(copy, single_support="guard", friction_backoff=0.1)
    assert a.options == b.options == options and b.friction_backoff == 0.1 and b.horizon == "window"
    obs_a, _ = env.reset(seed=1)
    obs_b, _ = copy.reset(seed=1)
    for _ in range(30):
        act_a, act_b = a.predict(obs_a)[0], b.predict(obs_b)[0]
        assert np.array_equal(act_a, act_b)
        obs_a = env.step(act_a)[0]
        obs_b = copy.step(act_b)[0]
    assert np.array_equal(env.unwrapped.nmpc_action(options=options)[0], env.unwrapped.nmpc_action(friction_backoff=0.1)[0])
    with pytest.raises(InvalidParameterError, match="not both"):
        NmpcPolicy(env, horizon="impact", options=options)
    for bad in (dict(horizon="forever"), dict(model="oracle"), dict(single_support="off", design_push=0.04),
                dict(friction_backoff=1.0), dict(design_push=True)):
        with pytest.raises(InvalidParameterError):
            NmpcOptions(**bad)
    with pytest.raises(InvalidParameterError, match="options"):
        NmpcPolicy(env, options={"horizon": "window"})


def test_the_nmpc_options_defaults_are_the_cores() -> None:
    """``NmpcOptions()`` names the core's defaults (its fields are a second spelling of the Rust
    struct's): the core completes an empty option to the same choices, and to the guard's own
    parameters where the dataclass leaves them None."""
    check = thruster_biped._core.nmpc_options
    core, python = check({}), NmpcOptions().as_dict()
    given = {k: v for k, v in python.items() if v is not None}
    assert given == {k: core[k] for k in given}
    assert check(python) == core
