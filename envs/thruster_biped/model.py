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
    simulate_walk,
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
