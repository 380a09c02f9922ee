"""Stable-Baselines3 ``VecEnv`` over the native Rust batch (``pip install stable-baselines3``).

::

    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize
    from thruster_biped.sb3 import ThrusterBipedVecEnv

    venv = VecNormalize(VecMonitor(ThrusterBipedVecEnv(num_envs=16, seed=0)))
    PPO("MlpPolicy", venv).learn(100_000)

All sub-environments step inside Rust in one call (rayon, GIL released). SB3's semantics: a
sub-env that ends is reset in the same step; its last observation is in
``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]`` tells a truncation
from a failure (``infos[i]["termination_reason"]`` names the failure). Reset seeds follow SB3:
``venv.seed(s)`` makes the next ``reset()`` seed sub-env ``i`` with ``s + i``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecVideoRecorder as _VecVideoRecorder
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from thruster_biped.vector_env import ThrusterBipedVectorEnv

ENV_ID = "ThrusterBiped-v0"

class ThrusterBipedVecEnv(VecEnv):
    """``num_envs`` ThrusterBiped-v0 sub-environments as an SB3 ``VecEnv``.

    Keyword arguments are those of ``gymnasium.make("ThrusterBiped-v0", ...)``.

    The sub-environments are one native batch, not Python objects, so the per-env methods of
    SB3's ``VecEnv`` act on that batch: ``get_attr(name)`` reads the batch's attribute (``"spec"``:
    the registered ``ThrusterBiped-v0`` spec with this adapter's keywords) once per index,
    ``set_attr`` sets it on the batch (shared by every sub-env), ``env_method(name, ...)`` calls the
    batch's method once and returns its result for each index (row ``i`` of an array with one row
    per sub-env). Unknown names raise ``AttributeError``, as for any ``VecEnv``.
    """

    def __init__(self, num_envs: int = 8, seed: int | None = None, **kwargs: Any) -> None:
        self.venv = ThrusterBipedVectorEnv(num_envs=num_envs, **kwargs)
        self._spec = gym.spec(ENV_ID)
        self._spec = dataclasses.replace(self._spec, kwargs={**self._spec.kwargs, **kwargs})
        self.render_mode = None
        super().__init__(num_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self._render_metadata()
        if seed is not None:
            self.seed(seed)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        obs, _ = self.venv.reset(seed=seeds)
        self._reset_seeds()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float32).reshape(self.venv.action_space.shape)

    def step_wait(self) -> VecEnvStepReturn:
        assert self._actions is not None, "step_async first"
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        dones = terminated | truncated
        # Every scalar entry of the native info (the core's keys), one dict per sub-env.
        columns = {key: info[key].tolist() for key in self.venv.info_keys if info[key].ndim == 1}
        infos: list[dict[str, Any]] = [{key: column[i] for key, column in columns.items()} for i in range(self.num_envs)]
        if dones.any():
            for i in np.flatnonzero(dones):
                infos[i]["terminal_observation"] = obs[i].copy()
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                if terminated[i]:
                    infos[i]["termination_reason"] = str(info["termination_reason"][i])
            obs = self.venv._sim.reset_where(dones)
        return obs, rewards.astype(np.float32), dones, infos

    def nmpc_actions(self, horizon: str = "window", model: str = "nominal",
                     single_support: str = "guard", design_push: float | None = None,
                     friction_backoff: float | None = None, *,
                     options: Any = None) -> tuple[np.ndarray, dict[str, Any]]:
        """The reference NMPC's actions for the current states (see ``ThrusterBipedVectorEnv``)."""
        return self.venv.nmpc_actions(horizon, model, single_support, design_push, friction_backoff, options=options)

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = self._spec if attr_name == "spec" else getattr(self.venv, attr_name)
        return [value] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self.venv, attr_name, value)  # one batch: every sub-env sees it

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any) -> list[Any]:
        selected = self._get_indices(indices)
        if method_name == "get_wrapper_attr":  # what SB3's wrappers call on a gymnasium env
            return self.get_attr(*method_args, indices=indices)
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        if isinstance(result, np.ndarray) and result.shape[:1] == (self.num_envs,):
            return [result[i] for i in selected]
        return [result for _ in selected]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False] * len(self._get_indices(indices))

    def _render_metadata(self) -> None:
        # SB3's VecVideoRecorder reads the frame rate from the metadata of a VecEnv that is not a
        # DummyVecEnv or SubprocVecEnv.
        self.metadata = {**self.metadata, "render_fps": self.venv.metadata["render_fps"]}

    def get_images(self) -> Sequence[np.ndarray | None]:
        """Sub-env 0's current frame, the only one rendered (``render_mode="rgb_array"``; SB3's
        ``render()`` tiles this list, so it returns that frame), as a one-element list; a list of
        ``None`` without a render mode."""
        if self.venv.render_mode != "rgb_array":
            return [None] * self.num_envs
        return [self.venv.render()[0]]

    def step_frames(self) -> list[np.ndarray]:
        """Sub-env 0's frames of the last step at ``render_fps`` of simulated time (see
        :meth:`thruster_biped.ThrusterBipedEnv.step_frames`): what :class:`VecVideoRecorder` records."""
        return self.venv.step_frames()


