"""Gymnasium environment of the thruster-assisted planar three-link biped.

Importing the package registers ``ThrusterBiped-v0``::

    import gymnasium as gym
    import thruster_biped  # noqa: F401

    env = gym.make("ThrusterBiped-v0")
    envs = gym.make_vec("ThrusterBiped-v0", num_envs=8)  # native Rust vector env

``thruster_biped.NmpcPolicy(env)`` is the reference NMPC baseline with Stable-Baselines3's
``predict`` signature (its options ``thruster_biped.NmpcOptions``); ``thruster_biped.Residual``
and ``thruster_biped.Shield`` are the env's ``residual`` option (``thruster_biped.upgrade_env_kwargs``
turns the flat ``residual_*`` keywords of old run files into it);
``thruster_biped.ExportedPolicy.from_sb3(model, vecnormalize)`` is a
trained policy's deployable form (its network evaluated natively, no torch).

``thruster_biped.viewer.write_html(path, {"name": episode, ...})`` writes recorded episodes
(``env.unwrapped.trajectory()`` with ``record_trajectory=True``, the vector env's
``trajectory(i)``, ``thruster_biped.model.simulate_walk``) as one self-contained HTML page that
animates them side by side with synchronised plots of the thrust, hip torques, friction use,
normal force, window-end invariance error and step speed, and the impacts, windows, pushes and
termination on the time axis (docs/viewer.md).

Every error raised by the package derives from :class:`ThrusterBipedError`; bad parameters,
actions and seeds raise :class:`InvalidParameterError`, which is also a ``ValueError``.
"""

from __future__ import annotations

import gymnasium as gym

from thruster_biped._core import (
    InternalError,
    InvalidParameterError,
    NumericalError,
    SimulationStateError,
    ThrusterBipedError,
    default_config,
)
from thruster_biped._core import __version__ as __version__
from thruster_biped.env import ACTION_MODES, ThrusterBipedEnv
from thruster_biped.options import NmpcOptions, Residual, Shield, upgrade_env_kwargs
from thruster_biped.policies import DefaultLawPolicy, ExportedPolicy, NmpcPolicy, ZeroThrustPolicy
from thruster_biped.vector_env import ThrusterBipedVectorEnv

ENV_ID = "ThrusterBiped-v0"

__all__ = [
    "ACTION_MODES",
    "DefaultLawPolicy",
    "ENV_ID",
    "ExportedPolicy",
    "InternalError",
    "InvalidParameterError",
    "NmpcOptions",
    "NmpcPolicy",
    "NumericalError",
    "Residual",
    "Shield",
    "SimulationStateError",
    "ThrusterBipedEnv",
    "ThrusterBipedError",
    "ThrusterBipedVectorEnv",
    "ZeroThrustPolicy",
    "default_config",
    "upgrade_env_kwargs",
]

if ENV_ID not in gym.registry:
    gym.register(
        id=ENV_ID,
        entry_point="thruster_biped.env:ThrusterBipedEnv",
        vector_entry_point="thruster_biped.vector_env:ThrusterBipedVectorEnv",
    )
