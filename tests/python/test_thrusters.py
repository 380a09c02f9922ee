"""Thruster sets (``thrusters="paper" | "pair" | "trio" | [dicts]``): action and observation sizes, the
config read-back, refused lists, the NMPC, rendering one plume per thruster and the env checker."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import thruster_biped
from thruster_biped import InvalidParameterError, NmpcPolicy, ZeroThrustPolicy
from thruster_biped.render import draw_frame

#: The paper's thruster and a small bidirectional one along the torso's forward normal, off its axis.
CUSTOM = [
    {"mount_axial": 0.3, "direction": math.pi, "max_thrust": 60.0},
    {"mount_axial": 0.2, "mount_normal": 0.05, "direction": math.pi / 2, "max_thrust": 10.0, "bidirectional": True},
]
#: Base observation entries before the last action (docs: ``15 + act_dim``).
OBS_BASE = 15
_PLUME = np.array([230, 120, 20])


def _plume_pixels(frame: np.ndarray) -> np.ndarray:
    """Mask of the thrust plume's colour."""
    return np.abs(frame.astype(int) - _PLUME).sum(axis=-1) == 0


@pytest.mark.parametrize("thrusters, count", [("paper", 1), ("pair", 2), ("trio", 3), (CUSTOM, 2)])
@pytest.mark.parametrize("mode, extra", [("thrust", 0), ("full", 2)])
def test_action_and_observation_sizes_follow_the_thrusters(thrusters, count, mode, extra) -> None:
    env = gym.make(thruster_biped.ENV_ID, thrusters=thrusters, action_mode=mode)
    act = count + extra
    assert env.action_space.shape == (act,)
    assert env.observation_space.shape == (OBS_BASE + act,)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (OBS_BASE + act,)
    obs, _, _, _, info = env.step(env.action_space.sample())
    assert obs.shape == (OBS_BASE + act,) and np.shape(info["thrust"]) == (count,)
    assert env.unwrapped.obs_names[-act:] == [f"last_action_{i}" for i in range(act)]
    env.close()


@pytest.mark.parametrize("mode, act", [("thrust", 2), ("full", 4)])
def test_the_vector_env_follows_the_pair(mode, act) -> None:
    envs = gym.make_vec(thruster_biped.ENV_ID, num_envs=4, thrusters="pair", action_mode=mode)
    assert envs.single_action_space.shape == (act,) and envs.action_space.shape == (4, act)
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (4, OBS_BASE + act)
    obs, _, _, _, info = envs.step(envs.action_space.sample())
    assert obs.shape == (4, OBS_BASE + act) and info["thrust"].shape == (4, 2)
    envs.close()


def test_the_thrusters_read_back_from_the_config() -> None:
    assert gym.make(thruster_biped.ENV_ID).unwrapped.config["thrusters"] == "paper"
    assert gym.make(thruster_biped.ENV_ID, thrusters="pair").unwrapped.config["thrusters"] == "pair"
    listed = gym.make(thruster_biped.ENV_ID, thrusters=CUSTOM).unwrapped.config["thrusters"]
    assert len(listed) == 2
    for given, read in zip(CUSTOM, listed):
        assert set(read) == {"mount_axial", "mount_normal", "direction", "max_thrust", "bidirectional", "disk_area",
                             "figure_of_merit"}
        for key, value in given.items():
            assert read[key] == value
    assert listed[0]["bidirectional"] is False and listed[0]["mount_normal"] == 0.0  # defaults filled in
    # The read-back list makes the same env.
    again = gym.make(thruster_biped.ENV_ID, thrusters=listed).unwrapped
    assert again.config["thrusters"] == listed and again.action_space.shape == (2,)


@pytest.mark.parametrize(
    "keywords",
    [
        {"thrusters": [{"mount_axial": 0.3, "colour": 1.0}]},  # unknown key
        {"thrusters": [{"max_thrust": -1.0}]},
        {"thrusters": []},
        {"thrusters": [{}] * 9},
        {"thrusters": [0.3, math.pi]},  # not a list of dicts
        {"thrusters": "quartet"},  # not a preset
        {"thrusters": [{"bidirectional": "yes"}]},
    ],
)
def test_bad_thruster_lists_are_refused(keywords) -> None:
    with pytest.raises(InvalidParameterError):
        gym.make(thruster_biped.ENV_ID, **keywords)


@pytest.mark.parametrize("mode", ["thrust", "full"])
@pytest.mark.parametrize("thrusters", ["pair", "trio"])
def test_the_nmpc_walks_with_several_thrusters(mode, thrusters) -> None:
    env = gym.make(thruster_biped.ENV_ID, thrusters=thrusters, action_mode=mode)
    policy = NmpcPolicy(env)
    obs, _ = env.reset(seed=0)
    steps = 0
    thrust_peak = np.zeros({"pair": 2, "trio": 3}[thrusters])
    while steps < 3:  # gait steps
        action, _ = policy.predict(obs)
        assert action.shape == env.action_space.shape and np.all(np.abs(action) <= 1.0)
        assert not policy.last_info["nmpc_fallback"], policy.last_info
        obs, _, terminated, truncated, info = env.step(action)
        assert not terminated and not truncated, info.get("termination_reason")
        thrust_peak = np.maximum(thrust_peak, info["thrust"])
        steps += int(info["step_completed"])
    assert np.all(thrust_peak > 1.0), thrust_peak  # both thrusters used
    assert np.all(thrust_peak <= 60.0 + 1e-9)
    env.close()