class GroupedVecEnv(VecEnv):
    """Several :class:`ThrusterBipedVecEnv` batches stepped as one SB3 ``VecEnv``: sub-env indices
    run through the groups in order. For training under conditions that one batch cannot mix,
    keywords fixed when an env is built and shared by its controllers (``friction``, which the
    built-in reference and the NMPC know) ::

        venv = GroupedVecEnv([ThrusterBipedVecEnv(num_envs=8, friction=mu) for mu in (0.3, 0.26)], seed=0)

    The groups must share their spaces. ``seed(s)`` seeds sub-env ``i`` with ``s + i`` across the
    groups, as one batch would. ``get_attr`` and ``env_method`` answer per index from the index's
    group; ``set_attr`` sets the attribute on every selected index's group.
    """

    def __init__(self, groups: Sequence[ThrusterBipedVecEnv], seed: int | None = None) -> None:
        if not groups:
            raise ValueError("GroupedVecEnv needs at least one group")
        first = groups[0]
        for g in groups[1:]:
            if g.observation_space != first.observation_space or g.action_space != first.action_space:
                raise ValueError("the groups of a GroupedVecEnv must share their observation and action spaces")
        self.groups = list(groups)
        self._starts = np.cumsum([0] + [g.num_envs for g in self.groups])
        self.render_mode = None
        super().__init__(int(self._starts[-1]), first.observation_space, first.action_space)
        self.metadata = first.metadata
        if seed is not None:
            self.seed(seed)

    def _locate(self, index: int) -> tuple[ThrusterBipedVecEnv, int]:
        k = int(np.searchsorted(self._starts, index, side="right")) - 1
        return self.groups[k], index - int(self._starts[k])

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        seeds = super().seed(seed)
        for g, start in zip(self.groups, self._starts):
            g.seed(seeds[start])
        return seeds

    def reset(self) -> np.ndarray:
        obs = np.concatenate([g.reset() for g in self.groups])
        self._reset_seeds()
        self.reset_infos = [info for g in self.groups for info in g.reset_infos]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions, dtype=np.float32).reshape((self.num_envs, *self.action_space.shape))
        for g, start, end in zip(self.groups, self._starts, self._starts[1:]):
            g.step_async(actions[start:end])

    def step_wait(self) -> VecEnvStepReturn:
        results = [g.step_wait() for g in self.groups]
        obs, rewards, dones = (np.concatenate([r[i] for r in results]) for i in range(3))
        return obs, rewards, dones, [info for r in results for info in r[3]]

    def close(self) -> None:
        for g in self.groups:
            g.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [g.get_attr(attr_name, [i])[0] for g, i in map(self._locate, self._get_indices(indices))]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for g in {id(g): g for g, _ in map(self._locate, self._get_indices(indices))}.values():
            g.set_attr(attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any) -> list[Any]:
        return [g.env_method(method_name, *method_args, indices=[i], **method_kwargs)[0]
                for g, i in map(self._locate, self._get_indices(indices))]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False] * len(self._get_indices(indices))

    def get_images(self) -> Sequence[np.ndarray | None]:
        return self.groups[0].get_images()


class VecVideoRecorder(_VecVideoRecorder):
    """SB3's ``VecVideoRecorder`` recording every frame of sub-env 0 at ``render_fps`` of simulated
    time, so that the video shows the swing: SB3's records one frame per env step, and a window-end
    step runs a whole single support (about 230 ms). Same arguments; ``video_length`` counts
    frames (``render_fps`` = 50 a second of simulated time).

    Works on :class:`ThrusterBipedVecEnv` and on a ``DummyVecEnv`` / ``SubprocVecEnv`` of
    ``ThrusterBiped-v0`` envs (RL Zoo's), wrapped or not (``VecNormalize``, ``VecMonitor``), made with
    ``render_mode="rgb_array"``; it records sub-env 0 only (SB3's tiles every sub-env). On other
    envs, SB3's behaviour. ::

        venv = VecVideoRecorder(ThrusterBipedVecEnv(num_envs=4, seed=0, render_mode="rgb_array"),
                                "videos", record_video_trigger=lambda step: step == 0, video_length=250)
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._has_step_frames: bool | None = None  # asked at the first frame

    def _capture_frame(self) -> None:
        assert self.recording, "Cannot capture a frame, recording wasn't started."
        if self._has_step_frames is None:
            self._has_step_frames = self.env.has_attr("step_frames")
        if not self._has_step_frames:  # not ThrusterBiped-v0
            super()._capture_frame()
            return
        self.recorded_frames.extend(self.env.env_method("step_frames", indices=[0])[0])
