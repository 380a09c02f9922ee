"""Videos: render_mode="rgb_array_list" (frames at render_fps of simulated time, the motion inside
each step), the recorders built on it (thruster_biped.video.RecordVideo,
thruster_biped.sb3.VecVideoRecorder) and the vector envs' rendering of sub-env 0."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import thruster_biped
from thruster_biped import DefaultLawPolicy

FPS = thruster_biped.ThrusterBipedEnv.metadata["render_fps"]
SWING_LEG = (120, 160, 230)  # render._SWING_LEG


def frames_at(t: float) -> int:
    """Frames of an episode up to simulated time ``t`` after its reset (the reset's included)."""
    return 1 + math.floor(t * FPS + 1e-6)


def swing_foot_x(frame: np.ndarray) -> int:
    """Pixel column of the lowest swing-leg pixel: the swing foot (the camera follows the hip)."""
    ys, xs = np.nonzero((frame.astype(int) == SWING_LEG).all(axis=-1))
    return int(xs[np.argmax(ys)])


def walk(env: gym.Env, seed: int, steps: int, render_each_step: bool = True):
    """``steps`` steps of the default thrust law from ``reset(seed)``, resetting after an episode
    end; each step's ``render()`` (if asked) and simulated time."""
    policy = DefaultLawPolicy(env.unwrapped)
    obs, _ = env.reset(seed=seed)
    rendered = [env.render()] if render_each_step else []
    times = [0.0]
    for _ in range(steps):
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, _ = env.step(action)
        times.append(env.unwrapped.state()["time"])
        if render_each_step:
            rendered.append(env.render())
        if terminated or truncated:
            obs, _ = env.reset()
            times.append(None)  # an episode boundary
            if render_each_step:
                rendered.append(env.render())
    return rendered, times


def test_rgb_array_list_gives_the_frames_at_render_fps_of_simulated_time() -> None:
    from gymnasium.utils.passive_env_checker import env_render_passive_checker

    fresh = thruster_biped.ThrusterBipedEnv(render_mode="rgb_array_list")
    assert env_render_passive_checker(fresh) == []  # before the first reset: no frame yet
    fresh.reset(seed=0)
    assert len(env_render_passive_checker(fresh)) == 1
    env = gym.make(thruster_biped.ENV_ID, render_mode="rgb_array_list")
    wrapper = env
    while isinstance(wrapper, gym.Wrapper):  # the env's own mode, not gymnasium's RenderCollection
        assert not isinstance(wrapper, gym.wrappers.RenderCollection)
        wrapper = wrapper.env
    assert env.render_mode == "rgb_array_list"
    rendered, times = walk(env, seed=0, steps=30)
    assert len(rendered[0]) == 1  # the reset's frame
    frames = list(rendered[0])
    for k in range(1, len(times)):
        step_frames = rendered[k]
        assert all(f.shape == (360, 480, 3) and f.dtype == np.uint8 for f in step_frames)
        simulated = times[k] - times[k - 1]
        assert abs(len(step_frames) - simulated * FPS) <= 1, (k, len(step_frames), simulated)
        frames += step_frames
    assert len(frames) == frames_at(times[-1])  # 1 / render_fps apart over the whole episode
    window_ends = [k for k in range(1, len(times)) if times[k] - times[k - 1] > 0.1]
    assert len(window_ends) == 3 and all(len(rendered[k]) >= 10 for k in window_ends)
    assert env.render() == []  # render() hands each frame out once
    # step_frames() shows the last step without consuming anything.
    env.unwrapped.step(np.zeros(1, np.float32))
    assert len(env.unwrapped.step_frames()) == len(env.unwrapped.step_frames()) <= 1
    # A reset drops the frames not rendered yet and starts with its own.
    for _ in range(10):
        env.step(np.zeros(1, np.float32))
    env.reset(seed=1)
    assert len(env.render()) == 1


def test_the_swing_is_in_the_frames_of_a_window_end_step() -> None:
    env = gym.make(thruster_biped.ENV_ID, render_mode="rgb_array_list")
    rendered, times = walk(env, seed=0, steps=10)
    swing = rendered[10]  # the tenth step ends the first window and runs the single support
    assert times[10] - times[9] > 0.2 and len(swing) >= 10
    feet = [swing_foot_x(f) for f in swing]
    # The swing foot passes from behind the hip (column 240) to ahead of it, frame by frame.
    assert feet[0] < 240 - 20 and feet[-1] > 240 + 20
    assert all(b > a for a, b in zip(feet, feet[1:]))
    # rgb_array's one frame per step jumps over all that: the step's end only.
    single = gym.make(thruster_biped.ENV_ID, render_mode="rgb_array")
    ends, _ = walk(single, seed=0, steps=10)
    assert swing_foot_x(ends[9]) < 240 - 20 and swing_foot_x(ends[10]) < 240  # relabelled: the new rear leg
    # The rgb_array env has the same frames for a recorder: step_frames().
    single.reset(seed=0)
    policy = DefaultLawPolicy(single.unwrapped)
    obs, _ = single.reset(seed=0)
    for _ in range(10):
        obs, *_ = single.step(policy.predict(obs)[0])
    assert len(single.unwrapped.step_frames()) == len(swing)
    assert all(np.array_equal(a, b) for a, b in zip(single.unwrapped.step_frames(), swing))


def test_step_frames_is_refused_without_an_rgb_array_mode() -> None:
    with pytest.raises(thruster_biped.InvalidParameterError):
        thruster_biped.ThrusterBipedEnv().step_frames()


@pytest.mark.parametrize("render_mode", ["rgb_array_list", "rgb_array"])
def test_record_video_writes_every_frame(tmp_path, render_mode: str) -> None:
    import moviepy  # noqa: F401
    import imageio_ffmpeg
    from thruster_biped.video import RecordVideo

    env = gym.make(thruster_biped.ENV_ID, render_mode=render_mode, max_gait_steps=4)
    env = RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda episode: episode == 0)
    _, times = walk(env, seed=0, steps=50, render_each_step=False)
    end = times.index(None) - 1  # the last step of the first episode (four gait steps, 40 env steps)
    env.close()
    (video,) = (tmp_path / "videos").glob("*.mp4")
    n_frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(video))
    # Gymnasium's RecordVideo would write one frame per step: 41 frames, 0.82 s of video.
    assert end == 40 and n_frames == frames_at(times[end]) >= 50
    assert seconds == pytest.approx(times[end], abs=2 / FPS)  # a second of video is a second walked


