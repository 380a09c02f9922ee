"""The model API (thruster_biped.model) against invariants of the physics."""

from __future__ import annotations

import numpy as np
import pytest

from thruster_biped import InvalidParameterError, model


def test_walk_mass_matrix_and_newtons_law() -> None:
    walk = model.simulate_walk(3)
    assert walk["completed_steps"] == 3 and walk["termination_reason"] is None
    n = len(walk["time"])
    assert walk["qe"].shape == (n, 5) and walk["stance_force"].shape == (n, 2)
    assert np.all(np.diff(walk["time"]) >= 0)
    assert [e[2] for e in walk["events"]].count("swing_touchdown") == 3
    qe, qde = walk["qe"][5], walk["qde"][5]
    d = model.mass_matrix(qe)
    np.testing.assert_allclose(d, d.T, atol=1e-14)
    assert np.linalg.eigvalsh(d).min() > 0
    # Gravity alone, feet free: the centre of mass falls at g; the generalized bias at rest is M g on y.
    h = model.bias_forces(qe, np.zeros(5))
    assert h[4] == pytest.approx(0.7 * 9.81)
    # Stance foot held, no input: the ground carries the weight plus the inertial forces.
    out = model.ground_forces(qe, np.zeros(5), np.zeros(5))
    assert out["swing"] is None and out["stance"][1] > 0


def test_zero_thrust_fails_and_impact_map_conserves_the_landing_foot() -> None:
    walk = model.simulate_walk(5, "zero")
    assert walk["termination_reason"] == "stalled" and walk["completed_steps"] <= 2
    g = model.gait(np.linspace(0, 1, 5))
    assert g["h"].shape == (5, 2) and np.all(g["nominal_q1_dot"] > 0)
    # The nominal orbit just before impact: theta = 1.
    q1 = g["q1_end"]
    qe = np.array([q1, g["h"][-1][0], g["h"][-1][1], 0.6325 * np.sin(q1), 0.6325 * np.cos(q1)])
    theta_dot = g["nominal_q1_dot"][-1] / (g["q1_end"] - g["q1_start"])
    qd = np.array([g["nominal_q1_dot"][-1], *(g["dh"][-1] * theta_dot)])
    qde = np.array([*qd, 0.6325 * np.cos(q1) * qd[0], -0.6325 * np.sin(q1) * qd[0]])
    imp = model.impact_map(qe, qde)
    assert imp["kind"] == "single_contact" and imp["consistent"] and imp["rejected_pull"] < 0
    j_swing = model.contact_jacobian(qe, "swing")
    np.testing.assert_allclose(j_swing @ imp["qde_post"], 0.0, atol=1e-12)  # the landing foot stops


def test_model_api_refuses_bad_input() -> None:
    with pytest.raises(InvalidParameterError):
        model.mass_matrix(np.zeros(4))
    with pytest.raises(InvalidParameterError):
        model.mass_matrix(np.array([np.nan, 0, 0, 0, 0.6]))
    with pytest.raises(InvalidParameterError):
        model.contact_jacobian(np.zeros(5), "left")
    with pytest.raises(InvalidParameterError):
        model.simulate_walk(2, "fast")


def test_recorded_env_episode_is_the_model_apis_walk() -> None:
    """The env's recording of the default law's actions reproduces ``simulate_walk`` under the
    same law from the same seeded start (the two paths share the simulator, the law and the
    reset noise)."""
    from thruster_biped import _core

    sim = _core.Simulator(reset_noise_scale=0.05, max_gait_steps=3)
    sim.set_recording(True)
    sim.reset(7)
    done = False
    while not done:
        _, _, terminated, truncated, _ = sim.step(sim.default_law_action())
        done = terminated or truncated
    recorded = sim.trajectory()
    walk = model.simulate_walk(3, "recovery", seed=7, noise=0.05)
    assert recorded["completed_steps"] == walk["completed_steps"] == 3
    assert recorded["termination_reason"] is None
    assert recorded["qe"].shape == walk["qe"].shape
    for key in ("time", "qe", "qde", "torque", "thrust"):
        np.testing.assert_allclose(recorded[key], walk[key], rtol=0, atol=1e-9, err_msg=key)
    assert [e[2] for e in recorded["events"]] == [e[2] for e in walk["events"]]


def test_trajectory_needs_recording() -> None:
    import gymnasium as gym

    env = gym.make("ThrusterBiped-v0")
    env.reset(seed=0)
    with pytest.raises(InvalidParameterError, match="record_trajectory=True"):
        env.unwrapped.trajectory()
    with pytest.raises(InvalidParameterError):
        gym.make("ThrusterBiped-v0", record_trajectory="yes")
    env = gym.make("ThrusterBiped-v0", record_trajectory=True)
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.zeros(1, np.float32))
    t = env.unwrapped.trajectory()
    assert len(t["time"]) > 3 and t["in_window"].all() and t["completed_steps"] == 0
    env.reset(seed=0)
    assert len(env.unwrapped.trajectory()["time"]) == 0
