"""Baseline policies with the Stable-Baselines3 ``predict`` interface."""

from __future__ import annotations

from typing import Any

import numpy as np

from thruster_biped._core import InvalidParameterError
from thruster_biped.env import ThrusterBipedEnv
from thruster_biped.vector_env import ThrusterBipedVectorEnv


def _bind(env: Any, name: str) -> tuple[Any, bool]:
    base = getattr(env, "unwrapped", env)
    if hasattr(base, "venv") and isinstance(getattr(base, "venv"), ThrusterBipedVectorEnv):
        base = base.venv  # thruster_biped.sb3.ThrusterBipedVecEnv
    if not isinstance(base, (ThrusterBipedEnv, ThrusterBipedVectorEnv)):
        raise InvalidParameterError(f"{name} needs a ThrusterBiped-v0 env or its native vector env, got {type(env).__name__}")
    return base, isinstance(base, ThrusterBipedVectorEnv)


class DefaultLawPolicy:
    """The default DS thrust law (the constant thrust per window that returns the nominal stance
    velocity at the window's end, docs/MODEL.md §10) with SB3's ``predict``; bound to its env like
    :class:`NmpcPolicy` (thrust-only mode)."""

    def __init__(self, env: Any) -> None:
        self.env, self.vectorized = _bind(env, "DefaultLawPolicy")

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        if self.vectorized:
            return self.env._sim.default_law_actions().astype(np.float32), None
        action = self.env._sim.default_law_action().astype(np.float32)
        return (action[None, :] if np.asarray(observation).ndim == 2 else action), None


class ZeroThrustPolicy:
    """Thrusters off (action -1 on every thruster channel): the gait must fail within a few steps."""

    def __init__(self, env: Any) -> None:
        self.env, self.vectorized = _bind(env, "ZeroThrustPolicy")
        self.shape = self.env.single_action_space.shape if self.vectorized else self.env.action_space.shape

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        obs = np.asarray(observation)
        batch = obs.shape[:-1]
        return np.full((*batch, *self.shape), -1.0, np.float32), None


class NmpcPolicy:
    """The reference NMPC of the DS window (Rust, QP by Clarabel) as a policy.

    ``predict(obs, state=None, episode_start=None, deterministic=True)`` has SB3's signature and
    returns ``(actions, None)``, so it drops in wherever a learned policy does. The NMPC needs the
    full simulator state, not the observation, so the policy is bound to the env it controls
    (a :class:`ThrusterBipedEnv`, possibly wrapped, or the native :class:`ThrusterBipedVectorEnv`);
    ``obs`` is used only to check that it belongs to that env's current step. For a vector env
    every sub-env's action is computed inside Rust in one parallel call. The solver report of the
    last call (fallbacks, status, solve times) is in :attr:`last_info`.
    """

    def __init__(self, env: Any) -> None:
        self.env, self.vectorized = _bind(env, "NmpcPolicy")
        #: Solver report of the last :meth:`predict`.
        self.last_info: dict[str, Any] = {}

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        obs = np.asarray(observation)
        if self.vectorized:
            actions, info = self.env.nmpc_actions()
            if obs.shape[0] != actions.shape[0]:
                raise InvalidParameterError(
                    f"observation batch of {obs.shape[0]} does not match the env's {actions.shape[0]} sub-envs"
                )
            self.last_info = info
            return actions, None
        action, info = self.env.nmpc_action()
        self.last_info = info
        return (action[None, :] if obs.ndim == 2 else action), None
