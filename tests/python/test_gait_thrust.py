"""Thrust through the whole gait (``thrust_phases="gait"``): one env step per control interval in
single support too, the thrust reaching single support, the window mode's gait with the thrusters
off, the baselines, state save and restore inside single support, and the vector env."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import thruster_biped
from thruster_biped import DefaultLawPolicy, InvalidParameterError, NmpcPolicy, Residual, Shield

GAIT = {"thrust_phases": "gait", "thrusters": "pair"}


def _in_single_support(obs: np.ndarray) -> bool:
    return bool(obs[6] == 0.0)  # time left in the window: 0 exactly in single support


def test_one_step_per_control_interval_and_thrust_in_single_support() -> None:
    env = thruster_biped.ThrusterBipedEnv(**GAIT, residual=Residual())
    obs, _ = env.reset(seed=3)
    steps_in_ss, window_steps, ss_energy, times = 0, 0, 0.0, []
    while True:
        in_ss = _in_single_support(obs)
        action = np.array([0.0, 0.1 if in_ss else 0.0], np.float32)  # 2 N on thruster 1 in single support
        obs, reward, terminated, truncated, info = env.step(action)
        assert np.isfinite(reward)
        times.append(info["time"])
        if in_ss:
            steps_in_ss += 1
            ss_energy += info["thrust_energy"]
            assert info["thrust"][0] == 0.0 and info["thrust"][1] == pytest.approx(2.0)
        else:
            window_steps += 1
        if info["step_completed"] or terminated:
            break
    assert not terminated
    assert window_steps == 10 and steps_in_ss > 50
    # Every step but the impact's (cut at the touchdown) and the window's last lasts one 2 ms interval.
    dt = np.diff(times)
    assert np.median(dt) == pytest.approx(0.002) and dt.max() <= 0.002 + 1e-12
    assert ss_energy > 0.0


def test_thrusters_off_in_single_support_walk_the_window_gait() -> None:
    window = thruster_biped.ThrusterBipedEnv(reset_noise_scale=0.05)
    gait = thruster_biped.ThrusterBipedEnv(thrust_phases="gait", reset_noise_scale=0.05)
    obs_w, _ = window.reset(seed=11)
    obs_g, _ = gait.reset(seed=11)
    law = DefaultLawPolicy(window)
    for _ in range(3):  # gait steps
        for _ in range(10):
            a, _ = law.predict(obs_w)
            obs_w, _, _, _, info_w = window.step(a)
            obs_g, _, _, _, info_g = gait.step(a)
        while _in_single_support(obs_g):
            obs_g, _, _, _, info_g = gait.step(np.array([-1.0], np.float32))
        np.testing.assert_array_equal(obs_w[:15], obs_g[:15])  # entry 15: the last action differs
        assert info_w["gait_steps"] == info_g["gait_steps"]
        assert info_w["time"] == info_g["time"]


@pytest.mark.parametrize("mode", ["thrust", "full"])
def test_nmpc_without_its_guard_is_a_window_controller_in_gait_mode(mode: str) -> None:
    env = thruster_biped.ThrusterBipedEnv(**GAIT, action_mode=mode, max_gait_steps=2)
    policy = NmpcPolicy(env, single_support="off")
    obs, _ = env.reset(seed=1)
    while True:
        action, _ = policy.predict(obs)
        if _in_single_support(obs):
            np.testing.assert_array_equal(action[:2], [-1.0, -1.0])  # thrusters off
            assert policy.last_info["nmpc_status"] == "single support: thrusters off"
        obs, _, terminated, truncated, info = env.step(action)
        assert not terminated, info.get("termination_reason")
        if truncated:
            break


def _pushed_episodes(single_support: str, impulse: float, seeds: int = 8, design_push: float | None = None) -> tuple[int, float]:
    """Episodes (of ``seeds``) of the full NMPC that walk 6 gait steps under a push in every single
    support, and its mean single-support thrust [N]."""
    envs = thruster_biped.ThrusterBipedVectorEnv(num_envs=seeds, **GAIT, action_mode="full", max_gait_steps=6,
                                                 push_probability=1.0, push_impulse=impulse)
    policy = NmpcPolicy(envs, single_support=single_support, design_push=design_push)
    obs, _ = envs.reset(seed=100)
    active, walked, thrust = np.ones(seeds, bool), np.zeros(seeds, bool), []
    while active.any():
        actions, _ = policy.predict(obs)
        in_ss = active & ~(obs[:, 6] > 0)
        obs, _, terminated, truncated, info = envs.step(actions)
        thrust.extend(info["thrust"][in_ss].sum(axis=1).tolist())
        walked |= active & truncated & ~terminated
        active &= ~(terminated | truncated)
    return int(walked.sum()), float(np.mean(thrust))


def test_the_stance_guard_holds_the_foot_under_pushes_the_window_nmpc_slips_at() -> None:
    # 0.04 N s pushes: the window-only NMPC slips on (nearly) every seed; its guard thrusts in
    # single support and walks them.
    off, off_thrust = _pushed_episodes("off", 0.04)
    guard, guard_thrust = _pushed_episodes("guard", 0.04)
    assert off_thrust == 0.0
    assert off <= 2
    assert guard >= 7
    assert guard_thrust > 1.0
    # Designed for no push the guard keeps only the unpushed margins, after the push: at this
    # impulse that walks too, on a small fraction of the thrust (docs/notebook.md, the design
    # impulse's trade-off).
    calm, calm_thrust = _pushed_episodes("guard", 0.04, design_push=0.0)
    assert calm >= 7
    assert 0.0 < calm_thrust < 0.1 * guard_thrust


def test_the_stance_guard_reports_itself_and_bad_choices_raise() -> None:
    env = thruster_biped.ThrusterBipedEnv(**GAIT, action_mode="full", max_gait_steps=2)
    policy = NmpcPolicy(env)
    assert policy.single_support == "guard"
    obs, _ = env.reset(seed=1)
    statuses = set()
    for _ in range(300):
        action, _ = policy.predict(obs)
        statuses.add(policy.last_info["nmpc_status"].split(",")[0])
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    assert "single support: stance guard" in statuses
    with pytest.raises(InvalidParameterError):
        NmpcPolicy(env, single_support="always")
    for bad in [-0.1, math.nan, math.inf, "0.04", True]:
        with pytest.raises(InvalidParameterError, match="design_push"):
            NmpcPolicy(env, design_push=bad)
    with pytest.raises(InvalidParameterError, match="design_push"):
        NmpcPolicy(env, single_support="off", design_push=0.04)
    with pytest.raises(InvalidParameterError, match="design_push"):
        env.unwrapped.nmpc_action("window", "nominal", "guard", -1.0)
    with pytest.raises(InvalidParameterError, match="design_push"):
        env.unwrapped.nmpc_action("window", "nominal", "off", 0.04)
    with pytest.raises(InvalidParameterError, match="single_support"):
        env.unwrapped.nmpc_action("window", "nominal", "sometimes")
    for bad in [-0.1, 1.0, math.nan, "0.2", True]:
        with pytest.raises(InvalidParameterError, match="friction_backoff"):
            NmpcPolicy(env, friction_backoff=bad)
    with pytest.raises(InvalidParameterError, match="friction_backoff"):
        NmpcPolicy(env, single_support="off", friction_backoff=0.2)
    with pytest.raises(InvalidParameterError, match="friction_backoff"):
        env.unwrapped.nmpc_action("window", "nominal", "guard", None, 1.5)
    with pytest.raises(InvalidParameterError, match="friction_backoff"):
        env.unwrapped.nmpc_action("window", "nominal", "off", None, 0.2)


def _stance_thrust(friction_backoff: float | None, seeds: int = 4) -> tuple[int, float, float]:
    """Episodes (of ``seeds``) of the pair robot's full NMPC with its guard that walk 4 gait steps
    nominally, its mean single-support thrust [N] and its mean gait-step speed [m/s]."""
    envs = thruster_biped.ThrusterBipedVectorEnv(num_envs=seeds, **GAIT, action_mode="full", max_gait_steps=4)
    policy = NmpcPolicy(envs, friction_backoff=friction_backoff)
    obs, _ = envs.reset(seed=200)
    active, walked, thrust, speeds = np.ones(seeds, bool), np.zeros(seeds, bool), [], []
    while active.any():
        actions, _ = policy.predict(obs)
        in_ss = active & ~(obs[:, 6] > 0)
        obs, _, terminated, truncated, info = envs.step(actions)
        thrust.extend(info["thrust"][in_ss].sum(axis=1).tolist())
        speeds.extend(info["gait_step_speed"][active & info["step_completed"]].tolist())
        walked |= active & truncated & ~terminated
        active &= ~(terminated | truncated)
    return int(walked.sum()), float(np.mean(thrust)), float(np.mean(speeds))


def test_the_guards_friction_backoff_presses_the_foot_harder() -> None:
    # Margins on the cone 0.8 mu need a larger normal force: the guard thrusts more in single
    # support, and the pair's forward-tilted thrust speeds the gait up (docs/notebook.md: the
    # friction-robust guard is the weaker baseline for it).
    plain_walked, plain_thrust, plain_speed = _stance_thrust(None)
    backed_walked, backed_thrust, backed_speed = _stance_thrust(0.2)
    assert plain_walked == backed_walked == 4
    assert backed_thrust > 1.3 * plain_thrust
    assert backed_speed > 1.05 * plain_speed


def test_state_restored_inside_single_support_continues_exactly() -> None:
    env = thruster_biped.ThrusterBipedEnv(**GAIT, push_probability=1.0, push_impulse=0.02, residual=Residual())
    obs, _ = env.reset(seed=5)
    for _ in range(60):
        obs, *_ = env.step(np.array([0.05, 0.1], np.float32))
    assert _in_single_support(obs)
    saved = env.get_state()
    copy = thruster_biped.ThrusterBipedEnv(**GAIT, push_probability=1.0, push_impulse=0.02, residual=Residual())
    copy.set_state(saved)
    rng = np.random.default_rng(0)
    for _ in range(400):
        a = rng.uniform(-0.2, 0.3, 2).astype(np.float32)
        out_a, out_b = env.step(a), copy.step(a)
        np.testing.assert_array_equal(out_a[0], out_b[0])
        assert out_a[1:4] == out_b[1:4]
        if out_a[2] or out_a[3]:
            break
    with pytest.raises(InvalidParameterError):
        thruster_biped.ThrusterBipedEnv().set_state(saved)  # a window env has no single support to resume


def test_vector_env_in_gait_mode_matches_single_envs() -> None:
    envs = gym.make_vec(thruster_biped.ENV_ID, num_envs=3, **GAIT, max_gait_steps=1)
    singles = [thruster_biped.ThrusterBipedEnv(**GAIT, max_gait_steps=1) for _ in range(3)]
    obs, _ = envs.reset(seed=20)
    single_obs = [e.reset(seed=20 + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_array_equal(obs, np.stack(single_obs))
    rng = np.random.default_rng(1)
    running = [True] * 3
    for _ in range(400):
        a = rng.uniform(-1.0, -0.6, (3, 2)).astype(np.float32)
        obs, rewards, terminated, truncated, _ = envs.step(a)
        for i, env in enumerate(singles):
            if not running[i]:
                continue  # the vector env autoresets it; the single env's episode is over
            o, r, te, tr, _ = env.step(a[i])
            assert r == rewards[i] and (te, tr) == (terminated[i], truncated[i])
            np.testing.assert_array_equal(o, obs[i])
            running[i] = not (te or tr)
        if not any(running):
            break
    assert not any(running)


@pytest.mark.parametrize("value", ["always", "", 1, None])
def test_bad_thrust_phases_are_refused(value: object) -> None:
    with pytest.raises(InvalidParameterError):
        thruster_biped.ThrusterBipedEnv(thrust_phases=value)


def test_zero_residual_around_the_guard_is_the_default_law_and_the_guard() -> None:
    """With ``residual=Residual(single_support="guard")`` a zero residual action is the default law in the
    window and the NMPC baseline's stance guard in single support: the absolute thrust env driven by
    DefaultLawPolicy in the window and the guarded NMPC in single support, under pushes (to the
    float32 rounding of the NMPC's actions)."""
    kwargs = dict(GAIT, push_probability=1.0, push_impulse=0.05, reset_noise_scale=0.05, max_gait_steps=3)
    residual = thruster_biped.ThrusterBipedEnv(**kwargs, residual=Residual(single_support="guard"))
    absolute = thruster_biped.ThrusterBipedEnv(**kwargs)
    law, guard = DefaultLawPolicy(absolute), NmpcPolicy(absolute)
    for seed in (0, 5):
        obs_r, _ = residual.reset(seed=seed)
        obs_a, _ = absolute.reset(seed=seed)
        guarded = 0
        while True:
            in_ss = _in_single_support(obs_a)
            action = (guard if in_ss else law).predict(obs_a)[0]
            obs_r, rew_r, term_r, trunc_r, info_r = residual.step(np.zeros(residual.action_space.shape))
            obs_a, rew_a, term_a, trunc_a, info_a = absolute.step(action)
            guarded += bool(in_ss and info_a["thrust"].any())
            assert np.allclose(info_r["thrust"], info_a["thrust"], rtol=0, atol=1e-4)  # 60 N x float32 rounding
            s_r, s_a = residual.state(), absolute.state()
            assert np.allclose(s_r["qe"], s_a["qe"], rtol=0, atol=1e-6) and np.allclose(s_r["qde"], s_a["qde"], rtol=0, atol=1e-5)
            assert rew_r == pytest.approx(rew_a, abs=1e-6) and (term_r, trunc_r) == (term_a, trunc_a)
            if term_r or trunc_r:
                break
        assert guarded > 0, "the guard must thrust in single support for this test"
    # Off by default; a bad name is refused.
    assert thruster_biped.ThrusterBipedEnv(**GAIT, residual=Residual()).config["residual"]["single_support"] == "off"
    with pytest.raises(InvalidParameterError, match="single_support"):
        thruster_biped.ThrusterBipedEnv(**GAIT, residual=dict(single_support="always"))


def test_parts_without_effect_are_accepted_and_change_nothing() -> None:
    """Every shape of the option is valid: a single-support reference with ``thrust_phases="window"``
    (no env step falls in single support) and a shield around the default law and the thrusters off
    (references without margins) walk bit for bit as without them, never shielded."""
    kwargs = dict(thrusters="pair", action_mode="full", push_probability=1.0, push_impulse=0.05, max_gait_steps=3)
    for base, extra in [(dict(kwargs), Residual(single_support="guard", thrust_scale=5.0)),
                        (dict(kwargs, thrust_phases="gait"), Residual(shield=Shield(), thrust_scale=5.0))]:
        plain = thruster_biped.ThrusterBipedEnv(**base, residual=Residual(thrust_scale=5.0))
        other = thruster_biped.ThrusterBipedEnv(**base, residual=extra)
        plain.reset(seed=4)
        other.reset(seed=4)
        rng = np.random.default_rng(4)
        for _ in range(300):
            action = rng.uniform(-1, 1, 4).astype(np.float32)
            a, b = plain.step(action), other.step(action)
            np.testing.assert_array_equal(a[0], b[0])
            assert a[1] == b[1] and not b[4]["shielded"]
            if a[2] or a[3]:
                break


def test_the_residual_shield_gives_the_guard_back_where_a_correction_breaks_its_margins() -> None:
    """``Residual(shield=Shield())``: a zero action is never shielded and walks as the unshielded env;
    corrections that take the guard's thrust away under pushes are overridden in single support
    (``info["shielded"]``), never in the window, and an overridden step applies the guard's thrust
    (that of a zero action from the same state)."""
    kwargs = dict(GAIT, push_probability=1.0, push_impulse=0.08, reset_noise_scale=0.05, max_gait_steps=3)
    around_the_guard = Residual(single_support="guard", thrust_scale=5.0)
    shielded = thruster_biped.ThrusterBipedEnv(**kwargs, residual=dict(around_the_guard.as_dict(), shield=Shield()))
    plain = thruster_biped.ThrusterBipedEnv(**kwargs, residual=around_the_guard)
    zero = np.zeros(shielded.action_space.shape, np.float32)
    for env in (shielded, plain):
        env.reset(seed=1)
    while True:
        _, _, term, trunc, info = shielded.step(zero)
        _, _, term_p, trunc_p, info_p = plain.step(zero)
        assert not info["shielded"] and not info_p["shielded"]
        assert np.array_equal(info["thrust"], info_p["thrust"]) and (term, trunc) == (term_p, trunc_p)
        if term or trunc:
            break
    cut = -np.ones(shielded.action_space.shape, np.float32)
    obs, _ = shielded.reset(seed=2)
    overridden = 0
    for _ in range(400):
        in_ss = _in_single_support(obs)
        saved = shielded.get_state()
        _, _, _, _, info_zero = shielded.step(zero)
        shielded.set_state(saved)
        obs, _, term, trunc, info = shielded.step(cut)
        assert in_ss or not info["shielded"]
        if info["shielded"]:
            overridden += 1
            np.testing.assert_allclose(info["thrust"], info_zero["thrust"], rtol=0, atol=1e-9)
        if term or trunc:
            obs, _ = shielded.reset()
    assert overridden > 0
    with pytest.raises(InvalidParameterError, match="shield"):
        thruster_biped.ThrusterBipedEnv(**GAIT, residual=dict(shield=True))


def test_zero_residual_around_the_nmpc_is_the_guarded_nmpc() -> None:
    """With ``Residual(window="nmpc", single_support="guard")`` a zero residual
    action is the NMPC baseline in both phases: the absolute full-mode env driven by the guarded
    NmpcPolicy, under pushes (to the float32 rounding of the NMPC's actions, which the residual env
    does not round). With the shield a zero action is never overridden; at low friction the shield
    overrides corrections in the window too, and an overridden window step applies the NMPC's
    inputs (the state a zero action reaches from the same state)."""
    kwargs = dict(GAIT, action_mode="full", push_probability=1.0, push_impulse=0.04, reset_noise_scale=0.05, max_gait_steps=2)
    around_the_nmpc = Residual(window="nmpc", single_support="guard", shield=Shield(), thrust_scale=5.0)
    residual = thruster_biped.ThrusterBipedEnv(**kwargs, residual=around_the_nmpc)
    absolute = thruster_biped.ThrusterBipedEnv(**kwargs)
    nmpc = NmpcPolicy(absolute)
    zero = np.zeros(residual.action_space.shape, np.float32)
    obs_a, _ = absolute.reset(seed=3)
    residual.reset(seed=3)
    windows = 0
    while True:
        windows += not _in_single_support(obs_a)
        obs_a, rew_a, term_a, trunc_a, info_a = absolute.step(nmpc.predict(obs_a)[0])
        _, rew_r, term_r, trunc_r, info_r = residual.step(zero)
        assert not info_r["shielded"]
        assert np.allclose(info_r["thrust"], info_a["thrust"], rtol=0, atol=1e-4)
        assert np.allclose(residual.state()["qe"], absolute.state()["qe"], rtol=0, atol=1e-6)
        assert (term_r, trunc_r) == (term_a, trunc_a)
        if term_r or trunc_r:
            break
    assert trunc_r and windows > 10
    low = thruster_biped.ThrusterBipedEnv(**{**kwargs, "friction": 0.22}, residual=around_the_nmpc)
    assert _window_overrides_reach_a_zero_actions_state(low, seed=6, steps=600) > 0
    assert thruster_biped.ThrusterBipedEnv(**GAIT, residual=Residual()).config["residual"]["window"] == "default"
    with pytest.raises(InvalidParameterError, match="window"):
        Residual(window="mpc")
    thruster_biped.ThrusterBipedEnv(**GAIT, residual=Residual(window="nmpc", shield=Shield()))  # a shield of its own


def _window_overrides_reach_a_zero_actions_state(env: thruster_biped.ThrusterBipedEnv, seed: int, steps: int) -> int:
    """Steps corrections that press one thruster and ease the other, each from a snapshot: every
    window step the shield overrides must reach the state a zero action reaches from the same
    snapshot. Returns how many it overrode."""
    zero = np.zeros(4, np.float32)
    push = np.array([-1.0, 1.0, 1.0, -1.0], np.float32)
    obs, _ = env.reset(seed=seed)
    overridden = 0
    for _ in range(steps):
        in_window = not _in_single_support(obs)
        saved = env.get_state()
        env.set_state(saved)  # a restored env's NMPC plans afresh: so do both branches
        env.step(zero)
        zero_qe = env.state()["qe"]
        env.set_state(saved)
        obs, _, term, trunc, info = env.step(push)
        if in_window and info["shielded"]:
            overridden += 1
            np.testing.assert_array_equal(env.state()["qe"], zero_qe)
        if term or trunc:
            obs, _ = env.reset()
    return overridden


def test_the_backed_off_shield_checks_the_window_and_keeps_a_zero_action() -> None:
    """``Shield(friction_backoff=0.2, check_default_law=True)``: a zero action is never overridden (it
    walks as the unshielded env, bit for bit); a correction the shield overrides in the window
    reaches the state of a zero action (the default law's thrust, the built-in torques); the
    option's checks."""
    kwargs = dict(GAIT, action_mode="full", randomize_friction=0.2)
    around_the_guard = dict(single_support="guard", thrust_scale=5.0)
    shielded = thruster_biped.ThrusterBipedEnv(
        **kwargs, residual=Residual(**around_the_guard, shield=Shield(friction_backoff=0.2, check_default_law=True)))
    plain = thruster_biped.ThrusterBipedEnv(**kwargs, residual=Residual(**around_the_guard, shield=Shield()))
    zero = np.zeros(4, np.float32)
    shielded.reset(seed=3)
    plain.reset(seed=3)
    for _ in range(300):
        a, b = shielded.step(zero), plain.step(zero)
        assert not a[4]["shielded"]
        np.testing.assert_array_equal(a[0], b[0])
        if a[2] or a[3]:
            break
    assert _window_overrides_reach_a_zero_actions_state(shielded, seed=3, steps=300) > 0
    for bad in (1.0, -0.1, math.nan):
        with pytest.raises(InvalidParameterError, match="friction_backoff"):
            Shield(friction_backoff=bad)
        with pytest.raises(InvalidParameterError, match="friction_backoff"):
            thruster_biped.ThrusterBipedEnv(**kwargs, residual=dict(shield=dict(friction_backoff=bad)))
