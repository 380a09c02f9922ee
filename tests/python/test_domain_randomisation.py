"""Model keywords and domain randomisation."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import thruster_biped
from thruster_biped import InvalidParameterError


def first_window(env: gym.Env, seed: int) -> np.ndarray:
    obs, _ = env.reset(seed=seed)
    trace = [obs]
    for _ in range(10):
        obs, *_ = env.step(np.array([-0.1], np.float32))
        trace.append(obs)
    return np.stack(trace)


def test_randomised_models_differ_between_seeds_and_repeat_for_a_seed() -> None:
    kwargs = {"randomize_masses": 0.2, "randomize_lengths": 0.1, "randomize_friction": 0.2, "randomize_thrust_limit": 0.2}
    a = first_window(thruster_biped.ThrusterBipedEnv(**kwargs), seed=1)
    b = first_window(thruster_biped.ThrusterBipedEnv(**kwargs), seed=1)
    c = first_window(thruster_biped.ThrusterBipedEnv(**kwargs), seed=2)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-3
    # Without randomisation the velocity noise alone is much smaller than what the models change.
    plain = first_window(thruster_biped.ThrusterBipedEnv(reset_noise_scale=0.0), seed=1)
    assert np.abs(a - plain).max() > 1e-3


def test_the_plant_is_the_episode_draw_within_its_ranges() -> None:
    kwargs = {"randomize_masses": 0.2, "randomize_lengths": 0.1, "randomize_friction": 0.2, "randomize_thrust_limit": 0.3}
    nominal = thruster_biped.ThrusterBipedEnv(thrusters="pair")
    nominal.reset(seed=1)
    base = nominal.plant()
    assert base["friction"] == nominal.unwrapped.config["friction"] == 0.3
    assert len(base["max_thrust"]) == 2
    env = thruster_biped.ThrusterBipedEnv(thrusters="pair", **kwargs)
    vector = thruster_biped.ThrusterBipedVectorEnv(num_envs=3, thrusters="pair", **kwargs)
    vector.reset(seed=5)
    drawn = []
    for i, plant in enumerate(vector.plants()):
        env.reset(seed=5 + i)
        single = env.plant()
        assert single.keys() == plant.keys() == base.keys()
        for key in ("friction", "torso_mass", "leg_length"):
            assert single[key] == plant[key]
        np.testing.assert_array_equal(single["max_thrust"], plant["max_thrust"])
        assert abs(plant["friction"] / base["friction"] - 1) <= 0.2 + 1e-12
        assert abs(plant["torso_mass"] / base["torso_mass"] - 1) <= 0.2 + 1e-12
        assert abs(plant["leg_length"] / base["leg_length"] - 1) <= 0.1 + 1e-12
        assert np.all(np.abs(plant["max_thrust"] / base["max_thrust"] - 1) <= 0.3 + 1e-12)
        drawn.append(plant["friction"])
    assert len(set(drawn)) == 3
    # A seed draws the same plant again.
    env.reset(seed=5)
    assert env.plant()["friction"] == drawn[0]


def test_model_keywords_change_the_physics() -> None:
    low = thruster_biped.ThrusterBipedEnv(max_thrust=30.0)
    low.reset(seed=0)
    _, _, _, _, info = low.step(np.array([1.0], np.float32))
    assert info["thrust"][0] == pytest.approx(30.0)
    slippery = thruster_biped.ThrusterBipedEnv(friction=0.05)
    slippery.reset(seed=0)
    _, _, terminated, _, info = slippery.step(np.array([1.0], np.float32))
    assert terminated and info["termination_reason"] == "slip"


@pytest.mark.parametrize(
    "kwargs",
    [{"friction": float("nan")}, {"friction": -0.1}, {"max_thrust": float("inf")}, {"torque_limit": 0.0},
     {"randomize_masses": 0.7}, {"randomize_friction": -0.1}, {"randomize_lengths": float("nan")},
     {"push_impulse": 10.5}, {"push_impulse": float("nan")}, {"push_impulse": -0.01}],
)
def test_bad_model_parameters_raise_invalid_parameter_error(kwargs: dict) -> None:
    with pytest.raises(InvalidParameterError) as err:
        gym.make(thruster_biped.ENV_ID, **kwargs)
    assert isinstance(err.value, ValueError)


def test_pushes_are_seeded_reported_and_change_the_walk() -> None:
    def pushes(seed: int, **kwargs) -> tuple[list[float], np.ndarray]:
        env = thruster_biped.ThrusterBipedEnv(push_probability=1.0, push_impulse=0.01, **kwargs)
        obs, _ = env.reset(seed=seed)
        applied, trace = [], []
        for _ in range(40):
            obs, _, terminated, _, info = env.step(np.array([-0.1], np.float32))
            trace.append(obs)
            if info["window_end"]:
                applied.append(info["push"])
            assert not terminated
        return applied, np.stack(trace)

    a, ta = pushes(3)
    b, tb = pushes(3)
    assert a == b and len(a) == 4 and all(0 < abs(p) <= 0.01 for p in a)
    np.testing.assert_array_equal(ta, tb)
    plain = thruster_biped.ThrusterBipedEnv()
    plain.reset(seed=3)
    _, _, _, _, info = plain.step(np.array([-0.1], np.float32))
    assert info["push"] == 0.0
    with pytest.raises(InvalidParameterError):
        thruster_biped.ThrusterBipedEnv(push_probability=1.5)
