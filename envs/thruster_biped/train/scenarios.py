"""Named evaluation and training conditions: each scenario is a list of points, each point a set
of env keywords (a plain scenario has one point, a sweep several along one axis).

The benchmark runs them (``train/benchmark.py --scenario NAME``, ``--scenario all``) and draws a
success curve for every sweep; train/train.py takes one for robust training
(``--scenario mismatch``). Under model mismatch the model-based controllers (the NMPC, the default
thrust law, the reference of residual actions) work from the nominal model: the env's default,
see ``NmpcPolicy(env, model=...)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Point:
    """One condition: its value on the scenario's axis and the env keywords that make it."""

    value: float
    env_kwargs: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    #: Name and unit of the swept quantity ("" for a plain scenario).
    axis: str
    points: tuple[Point, ...]


def _sweep(name: str, description: str, axis: str, values: list[float], make: Any) -> Scenario:
    return Scenario(name, description, axis, tuple(Point(v, make(v)) for v in values))


#: Every scenario, by name.
SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in [
        Scenario("nominal", "nominal model, reset noise 0.05", "", (Point(0.0, {}),)),
        _sweep("pushes", "a horizontal push on the hip in every single support, U(-1, 1) times the impulse, at a phase "
               "in [0.2, 0.8]", "push impulse [N s]", [0.01, 0.02, 0.03, 0.04, 0.05, 0.06],
               lambda v: {"push_probability": 1.0, "push_impulse": v}),
        Scenario("mismatch", "plant drawn per episode: masses x(1 +- 0.2), lengths x(1 +- 0.1), friction x(1 +- 0.2), "
                 "thrust limit x(1 +- 0.3); controllers on the nominal model", "", (Point(0.0, {
                     "randomize_masses": 0.2, "randomize_lengths": 0.1, "randomize_friction": 0.2,
                     "randomize_thrust_limit": 0.3}),)),
        _sweep("mismatch-scale", "the mismatch scenario's plant ranges times s (masses +-0.2 s, lengths +-0.1 s, thrust "
               "limit +-min(0.3 s, 0.45); friction +-0.2, its own sweep below); controllers on the nominal model",
               "mismatch scale s", [1.0, 1.5, 2.0], lambda v: {
                   "randomize_masses": 0.2 * v, "randomize_lengths": 0.1 * v, "randomize_friction": 0.2,
                   "randomize_thrust_limit": min(0.3 * v, 0.45)}),
        _sweep("masses", "every point mass x(1 + r U(-1, 1)) per episode; controllers on the nominal model",
               "mass mismatch r", [0.1, 0.2, 0.3, 0.4], lambda v: {"randomize_masses": v}),
        _sweep("friction", "a lower ground friction coefficient mu (nominal 0.3)", "friction coefficient mu",
               [0.3, 0.27, 0.24, 0.21, 0.18], lambda v: {"friction": v}),
        _sweep("fig9", "the paper's Fig. 9 presets on the single-support torque (moderate, conservative)",
               "single-support torque limit [N m]", [0.85, 0.75], lambda v: {"single_support_torque_limit": v}),
        Scenario("noise", "Gaussian sensor noise, 0.005 rad on the angles and 0.05 rad/s on the velocities", "",
                 (Point(0.0, {"observation_noise_scale": 0.005}),)),
        Scenario("delay", "each action applied one control interval (2 ms) late", "", (Point(0.0, {"action_delay": 1}),)),
        _sweep("strong-pushes", "as pushes, beyond the window-only controllers' reach (for thrust through the whole "
               "gait)", "push impulse [N s]", [0.06, 0.08, 0.10, 0.12],
               lambda v: {"push_probability": 1.0, "push_impulse": v}),
    ]
}

_MISMATCH: dict[str, Any] = dict(SCENARIOS["mismatch"].points[0].env_kwargs)

#: Conditions a policy trains under (``train.py --scenario``). The earlier recipes tried for the
#: pair robot (docs/notebook.md) are not kept: every one here is run by a command of the repository
#: (train.py's default, scripts/main-job.sh, scripts/reproduce.sh) or is a plain building block.
TRAINING: dict[str, dict[str, Any]] = {
    "nominal": {},
    "mismatch": _MISMATCH,
    "pushes": {"push_probability": 1.0, "push_impulse": 0.03},
    # The noise scenario's sensing: a distillation whose student reads noisy observations while
    # its expert labels the simulator's state (train/distill.py --scenario noise).
    "noise": dict(SCENARIOS["noise"].points[0].env_kwargs),
    # The paper's robot's robust policy: the mismatch scenario's plants and pushes of up to 0.03 N s.
    "robust": {**_MISMATCH, "push_probability": 1.0, "push_impulse": 0.03},
    # The gait-thrust policy's: pushes of up to twice the window-only full NMPC's 90 % level.
    "hard-pushes": {"push_probability": 1.0, "push_impulse": 0.04},
    # The pair robot's gait-thrust network, distilled and fine-tuned: pushes of up to 0.10 N s,
    # within the benchmark's strong pushes (docs/notebook.md, "The pair robot's gait thrust").
    "strong-pushes": {"push_probability": 1.0, "push_impulse": 0.10},
    # The pair robot's robust policy: the mismatch scenario's plants, pushes of up to 0.06 N s in
    # every env, and groups of envs (TRAINING_GROUPS) with pushes of up to 0.12 N s, a ground of
    # friction 0.26 that the controllers know, and single-support torque limits of 0.8 and 0.7 N m.
    "robust-gait-strong-pushes": {**_MISMATCH, "push_probability": 1.0, "push_impulse": 0.06},
}


#: Training scenarios whose sub-environments differ in a keyword that one env batch shares (the
#: model's, known to every controller): equal groups of the training envs, each with the
#: scenario's keywords updated by its group's (train.py steps them as one ``GroupedVecEnv``).
TRAINING_GROUPS: dict[str, tuple[dict[str, Any], ...]] = {
    "robust-gait-strong-pushes": (*({"friction": 0.3},) * 2, {"friction": 0.3, "push_impulse": 0.12},
                                  *({"friction": 0.26},) * 3, {"friction": 0.3, "single_support_torque_limit": 0.8},
                                  {"friction": 0.3, "single_support_torque_limit": 0.7}),
}


def scenario(name: str) -> Scenario:
    try:
        return SCENARIOS[name]
    except KeyError:
        raise SystemExit(f"unknown scenario {name!r}; valid: {', '.join(SCENARIOS)}, all") from None