def follow_sub_env_0(envs, single, steps: int, episode_steps: int | None = None) -> tuple[list, list, int]:
    """Steps the vector env with seeded small actions and the single env with row 0, the single
    env reset where sub-env 0's episode ended (``NEXT_STEP``: in the step after, which ignores its
    action; ``SAME_STEP``: before its next action); the rendered frames of both and the episodes."""
    next_step = envs.autoreset_mode == gym.vector.AutoresetMode.NEXT_STEP
    rng = np.random.default_rng(0)
    envs.reset(seed=7)
    single.reset(seed=7)
    (vector_frames,) = envs.render()
    single_frames = single.render()
    done, episodes, n = False, 1, 0
    for _ in range(steps):
        actions = rng.uniform(-0.3, 0.3, size=envs.action_space.shape).astype(np.float32)
        _, _, terminated, truncated, _ = envs.step(actions)
        vector_frames += envs.render()[0]
        if done:
            single.reset()
            done, episodes, n = False, episodes + 1, 0
            if next_step:
                single_frames += single.render()
                assert not (terminated[0] or truncated[0])
                continue
        _, _, term, trunc, _ = single.step(actions[0])
        n += 1
        done = term or trunc or n == episode_steps
        assert done == (terminated[0] or truncated[0])
        single_frames += single.render()
    return vector_frames, single_frames, episodes


