"""The native vector environment: ``num_envs`` sub-environments stepped in one Rust call."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import VectorEnv
from gymnasium.vector.utils import batch_space

from thruster_biped import _core
from thruster_biped._core import InvalidParameterError
from thruster_biped.env import as_real_array, check_keywords, check_reset_options, check_seed, spaces_from_spec

try:  # gymnasium >= 1.1
    from gymnasium.vector import AutoresetMode

    _NEXT_STEP: Any = AutoresetMode.NEXT_STEP
    _SAME_STEP: Any = AutoresetMode.SAME_STEP
except ImportError:  # pragma: no cover - gymnasium 1.0
    _NEXT_STEP, _SAME_STEP = "NextStep", "SameStep"

# Info keys reported for every sub-environment that stepped (masked out where it was reset).
_STEP_KEYS = (
    "reward_invariance",
    "reward_friction",
    "reward_thrust",
    "reward_step",
    "stance_force",
    "rear_force",
    "rear_contact",
    "min_friction_margin",
    "min_stance_normal",
    "push",
    "window_end",
    "invariance_error",
    "gait_steps",
    "step_completed",
    "time",
    "thrust",
)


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
    - ``reset(seed=s)`` seeds sub-env ``i`` with ``s + i`` (a list of seeds is also accepted), so it
      reproduces the single env reset with ``seed=s + i`` bit for bit, autoresets included (they
      match the single env's ``reset()`` without a seed).
    - ``info`` holds one array per key of the single env's info with the Gymnasium ``_key`` masks
      (False for sub-envs reset in this step); ``termination_reason`` is an object array of
      strings, masked by ``terminated``.
    - ``num_envs`` is at most ``thruster_biped._core.MAX_NUM_ENVS`` (65536, about 6.5 kB of state
      per sub-env); more, or a non-integer, raises ``InvalidParameterError``.
    """

    metadata: dict[str, Any] = {"render_modes": [], "autoreset_mode": _NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        render_mode: str | None = None,
        action_mode: str = "thrust",
        autoreset_mode: Any = _NEXT_STEP,
        **kwargs: Any,
    ) -> None:
        check_keywords(action_mode, render_mode, kwargs)
        modes = {str(_NEXT_STEP): _NEXT_STEP, str(_SAME_STEP): _SAME_STEP, "NextStep": _NEXT_STEP, "SameStep": _SAME_STEP}
        if str(autoreset_mode) not in modes:
            raise InvalidParameterError(f"autoreset_mode={autoreset_mode!r} is not supported; valid: NEXT_STEP, SAME_STEP")
        self.autoreset_mode = modes[str(autoreset_mode)]
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        if render_mode is not None:
            raise InvalidParameterError("the native vector env does not render; render a single ThrusterBiped-v0 env")
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or not 1 <= num_envs <= _core.MAX_NUM_ENVS:
            raise InvalidParameterError(f"num_envs must be an integer in [1, {_core.MAX_NUM_ENVS}], got {num_envs!r}")
        self.num_envs = int(num_envs)
        self._sim = _core.VecSimulator(self.num_envs, action_mode=action_mode, **kwargs)
        self._spec = self._sim.spec()
        self.single_observation_space, self.single_action_space = spaces_from_spec(self._spec)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = render_mode
        self.action_mode = action_mode
        self.config: dict[str, Any] = dict(self._spec["config"])
        self.obs_names: list[str] = list(self._spec["obs_names"])
        self._seeded = False

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        check_reset_options(options)
        for s in seed if isinstance(seed, (list, tuple)) else [seed]:
            check_seed(s)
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
        return obs, {}

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        # Non-finite rows are refused by the core, except those of sub-envs about to autoreset.
        a = as_real_array(actions, self.action_space.shape, "actions")
        obs, rewards, terminated, truncated, raw = self._sim.step(a)
        stepped = ~raw["reset_mask"]
        info: dict[str, Any] = {}
        for key in _STEP_KEYS:
            info[key] = raw[key]
            info["_" + key] = stepped.copy()
        info["termination_reason"] = np.array(raw["termination_reason"], dtype=object)
        info["_termination_reason"] = terminated.copy()
        if self.autoreset_mode == _SAME_STEP:
            done = terminated | truncated
            if done.any():
                final_obs = np.full(self.num_envs, None, dtype=object)
                for i in np.flatnonzero(done):
                    final_obs[i] = obs[i].copy()
                final_info: dict[str, Any] = {}
                for key, value in info.items():
                    if not key.startswith("_"):
                        final_info[key] = value.copy()
                        final_info["_" + key] = done & info["_" + key]
                info["final_obs"], info["_final_obs"] = final_obs, done.copy()
                info["final_info"], info["_final_info"] = final_info, done.copy()
                obs = self._sim.reset_where(done)
        return obs, rewards, terminated, truncated, info

    def nmpc_actions(self) -> tuple[np.ndarray, dict[str, Any]]:
        """The reference NMPC's actions for every sub-env, computed in Rust in parallel.

        Returns ``(actions, info)``, ``actions`` of shape ``(num_envs, act_dim)``; ``info`` has the
        arrays ``nmpc_fallback``, ``nmpc_solve_time`` [s] and ``nmpc_status``. Sub-envs waiting for
        their autoreset get zeros (the next step ignores their action).
        """
        actions, info = self._sim.nmpc_actions()
        info["nmpc_status"] = np.array(info["nmpc_status"], dtype=object)
        return actions.astype(np.float32), info

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release: the Rust state is freed with the object."""
