"""The native vector environment: ``num_envs`` sub-environments stepped in one Rust call."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import VectorEnv
from gymnasium.vector.utils import batch_space

from thruster_biped import _core
from thruster_biped._core import InvalidParameterError, SimulationStateError
from thruster_biped.env import as_real_array, check_keywords, check_reset_options, check_seed, core_keywords, spaces_from_spec
from thruster_biped.options import NmpcOptions

try:  # gymnasium >= 1.1
    from gymnasium.vector import AutoresetMode

    _NEXT_STEP: Any = AutoresetMode.NEXT_STEP
    _SAME_STEP: Any = AutoresetMode.SAME_STEP
    _DISABLED: Any = AutoresetMode.DISABLED
except ImportError:  # pragma: no cover - gymnasium 1.0
    _NEXT_STEP, _SAME_STEP, _DISABLED = "NextStep", "SameStep", "Disabled"

class ThrusterBipedVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`thruster_biped.ThrusterBipedEnv` stepped in parallel in Rust.

    Same semantics, keywords and spaces as the single env (see its docstring), batched:
    ``step(actions)`` takes a ``(num_envs, n_thrusters)`` array and returns ``(num_envs, obs_dim)``
    observations and ``(num_envs,)`` rewards, terminations and truncations; the sub-environments
    run on rayon threads with the GIL released.

    - Autoreset mode ``NEXT_STEP`` (default, gymnasium's): the step after sub-env ``i`` terminated
      or truncated resets it (its generator continues, no reseed), ignores its action row and
      returns its first observation with reward 0 and both flags False.
    - ``autoreset_mode=AutoresetMode.SAME_STEP``: a sub-env that ends is reset in the same step;
      the step returns its new first observation, ``info["final_obs"]`` (object array, masked by
      ``info["_final_obs"]``) its last one and ``info["final_info"]`` the step's info for it, as
      gymnasium's ``SyncVectorEnv`` does.
    - ``autoreset_mode=AutoresetMode.DISABLED``: no sub-env is reset by ``step``; once one ends,
      the next ``step`` raises ``SimulationStateError`` until ``reset(options={"reset_mask": m})``
      has reset it (gymnasium's convention for that mode).
    - ``reset(seed=..., options={"reset_mask": m})`` (``m`` a boolean array of ``num_envs``) resets
      only the sub-envs where ``m`` is True, reseeded when ``seed`` gives them a seed (an int ``s``
      gives sub-env ``i`` the seed ``s + i``, a list one each), and leaves the others exactly as
      they were; it returns every sub-env's observation.
    - ``reset(seed=s)`` seeds sub-env ``i`` with ``s + i`` (a list of seeds is also accepted), so it
      reproduces the single env reset with ``seed=s + i`` bit for bit, autoresets included (they
      match the single env's ``reset()`` without a seed).
    - ``info`` holds one array per key of the single env's info with the Gymnasium ``_key`` masks
      (False, and the value 0, for sub-envs reset in this step, whose info is the reset's, empty,
      as in ``SyncVectorEnv`` for both autoreset modes); ``termination_reason`` is an object array
      of strings, None (and masked out by ``_termination_reason``) where the sub-env did not
      terminate.
    - ``max_episode_steps`` (what ``gymnasium.make_vec(..., max_episode_steps=n)`` passes, as the
      ``TimeLimit`` of the sync mode): a sub-env is truncated after ``n`` env steps of its episode.
    - ``num_envs`` is at most ``thruster_biped._core.MAX_NUM_ENVS`` (65536, about 6.5 kB of state
      per sub-env); more, or a non-integer, raises ``InvalidParameterError``.
    - ``render_mode="rgb_array"`` or ``"rgb_array_list"`` renders sub-env 0 only, as the single
      env does (``render()`` returns a one-element tuple; :meth:`step_frames` its frames of the
      last step). A single recording simulator follows sub-env 0 with its actions (about one
      single env step more per vector step); ``"human"`` is refused.
    - ``record_trajectory=True`` records every integration step of every sub-env's episode;
      :meth:`trajectory` returns sub-env ``i``'s, in the single env's ``trajectory()`` layout
      (each recording restarts at its sub-env's reset, so an episode that ended in a step is there
      until the next step or reset).
    """

    metadata: dict[str, Any] = {
        "render_modes": ["rgb_array", "rgb_array_list"],
        "render_fps": 50,
        "autoreset_mode": _NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        render_mode: str | None = None,
        action_mode: str = "thrust",
        autoreset_mode: Any = _NEXT_STEP,
        max_episode_steps: int | None = None,
        record_trajectory: bool = False,
        **kwargs: Any,
    ) -> None:
        check_keywords(action_mode, render_mode, kwargs,
                       extra=("num_envs", "autoreset_mode", "max_episode_steps", "record_trajectory"))
        if not isinstance(record_trajectory, (bool, np.bool_)):
            raise InvalidParameterError(f"record_trajectory must be True or False, got {record_trajectory!r}")
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, (int, np.integer)) or max_episode_steps < 1
        ):
            raise InvalidParameterError(f"max_episode_steps must be None or an integer >= 1, got {max_episode_steps!r}")
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        modes = {
            str(_NEXT_STEP): _NEXT_STEP, str(_SAME_STEP): _SAME_STEP, str(_DISABLED): _DISABLED,
            "NextStep": _NEXT_STEP, "SameStep": _SAME_STEP, "Disabled": _DISABLED,
        }
        if str(autoreset_mode) not in modes:
            raise InvalidParameterError(f"autoreset_mode={autoreset_mode!r} is not supported; valid: NEXT_STEP, SAME_STEP, DISABLED")
        self.autoreset_mode = modes[str(autoreset_mode)]
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        if render_mode == "human":
            raise InvalidParameterError(
                "the native vector env renders sub-env 0 in 'rgb_array' or 'rgb_array_list' mode, not 'human'; "
                "render a single ThrusterBiped-v0 env in a window"
            )
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or not 1 <= num_envs <= _core.MAX_NUM_ENVS:
            raise InvalidParameterError(f"num_envs must be an integer in [1, {_core.MAX_NUM_ENVS}], got {num_envs!r}")
        self.num_envs = int(num_envs)
        kwargs = core_keywords(kwargs)
        self._sim = _core.VecSimulator(self.num_envs, action_mode=action_mode, **kwargs)
        self._sim.set_recording(bool(record_trajectory))
        self._spec = self._sim.spec()
        self.single_observation_space, self.single_action_space = spaces_from_spec(self._spec)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = render_mode
        self.action_mode = action_mode
        self.config: dict[str, Any] = dict(self._spec["config"])
        self.obs_names: list[str] = list(self._spec["obs_names"])
        #: Keys of the step info (the Rust core's list; ``termination_reason`` besides, when one is).
        self.info_keys: list[str] = list(self._spec["info_keys"])
        #: Mean hip speed of the nominal gait [m/s], the reference of ``reward_speed`` (docs/MODEL.md §9).
        self.nominal_speed: float = float(self._spec["nominal_speed"])
        #: Weight of the robot ``M g`` [N], the scale of the friction penalty and the cost of transport.
        self.robot_weight: float = float(self._spec["total_mass"] * self._spec["gravity"])
        self._seeded = False
        #: Env steps of each sub-env's current episode (for ``max_episode_steps``).
        self._episode_steps = np.zeros(self.num_envs, np.int64)
        #: Sub-envs whose episode ended and that wait for ``reset(options={"reset_mask": ...})``
        #: (autoreset DISABLED only).
        self._ended = np.zeros(self.num_envs, bool)
        self._render_init(action_mode, kwargs)

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        mask = self._reset_mask(options)
        for s in seed if isinstance(seed, (list, tuple)) else [seed]:
            check_seed(s)
        if mask is not None:
            return self._reset_where(seed, mask), {}
        if isinstance(seed, (list, tuple)):
            super().reset(seed=seed[0] if seed and seed[0] is not None else None)
            seeds: Any = list(seed)
        else:
            super().reset(seed=seed)
            seeds = seed
        if seeds is None and not self._seeded:
            seeds = int(self.np_random.integers(0, 2**63))
        self._seeded = True
        obs = self._sim.reset(seeds)
        self._episode_steps[:] = 0
        self._ended[:] = False
        if self._render_sim is not None:
            self._render_reset(seeds[0] if isinstance(seeds, list) else seeds, obs[0])
        return obs, {}

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        # Non-finite rows are refused by the core, except those of sub-envs about to autoreset.
        a = as_real_array(actions, self.action_space.shape, "actions")
        if self.autoreset_mode == _DISABLED and self._ended.any():
            raise SimulationStateError(
                f"sub-envs {np.flatnonzero(self._ended).tolist()} ended and autoreset is DISABLED: "
                "reset them with reset(options={'reset_mask': mask}) before the next step"
            )
        obs, rewards, terminated, truncated, raw = self._sim.step(a)
        stepped = ~raw["reset_mask"]
        self._episode_steps = np.where(stepped, self._episode_steps + 1, 0)
        if self.max_episode_steps is not None:
            limit = stepped & (self._episode_steps >= self.max_episode_steps)
            self._sim.end_episodes(limit & ~(terminated | truncated))  # the core resets the others itself
            truncated = truncated | limit
        if self._render_sim is not None:
            self._render_step(a[0], obs[0], bool(terminated[0] or truncated[0]), bool(raw["reset_mask"][0]))
        info: dict[str, Any] = {}
        for key in self.info_keys:
            info[key] = raw[key]
            info["_" + key] = stepped.copy()
        reasons = np.array([r or None for r in raw["termination_reason"]], dtype=object)
        info["termination_reason"], info["_termination_reason"] = reasons, terminated.copy()
        if self.autoreset_mode == _SAME_STEP:
            done = terminated | truncated
            if done.any():
                final_obs = np.full(self.num_envs, None, dtype=object)
                for i in np.flatnonzero(done):
                    final_obs[i] = obs[i].copy()
                final_info: dict[str, Any] = {}
                for key, value in info.items():
                    if not key.startswith("_"):
                        mask = done & info["_" + key]
                        final_info[key] = value.copy()
                        final_info[key][~mask] = None if value.dtype == object else 0  # as SyncVectorEnv
                        final_info["_" + key] = mask
                # The top-level entries of a sub-env reset here are its reset's info: none.
                for key in list(info):
                    if key.startswith("_"):
                        info[key] = info[key] & ~done
                        value = info[key[1:]]
                        value[done] = None if value.dtype == object else 0
                info["final_obs"], info["_final_obs"] = final_obs, done.copy()
                info["final_info"], info["_final_info"] = final_info, done.copy()
                obs = self._sim.reset_where(done)
                self._episode_steps[done] = 0
        if self.autoreset_mode == _DISABLED:
            self._ended |= terminated | truncated
        return obs, rewards, terminated, truncated, info

    def _reset_mask(self, options: Any) -> np.ndarray | None:
        """The ``reset_mask`` option (gymnasium's, a boolean array of ``num_envs``) or None;
        ``InvalidParameterError`` for any other option or a mask of the wrong shape or type."""
        if isinstance(options, dict) and set(options) == {"reset_mask"}:
            mask = np.asarray(options["reset_mask"])
            if mask.dtype != np.bool_ or mask.shape != (self.num_envs,):
                raise InvalidParameterError(f"reset_mask must be a boolean array of shape ({self.num_envs},), got {options['reset_mask']!r}")
            return mask.copy()
        check_reset_options(options)
        return None

    def _reset_where(self, seed: Any, mask: np.ndarray) -> np.ndarray:
        """Resets the sub-envs where ``mask`` is True (seeded when ``seed`` gives them a seed, as in
        :meth:`reset`), the others untouched; every sub-env's observation."""
        n = self.num_envs
        seeds = list(seed) if isinstance(seed, (list, tuple)) else [None if seed is None else int(seed) + i for i in range(n)]
        if len(seeds) != n:
            raise InvalidParameterError(f"seed list has {len(seeds)} entries, expected num_envs = {n}")
        if any(seeds[i] is not None for i in np.flatnonzero(mask)):
            # Reseed only the masked sub-envs: reset every one with the masked seeds, then restore
            # the others exactly (their state is the core's snapshot).
            before, pending = self._sim.get_state()
            self._sim.reset([seeds[i] if mask[i] else None for i in range(n)])
            after, _ = self._sim.get_state()
            self._sim.set_state([after[i] if mask[i] else before[i] for i in range(n)],
                                [False if mask[i] else bool(pending[i]) for i in range(n)])
            obs = self._sim.reset_where(np.zeros(n, bool))
        else:
            obs = self._sim.reset_where(mask)
        self._seeded = True
        self._episode_steps[mask] = 0
        self._ended[mask] = False
        if self._render_sim is not None and mask[0]:
            self._render_reset(seeds[0], obs[0])
        return obs

    def trajectory(self, index: int = 0) -> dict[str, Any]:
        """Sub-env ``index``'s episode so far (``record_trajectory=True``), in the layout of
        :meth:`ThrusterBipedEnv.trajectory`. A sub-env's recording restarts at its reset: read an
        episode that ended in a step before the next step (autoreset ``NEXT_STEP`` or
        ``DISABLED``; ``SAME_STEP`` resets it in the step that ended it).
        ``InvalidParameterError`` without recording or for an index outside ``[0, num_envs)``."""
        if isinstance(index, (bool, np.bool_)) or not isinstance(index, (int, np.integer)) or not 0 <= index < self.num_envs:
            raise InvalidParameterError(f"index must be an integer in [0, {self.num_envs}), got {index!r}")
        t = self._sim.trajectory(int(index))
        if t is None:
            raise InvalidParameterError("trajectory() needs ThrusterBipedVectorEnv(..., record_trajectory=True)")
        return t

    def plants(self) -> list[dict[str, Any]]:
        """Every sub-env's plant (:meth:`ThrusterBipedEnv.plant`), drawn at its last reset."""
        return self._sim.plants()

    def nmpc_actions(self, horizon: str = "window", model: str = "nominal",
                     single_support: str = "guard", design_push: float | None = None,
                     friction_backoff: float | None = None, *,
                     options: NmpcOptions | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """The reference NMPC's actions for every sub-env, computed in Rust in parallel.

        Returns ``(actions, info)``, ``actions`` of shape ``(num_envs, act_dim)``; ``info`` has the
        arrays ``nmpc_fallback``, ``nmpc_solve_time`` [s] and ``nmpc_status``. Sub-envs waiting for
        their autoreset get zeros (the next step ignores their action). ``options``, or its fields
        as keywords, as in :class:`thruster_biped.NmpcPolicy`.
        """
        options = NmpcOptions.resolve(options, horizon=horizon, model=model, single_support=single_support,
                                      design_push=design_push, friction_backoff=friction_backoff)
        actions, info = self._sim.nmpc_actions(options.as_dict())
        info["nmpc_status"] = np.array(info["nmpc_status"], dtype=object)
        return actions.astype(np.float32), info

    def get_state(self) -> dict[str, Any]:
        """The vector env's whole mutable state: ``envs`` (each sub-env's bytes, as
        :meth:`ThrusterBipedEnv.get_state`), ``pending_reset`` (the autoresets due at the next step)
        and ``episode_steps`` (for ``max_episode_steps``). :meth:`set_state` then continues bit for
        bit. Pickling and ``copy.deepcopy`` use it."""
        snapshots, pending = self._sim.get_state()
        return {"envs": list(snapshots), "pending_reset": pending, "episode_steps": self._episode_steps.copy(), "ended": self._ended.copy()}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restores :meth:`get_state`'s result; anything else raises ``InvalidParameterError`` and
        changes nothing."""
        try:
            snapshots = [bytes(b) for b in state["envs"]]
            pending = [bool(p) for p in np.asarray(state["pending_reset"], dtype=bool)]
            steps = np.asarray(state["episode_steps"], dtype=np.int64).reshape(self.num_envs)
            ended = np.asarray(state["ended"], dtype=bool).reshape(self.num_envs)
        except (TypeError, KeyError, ValueError) as e:
            raise InvalidParameterError(f"state must be the result of get_state(): {e}") from None
        self._sim.set_state(snapshots, pending)
        self._episode_steps = steps.copy()
        self._ended = ended.copy()
        self._seeded = True  # the restored generators go on: a reset without a seed continues them
        if getattr(self, "_render_sim", None) is not None:
            self._render_sim.set_state(snapshots[0])  # the rendering mirror of sub-env 0 follows

    # Rendering: sub-env 0 is mirrored by a single recording simulator, stepped with its actions.
    # Sub-env 0 of a vector env reset with seed s is the single env reset with seed s, autoresets
    # included, bit for bit; its observations are compared at every step all the same.

    def _render_init(self, action_mode: str, kwargs: dict[str, Any]) -> None:
        self._render_sim: Any = None
        if self.render_mode is None:
            return
        from thruster_biped.render import FrameSampler

        self._render_sim = _core.Simulator(action_mode=action_mode, **kwargs)
        self._render_sim.set_recording(True)
        self._render_frames = FrameSampler(self.metadata["render_fps"], accumulate=self.render_mode == "rgb_array_list")
        self._render_info: dict[str, Any] | None = None
        self._render_ended = False  # sub-env 0's episode ended: its reset comes next
        self._render_in_sync = True

    def _render_reset(self, seed: int | None, first_obs: np.ndarray) -> None:
        obs = self._render_sim.reset(seed)
        self._render_frames.reset(self._render_sim.state())
        self._render_info, self._render_ended = None, False
        self._render_in_sync = True
        self._render_check(obs, first_obs)

    def _render_step(self, action: np.ndarray, obs0: np.ndarray, ended: bool, autoreset: bool) -> None:
        """Follows sub-env 0 through a vector step: ``autoreset`` (``NEXT_STEP``) resets it and
        ignores its action; after an episode end that was reset outside ``step`` (``SAME_STEP``,
        the SB3 adapter's ``reset_where``) the step starts the new episode. Both without a seed:
        the generator continues, as in the core."""
        if not self._render_in_sync:
            return
        sim = self._render_sim
        after_reset = autoreset or self._render_ended
        if after_reset:
            obs = sim.reset(None)
            self._render_frames.reset(sim.state())
            self._render_info = None
        if not autoreset:
            obs, _, _, _, self._render_info = sim.step(np.asarray(action, np.float64))
            self._render_frames.advance(sim, after_reset=after_reset)
        self._render_ended = ended
        self._render_check(obs, obs0)

    def _render_check(self, obs: np.ndarray, expected: np.ndarray) -> None:
        if not np.array_equal(obs, expected):
            self._render_in_sync = False
            gym.logger.warn("the rendered copy of sub-env 0 lost track of it; rendering stops following it")

    def render(self) -> tuple[Any, ...] | None:
        """The frames of sub-env 0 (only), as a one-element tuple: ``rgb_array``: its current frame
        (as the single env's ``render``); ``rgb_array_list``: the list of its frames at
        ``render_fps`` of simulated time since the last ``render()`` or ``reset()``, the motion
        inside each step included. ``None`` without a render mode."""
        if self._render_sim is None:
            return None
        from thruster_biped.render import draw_frame

        if self.render_mode == "rgb_array_list":
            return (self._render_frames.pop(self._spec),)
        return (draw_frame(self._render_sim.state(), self._spec, self._render_info),)

    def step_frames(self) -> list[np.ndarray]:
        """Sub-env 0's frames of the last step at ``render_fps`` of simulated time (after its reset:
        the reset's frame first), as the single env's ``step_frames``; in either render mode.
        ``InvalidParameterError`` without one."""
        if self._render_sim is None:
            raise InvalidParameterError("step_frames() needs render_mode='rgb_array' or 'rgb_array_list'")
        return self._render_frames.last_step(self._spec)

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release: the Rust state is freed with the object."""