@pytest.mark.parametrize(
    ("autoreset_mode", "kwargs"),
    [
        (gym.vector.AutoresetMode.NEXT_STEP, dict(max_gait_steps=1)),
        (gym.vector.AutoresetMode.SAME_STEP, dict(max_gait_steps=1)),
        (gym.vector.AutoresetMode.NEXT_STEP, dict(max_episode_steps=15)),
    ],
)
def test_native_vector_env_renders_sub_env_0_as_the_single_env(autoreset_mode, kwargs: dict) -> None:
    """Sub-env 0's frames are the single env's with the same seed and actions, autoresets and
    ``max_episode_steps`` truncations included; ``render()`` returns them in a one-element tuple."""
    episode_steps = kwargs.get("max_episode_steps")
    env_kwargs = dict(action_mode="full", residual=thruster_biped.Residual(), max_gait_steps=kwargs.get("max_gait_steps", 20))
    envs = thruster_biped.ThrusterBipedVectorEnv(
        num_envs=3, render_mode="rgb_array_list", autoreset_mode=autoreset_mode, max_episode_steps=episode_steps, **env_kwargs
    )
    single = thruster_biped.ThrusterBipedEnv(render_mode="rgb_array_list", **env_kwargs)
    vector_frames, single_frames, episodes = follow_sub_env_0(envs, single, 45, episode_steps)
    assert episodes >= 3
    assert len(vector_frames) == len(single_frames) >= 10 * episodes  # a single support each at least
    assert all(np.array_equal(a, b) for a, b in zip(vector_frames, single_frames))


def test_native_vector_env_rgb_array_is_sub_env_0s_frame() -> None:
    envs = thruster_biped.ThrusterBipedVectorEnv(num_envs=2, render_mode="rgb_array")
    single = thruster_biped.ThrusterBipedEnv(render_mode="rgb_array")
    envs.reset(seed=3)
    single.reset(seed=3)
    for _ in range(12):
        frame = envs.render()
        assert isinstance(frame, tuple) and len(frame) == 1 and np.array_equal(frame[0], single.render())
        actions = np.zeros((2, 1), np.float32)
        envs.step(actions)
        single.step(actions[0])
        assert len(envs.step_frames()) == len(single.step_frames())
    assert envs.metadata["render_fps"] == FPS
    assert thruster_biped.ThrusterBipedVectorEnv(num_envs=2).render() is None
    with pytest.raises(ValueError, match="human"):
        thruster_biped.ThrusterBipedVectorEnv(num_envs=2, render_mode="human")
    with pytest.raises(thruster_biped.InvalidParameterError):
        thruster_biped.ThrusterBipedVectorEnv(num_envs=2).step_frames()


def test_make_vec_passes_the_render_mode() -> None:
    envs = gym.make_vec(thruster_biped.ENV_ID, num_envs=2, render_mode="rgb_array_list")
    envs.reset(seed=0)
    envs.step(np.zeros((2, 1), np.float32))
    (frames,) = envs.render()
    assert len(frames) == 1  # the reset's; a 2 ms step owns no frame at 50 fps


