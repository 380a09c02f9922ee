"""The model itself, for researchers: equations of motion, contact Jacobians and forces, the
impact map, the gait and simulated walks, all as numpy arrays, on the default system (the
paper's parameters, the shipped gait, the ERG on; ``simulate_walk(..., thrusters=...)`` takes
the env's thruster sets). Conventions and equations: docs/MODEL.md.

Coordinates: floating ``qe = (q1, q2, q3, x_hip, y_hip)`` [rad, m]; pinned ``q = (q1, q2, q3)``.
``q1`` is the absolute stance-leg angle (clockwise from vertical, hip ahead of the stance foot
positive), ``q2`` the swing leg relative to the stance leg, ``q3`` the torso relative to the swing
leg.

    from thruster_biped import model
    walk = model.simulate_walk(10)                  # default thrust law, 10 gait steps
    walk["qe"].shape, walk["events"][:3]
    model.mass_matrix(walk["qe"][0])                # D_e(q_e), 5x5

Limits: every entry of a state, velocity or force given to these functions must be finite with
magnitude <= ``MODEL_INPUT_BOUND`` (1e6, SI units; larger ones overflow the dynamics), the gait
phase ``theta`` in [0, 1]; otherwise ``InvalidParameterError``. ``simulate_walk`` records every
integration step (about 160 per gait step, 60 kB): at most ``MAX_RECORDED_WALK_STEPS`` (10,000)
gait steps, or ``MAX_WALK_STEPS`` (1,000,000) with ``record=False``, which returns only
``completed_steps``, ``termination_reason`` and the final ``final_time``, ``final_qe``,
``final_qde``. Ctrl-C interrupts a walk between gait steps (``KeyboardInterrupt``).
"""

from __future__ import annotations

from typing import Any

from thruster_biped import _core
from thruster_biped._core import (
    MAX_RECORDED_WALK_STEPS,
    MAX_WALK_STEPS,
    MODEL_INPUT_BOUND,
    bias_forces,
    contact_jacobian,
    gait,
    ground_forces,
    impact_map,
    mass_matrix,
    pinned_model,
)

__all__ = [
    "MAX_RECORDED_WALK_STEPS",
    "MAX_WALK_STEPS",
    "MODEL_INPUT_BOUND",
    "bias_forces",
    "contact_jacobian",
    "gait",
    "ground_forces",
    "impact_map",
    "mass_matrix",
    "pinned_model",
    "simulate_walk",
]


def simulate_walk(
    steps: int,
    thrust_law: str | float | None = None,
    seed: int | None = None,
    noise: float = 0.0,
    torque_limit: float | None = None,
    single_support_torque_limit: float | None = None,
    record: bool = True,
    thrusters: Any = None,
) -> dict[str, Any]:
    """Runs the hybrid simulator for ``steps`` gait steps from the nominal start (perturbed by
    ``noise`` with ``seed``) under a DS thrust law: ``"recovery"`` (default), ``"nmpc"`` (the
    reference NMPC, thrust channels), ``"zero"`` or a constant thrust [N]. ``torque_limit`` [N m]
    replaces the actuator's hip-torque limit, which holds both phases (default 5.0);
    ``single_support_torque_limit`` [N m] limits the single-support controller and its ERG only
    (default: none beyond the actuator's), the way the paper's Fig. 9 presets do (5.0, 0.85,
    0.75). Returns every integration step as numpy arrays plus the events and the termination
    reason; with ``record=False`` only ``completed_steps``, ``termination_reason`` and the final
    ``final_time``, ``final_qe``, ``final_qde`` (those three are in the recorded result too).
    ``steps`` is at most ``MAX_RECORDED_WALK_STEPS`` recorded, ``MAX_WALK_STEPS`` without; Ctrl-C
    interrupts the walk between gait steps. ``thrusters`` takes the env's keyword of that name (a
    preset or a list of thruster dicts; default the paper's one); a constant thrust then applies
    to each thruster."""
    robot = {"torque_limit": torque_limit, "single_support_torque_limit": single_support_torque_limit,
             "thrusters": thrusters}
    return _core.simulate_walk(steps, thrust_law, seed, noise, record, robot)
