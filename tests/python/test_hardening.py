"""Issue 16, hardening: inputs that used to abort the process, leak pyo3's PanicException, return
NaN or raise undocumented exception classes now raise the documented ones. Whatever could crash
runs in a subprocess, so a regression fails the test instead of killing pytest."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time

import gymnasium as gym
import numpy as np
import pytest

import thruster_biped
from thruster_biped import ExportedPolicy, InternalError, InvalidParameterError, _core, model

#: Prints the class of what `expr` raises (or "ok"), so the parent can assert it.
_PRELUDE = textwrap.dedent(
    """
    import numpy as np, gymnasium as gym, thruster_biped
    from thruster_biped import _core, model, ExportedPolicy

    def outcome(label, f):
        try:
            f()
            print(label, "ok", flush=True)
        except BaseException as e:  # PanicException is a BaseException
            print(label, type(e).__name__, flush=True)
    """
)


def run_isolated(body: str, memory_limit: int | None = None, timeout: float = 120) -> dict[str, str]:
    """Runs `body` after `_PRELUDE` in a fresh interpreter; asserts it exits normally (no abort, no
    signal) and returns the outcome printed for each label."""
    limit = ""
    if memory_limit is not None:
        limit = f"import resource; resource.setrlimit(resource.RLIMIT_AS, ({memory_limit}, {memory_limit}))\n"
    code = limit + _PRELUDE + textwrap.dedent(body)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"exit status {proc.returncode}\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr[-3000:]}"
    return dict(line.split(" ", 1) for line in proc.stdout.splitlines() if " " in line)


def test_oversized_vector_envs_raise_instead_of_aborting() -> None:
    out = run_isolated(
        """
        outcome("make_vec_1e12", lambda: gym.make_vec("ThrusterBiped-v0", num_envs=10**12))
        outcome("core_2_62", lambda: _core.VecSimulator(2**62))
        outcome("core_2_64", lambda: _core.VecSimulator(2**64))
        outcome("core_negative", lambda: _core.VecSimulator(-1))
        outcome("above_limit", lambda: thruster_biped.ThrusterBipedVectorEnv(num_envs=_core.MAX_NUM_ENVS + 1))
        """
    )
    assert out == dict.fromkeys(["make_vec_1e12", "core_2_62", "core_2_64", "core_negative", "above_limit"], "InvalidParameterError")
    assert _core.MAX_NUM_ENVS == 65536


def test_degenerate_policies_raise_instead_of_panicking(tmp_path) -> None:
    path = tmp_path / "empty_layer.npz"
    np.savez(path, output=np.array("clip"), low=np.zeros(0), high=np.zeros(0), activations=np.array(["tanh"]),
             obs_epsilon=1e-8, obs_clip=10.0, weight_0=np.zeros((0, 3)), bias_0=np.zeros(0))
    out = run_isolated(
        f"""
        outcome("empty_layer", lambda: ExportedPolicy([(np.zeros((0, 3)), np.zeros(0), "tanh")], "clip", [], []))
        outcome("empty_input", lambda: ExportedPolicy([(np.zeros((1, 0)), np.zeros(1), "tanh")], "clip", [-1], [1]))
        outcome("load_empty_layer", lambda: ExportedPolicy.load({str(path)!r}))
        """
    )
    assert out == dict.fromkeys(["empty_layer", "empty_input", "load_empty_layer"], "InvalidParameterError")


def test_simulate_walk_is_capped_under_a_memory_limit() -> None:
    out = run_isolated(
        """
        outcome("recorded_100000", lambda: model.simulate_walk(100000))
        outcome("unrecorded_beyond_limit", lambda: model.simulate_walk(_core.MAX_WALK_STEPS + 1, record=False))
        outcome("recorded_small", lambda: model.simulate_walk(3))
        """,
        memory_limit=3 * 2**30,
    )
    assert out == {"recorded_100000": "InvalidParameterError", "unrecorded_beyond_limit": "InvalidParameterError",
                   "recorded_small": "ok"}


def test_simulate_walk_stops_on_ctrl_c() -> None:
    # Python's Ctrl-C handler, even when the test runner was started with SIGINT ignored (as a
    # background job of a non-interactive shell is, and its children inherit).
    restore = "import signal\nsignal.signal(signal.SIGINT, signal.default_int_handler)\n"
    code = _PRELUDE + restore + "print('started', flush=True)\noutcome('walk', lambda: model.simulate_walk(1_000_000, record=False))\n"
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "started"
    time.sleep(1.0)
    sent = time.monotonic()
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 0, stderr[-3000:]
    assert stdout.split() == ["walk", "KeyboardInterrupt"]
    assert time.monotonic() - sent < 10  # a million gait steps take about two minutes


def test_simulate_walk_without_recording_and_bad_counts() -> None:
    recorded = model.simulate_walk(4, seed=3, noise=0.01)
    bare = model.simulate_walk(4, seed=3, noise=0.01, record=False)
    assert set(bare) == {"completed_steps", "termination_reason", "final_time", "final_qe", "final_qde"}
    assert bare["completed_steps"] == recorded["completed_steps"] == 4
    np.testing.assert_array_equal(bare["final_qe"], recorded["final_qe"])
    assert bare["final_time"] == recorded["final_time"]
    for kwargs in [dict(steps=-1), dict(steps=2**70), dict(steps=True), dict(steps=1, seed=-1), dict(steps=1, seed=2**64),
                   dict(steps=_core.MAX_RECORDED_WALK_STEPS + 1)]:
        with pytest.raises(InvalidParameterError):
            model.simulate_walk(**kwargs)


def test_panic_in_the_binding_becomes_internal_error() -> None:
    out = run_isolated('outcome("binding", lambda: _core._panic_for_tests(in_binding=True))')
    assert out == {"binding": "InternalError"}
    with pytest.raises(InternalError, match="deliberate panic in the binding"):
        _core._panic_for_tests(in_binding=True)


def test_policies_refuse_overflow_instead_of_returning_nan() -> None:
    with pytest.raises(InvalidParameterError, match="single precision"):
        ExportedPolicy([(np.full((1, 3), 1e300), np.zeros(1), "tanh")], "clip", [-1.0], [1.0])
    policy = ExportedPolicy([(np.ones((1, 3)), np.zeros(1), "identity")], "clip", [-1.0], [1.0])
    with pytest.raises(InvalidParameterError, match="single precision"):
        policy.predict(np.array([1e39, 0.0, 0.0]))
    with pytest.raises(InvalidParameterError, match="single precision"):
        policy.predict(np.full((70, 3), 1e39))  # the batch path
    loud = ExportedPolicy([(np.array([[3e38, 3e38, 0.0]]), np.zeros(1), "identity")], "tanh", [-1.0], [1.0])
    with pytest.raises(InvalidParameterError, match="overflowed"):
        loud.predict(np.array([10.0, -10.0, 0.0], np.float32))
    action, _ = policy.predict(np.array([0.25, 0.25, 0.0], np.float32))
    assert action.tolist() == [0.5]


@pytest.mark.parametrize("theta", [np.nan, np.inf, -np.inf, -0.01, 1.01])
def test_gait_phase_outside_zero_one_is_refused(theta: float) -> None:
    with pytest.raises(InvalidParameterError, match="theta"):
        model.gait(np.array([0.5, theta]))


def test_model_functions_refuse_inputs_that_overflow() -> None:
    qe = np.array([0.1, 2.9, 0.2, 0.0, 0.8])
    huge = np.full(5, 1e155)
    calls = [
        lambda: model.bias_forces(qe, huge),
        lambda: model.pinned_model(qe[:3], huge[:3]),
        lambda: model.ground_forces(qe, huge, np.zeros(5)),
        lambda: model.ground_forces(qe, np.zeros(5), np.full(5, 1e300)),
        lambda: model.impact_map(qe, huge),
        lambda: model.mass_matrix(np.full(5, 1e300)),
    ]
    for call in calls:
        with pytest.raises(InvalidParameterError, match="magnitude"):
            call()
    assert np.all(np.isfinite(model.bias_forces(qe, np.full(5, _core.MODEL_INPUT_BOUND))))
    g = model.gait(np.array([0.0, 0.5, 1.0]))  # the phase's limits are accepted
    assert np.all(np.isfinite(g["h"])) and np.all(np.isfinite(g["nominal_q1_dot"]))


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"max_thrust": 1e20}, "max_thrust"),
        ({"max_thrust": -1}, "max_thrust"),
        ({"max_thrust": float("nan")}, "max_thrust"),
        ({"friction_weight": 1e308}, "friction_weight"),
        ({"invariance_weight": 1e7}, "invariance_weight"),
        ({"thrust_weight": 1e300}, "thrust_weight"),
        ({"step_bonus": 1e300}, "step_bonus"),
    ],
)
def test_keywords_that_make_rewards_or_infos_non_finite_are_refused(kwargs: dict, name: str) -> None:
    with pytest.raises(InvalidParameterError) as err:
        thruster_biped.ThrusterBipedEnv(**kwargs)
    assert f"`{name}`" in str(err.value)
    assert "thrusters" not in str(err.value)


def _assert_finite_step(obs: np.ndarray, reward: float, info: dict) -> None:
    assert np.all(np.isfinite(obs)) and np.isfinite(reward)
    for key, value in info.items():
        if key != "termination_reason":
            assert np.all(np.isfinite(np.asarray(value, dtype=np.float64))), (key, value)


def test_keywords_at_their_bounds_give_finite_rewards_and_infos() -> None:
    with pytest.raises(InvalidParameterError, match="max_thrust"):
        thruster_biped.ThrusterBipedEnv(max_thrust=1e3 * (1 + 1e-12))
    env = thruster_biped.ThrusterBipedEnv(max_thrust=1e3, friction_weight=1e6, invariance_weight=1e6, thrust_weight=1e6,
                                          step_bonus=1e6, action_mode="full")
    rng = np.random.default_rng(5)
    for episode in range(5):
        env.reset(seed=episode)
        done = False
        while not done:
            obs, reward, terminated, truncated, info = env.step(rng.uniform(-1.5, 1.5, 3))
            _assert_finite_step(obs, reward, info)
            done = terminated or truncated


def test_friction_margin_and_normal_force_are_bounded_by_the_weight() -> None:
    """Full mode: a torque action can move the ground forces out of the friction cone at the start
    of an interval (nothing to locate), which used to report margins far below -W."""
    env = thruster_biped.ThrusterBipedEnv(action_mode="full")
    weight = env._spec["total_mass"] * env._spec["gravity"]
    rng = np.random.default_rng(0)
    at_bound = 0
    for episode in range(40):
        env.reset(seed=episode)
        done = False
        while not done:
            _, _, terminated, truncated, info = env.step(rng.uniform(-1.5, 1.5, 3))
            assert info["min_friction_margin"] >= -weight and info["min_stance_normal"] >= -weight, info
            at_bound += info["min_friction_margin"] == -weight
            done = terminated or truncated
    assert at_bound > 0  # the case occurred


@pytest.mark.parametrize(
    "action",
    [
        [10**400],
        np.array([0.5 + 1j]),
        np.array(["2020-01-01"], dtype="datetime64[D]"),
        np.array([1], dtype="timedelta64[s]"),
        np.ma.array([0.5], mask=[True]),
        np.array([b"0.5"]),
    ],
)
def test_non_real_actions_are_refused(env: thruster_biped.ThrusterBipedEnv, action: object) -> None:
    env.reset(seed=0)
    with pytest.raises(InvalidParameterError):
        env.step(action)


def test_masked_entries_are_refused_and_unmasked_arrays_accepted(env: thruster_biped.ThrusterBipedEnv) -> None:
    env.reset(seed=0)
    with pytest.raises(InvalidParameterError, match="masked"):
        env.step(np.ma.array([0.5], mask=[True]))
    env.step(np.ma.array([0.5], mask=[False]))
    env.step([1])
    env.step(np.array([0], np.int8))


def test_vector_env_refuses_non_real_actions() -> None:
    envs = thruster_biped.ThrusterBipedVectorEnv(num_envs=2)
    envs.reset(seed=0)
    for actions in [np.full((2, 1), 0.5 + 1j), np.ma.array(np.zeros((2, 1)), mask=[[True], [False]]), [[10**400], [0]]]:
        with pytest.raises(InvalidParameterError):
            envs.step(actions)


def test_reset_options_and_seeds_raise_clear_errors(env: thruster_biped.ThrusterBipedEnv) -> None:
    with pytest.raises(InvalidParameterError, match="must be None or a dict") as err:
        env.reset(options="garbage")
    assert "'g'" not in str(err.value)
    with pytest.raises(InvalidParameterError, match="'mode'"):
        env.reset(options={"mode": 1})
    env.reset(options={})
    for seed in [-1, 2**64, 1.5, True, "1"]:
        with pytest.raises(InvalidParameterError, match="seed"):
            env.reset(seed=seed)
    envs = gym.make_vec(thruster_biped.ENV_ID, num_envs=2)
    with pytest.raises(InvalidParameterError, match="must be None or a dict"):
        envs.reset(options="garbage")
    with pytest.raises(InvalidParameterError, match="seed"):
        envs.reset(seed=-1)


def test_exported_policy_load_raises_documented_errors(tmp_path) -> None:
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(InvalidParameterError, match="garbage.npz"):
        ExportedPolicy.load(garbage)
    text = tmp_path / "text.npz"
    text.write_text("hello")
    with pytest.raises(InvalidParameterError, match="ExportedPolicy.save"):
        ExportedPolicy.load(text)
    incomplete = tmp_path / "incomplete.npz"
    np.savez(incomplete, output=np.array("clip"))
    with pytest.raises(InvalidParameterError, match="activations"):
        ExportedPolicy.load(incomplete)
    with pytest.raises(FileNotFoundError):
        ExportedPolicy.load(tmp_path / "missing.npz")