def reference_frames(steps: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The single env seeded 0 under a constant 30 N thrust: its ``rgb_array_list`` frames and its
    ``rgb_array`` frame after the reset and each step."""
    listed = thruster_biped.ThrusterBipedEnv(render_mode="rgb_array_list")
    single = thruster_biped.ThrusterBipedEnv(render_mode="rgb_array")
    listed.reset(seed=0)
    single.reset(seed=0)
    frames, ends = listed.render(), [single.render()]
    for _ in range(steps):
        listed.step(np.zeros(1, np.float32))
        single.step(np.zeros(1, np.float32))
        frames += listed.render()
        ends.append(single.render())
    return frames, ends


def test_sb3_vec_video_recorder_records_every_frame_of_sub_env_0(tmp_path) -> None:
    """On the native batch (under VecMonitor and VecNormalize) and on RL Zoo's DummyVecEnv of
    single envs: the frames of sub-env 0 at render_fps, swing included, written to the video."""
    import moviepy  # noqa: F401
    import imageio_ffmpeg
    import stable_baselines3  # noqa: F401
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from thruster_biped.sb3 import ThrusterBipedVecEnv, VecVideoRecorder

    steps = 30  # three gait steps
    expected, _ = reference_frames(steps)
    venvs = {
        "native": VecNormalize(VecMonitor(ThrusterBipedVecEnv(num_envs=2, seed=0, render_mode="rgb_array"))),
        "dummy": make_vec_env(thruster_biped.ENV_ID, n_envs=2, seed=0, env_kwargs=dict(render_mode="rgb_array")),
    }
    for name, venv in venvs.items():
        recorder = VecVideoRecorder(venv, str(tmp_path / name), record_video_trigger=lambda step: step == 0,
                                    video_length=10_000, name_prefix=name)
        assert recorder.frames_per_sec == FPS
        recorder.reset()
        for _ in range(steps):
            recorder.step(np.zeros((2, 1), np.float32))
        frames = list(recorder.recorded_frames)
        # More than SB3's one a step: 50 a second of simulated time, the swings included.
        assert len(frames) == len(expected) > steps + 1
        assert all(np.array_equal(a, b) for a, b in zip(frames, expected))
        recorder.close()
        (video,) = (tmp_path / name).glob("*.mp4")
        assert imageio_ffmpeg.count_frames_and_secs(str(video))[0] == len(expected)


def test_sb3_adapter_renders_sub_env_0_for_sb3s_own_recorder(tmp_path) -> None:
    import moviepy  # noqa: F401
    import stable_baselines3  # noqa: F401
    from stable_baselines3.common.vec_env import VecVideoRecorder as Sb3VecVideoRecorder

    from thruster_biped.sb3 import ThrusterBipedVecEnv

    steps = 12
    _, ends = reference_frames(steps)
    venv = ThrusterBipedVecEnv(num_envs=3, seed=0, render_mode="rgb_array")
    assert venv.render_mode == "rgb_array" and venv.metadata["render_fps"] == FPS
    recorder = Sb3VecVideoRecorder(venv, str(tmp_path / "videos"), record_video_trigger=lambda step: step == 0,
                                   video_length=steps)
    recorder.reset()
    for k in range(steps):
        frames = list(recorder.recorded_frames)  # SB3's: one frame per step, sub-env 0's
        assert len(frames) == k + 1 and np.array_equal(frames[-1], ends[k])
        recorder.step(np.zeros((3, 1), np.float32))
    assert list((tmp_path / "videos").glob("*.mp4"))  # written when the video was full
    assert np.array_equal(venv.render(), ends[steps]) and len(venv.get_images()) == 1
    assert ThrusterBipedVecEnv(num_envs=2).get_images() == [None, None]


class _Blinker(gym.Env):
    """A stand-in for any other env: one rgb_array frame a step, its value the step count."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}
    observation_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self, render_mode: str | None = "rgb_array") -> None:
        self.render_mode, self.t = render_mode, 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(1, np.float32), {}

    def step(self, action):
        self.t += 1
        return np.zeros(1, np.float32), 0.0, False, self.t == 5, {}

    def render(self):
        return np.full((8, 8, 3), self.t, np.uint8)


def test_the_recorders_keep_their_libraries_behaviour_on_other_envs(tmp_path) -> None:
    import moviepy  # noqa: F401
    import stable_baselines3  # noqa: F401
    from stable_baselines3.common.vec_env import DummyVecEnv

    from thruster_biped.sb3 import VecVideoRecorder
    from thruster_biped.video import RecordVideo

    env = RecordVideo(_Blinker(), str(tmp_path / "single"), episode_trigger=lambda episode: True)
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.zeros(1, np.float32))
    assert [int(f[0, 0, 0]) for f in env.recorded_frames] == [0, 1, 2, 3]  # one a step
    env.close()
    venv = VecVideoRecorder(DummyVecEnv([_Blinker, _Blinker]), str(tmp_path / "vec"),
                            record_video_trigger=lambda step: step == 0, video_length=100)
    venv.reset()
    for _ in range(3):
        venv.step(np.zeros((2, 1), np.float32))
    frames = list(venv.recorded_frames)
    assert len(frames) == 4 and frames[0].shape == (16, 8, 3)  # SB3's: both sub-envs tiled, one a step
    venv.close()