def test_the_nmpc_without_its_guard_gives_zero_thrust_in_single_support_in_gait_mode() -> None:
    env = gym.make(thruster_biped.ENV_ID, thrusters="pair", thrust_phases="gait")
    policy = NmpcPolicy(env, single_support="off")
    obs, _ = env.reset(seed=0)
    seen_single_support = False
    for _ in range(40):
        in_window = env.unwrapped.state()["phase"].startswith("window")
        action, _ = policy.predict(obs)
        if not in_window:
            seen_single_support = True
            np.testing.assert_array_equal(action, [-1.0, -1.0])  # one-way thrusters off
        obs, _, terminated, _, info = env.step(action)
        assert not terminated, info.get("termination_reason")
    assert seen_single_support
    env.close()


def test_zero_thrust_policy_turns_every_thruster_off() -> None:
    env = gym.make(thruster_biped.ENV_ID, thrusters=CUSTOM, action_mode="full")
    obs, _ = env.reset(seed=0)
    action, _ = ZeroThrustPolicy(env).predict(obs)
    np.testing.assert_array_equal(action, [-1.0, 0.0, 0.0, 0.0])  # the bidirectional one at 0 N
    _, _, _, _, info = env.step(action)
    np.testing.assert_array_equal(info["thrust"], [0.0, 0.0])


def test_every_thruster_is_drawn_at_its_mount_with_its_own_thrust() -> None:
    env = gym.make(thruster_biped.ENV_ID, thrusters="pair", render_mode="rgb_array").unwrapped
    frames = {}
    for action in [(1.0, -1.0), (-1.0, 1.0), (1.0, 1.0), (1.0, 0.0), (0.0, 1.0)]:
        env.reset(seed=0)
        env.step(np.array(action, np.float32))
        frames[action] = env.render()
    assert not np.array_equal(frames[(1.0, 0.0)], frames[(0.0, 1.0)])
    # The same state drawn with each thruster alone and with both: two plumes, each its own.
    state, spec = env.state(), env._spec
    alone = [_plume_pixels(draw_frame(state, spec, {"thrust": t})) for t in ([60.0, 0.0], [0.0, 60.0])]
    both = _plume_pixels(draw_frame(state, spec, {"thrust": [60.0, 60.0]}))
    assert alone[0].any() and alone[1].any()
    assert (alone[0] & ~alone[1]).sum() > 50 and (alone[1] & ~alone[0]).sum() > 50  # different directions
    assert np.array_equal(both, alone[0] | alone[1])
    for action in [(1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)]:
        assert _plume_pixels(frames[action]).any()
    env.close()


def test_a_plume_starts_at_the_mount_off_the_torso_axis() -> None:
    def plume_start(mount_normal: float) -> np.ndarray:
        thruster = {"mount_axial": 0.3, "mount_normal": mount_normal, "direction": math.pi / 2, "bidirectional": True}
        env = gym.make(thruster_biped.ENV_ID, thrusters=[thruster], render_mode="rgb_array").unwrapped
        env.reset(seed=0)
        mask = _plume_pixels(draw_frame(env.state(), env._spec, {"thrust": [40.0]}))
        ys, xs = np.nonzero(mask)
        return np.array([xs.max(), ys.mean()])  # the plume points backwards: its front end is the mount

    # A mount 10 cm along the forward normal moves the plume forwards by about 10 cm in pixels.
    shift = plume_start(0.1)[0] - plume_start(0.0)[0]
    pixels_per_metre = 480 / 1.8
    assert 0.05 * pixels_per_metre < shift < 0.15 * pixels_per_metre


def test_check_env_passes_with_the_pair_in_gait_mode() -> None:
    check_env(gym.make(thruster_biped.ENV_ID, thrusters="pair", thrust_phases="gait").unwrapped, skip_render_check=True)
    check_env(gym.make(thruster_biped.ENV_ID, thrusters=CUSTOM, thrust_phases="gait", action_mode="full").unwrapped,
              skip_render_check=True)


def test_simulate_walk_takes_the_thrusters() -> None:
    from thruster_biped import model

    for thrusters in ("pair", "trio", CUSTOM):
        walk = model.simulate_walk(3, thrusters=thrusters, record=False)
        assert walk["completed_steps"] == 3, (thrusters, walk["termination_reason"])
    paper = model.simulate_walk(2, thrust_law=10.0)
    pair = model.simulate_walk(2, thrust_law=10.0, thrusters="pair")
    assert not np.array_equal(paper["qde"], pair["qde"][: len(paper["qde"])])
    with pytest.raises(InvalidParameterError):
        model.simulate_walk(2, thrusters="quartet")
    with pytest.raises(InvalidParameterError):
        model.simulate_walk(2, thrusters=[{"max_thrust": -3.0}])


def test_a_listed_thruster_without_its_own_range_takes_max_thrust() -> None:
    """``max_thrust`` is valid with any ``thrusters``: a listed thruster's own range stands, one
    without takes the keyword (no keyword needs another)."""
    listed = [{"direction": math.pi, "max_thrust": 20.0}, {"direction": math.pi / 2}]
    env = gym.make(thruster_biped.ENV_ID, thrusters=listed, max_thrust=30.0).unwrapped
    read = env.config["thrusters"]
    assert read[0]["max_thrust"] == 20.0 and "max_thrust" not in read[1]
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.ones(2, np.float32))  # full thrust on both
    np.testing.assert_allclose(info["thrust"], [20.0, 30.0])
    env.close()
