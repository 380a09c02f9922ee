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
        _sweep("strong-pushes", "as pushes, beyond the window-only controllers' reach (thrust through the whole gait, "
               "issue 15)", "push impulse [N s]", [0.06, 0.08, 0.10, 0.12],
               lambda v: {"push_probability": 1.0, "push_impulse": v}),
    ]
}

_ROBUST_GAIT: dict[str, Any] = {**SCENARIOS["mismatch"].points[0].env_kwargs, "push_probability": 1.0, "push_impulse": 0.04}

#: Conditions a robust policy trains under (``train.py --scenario``): the benchmark's hardest
#: plain scenarios, merged.
TRAINING: dict[str, dict[str, Any]] = {
    "nominal": {},
    "mismatch": dict(SCENARIOS["mismatch"].points[0].env_kwargs),
    "pushes": {"push_probability": 1.0, "push_impulse": 0.03},
    "robust": {**SCENARIOS["mismatch"].points[0].env_kwargs, "push_probability": 1.0, "push_impulse": 0.03},
    # The gait-thrust policy's (issue 15): pushes twice the window-only full NMPC's 90 % level.
    "hard-pushes": {"push_probability": 1.0, "push_impulse": 0.04},
    # The robust gait-thrust policy's: the mismatch of "robust" and the pushes of "hard-pushes".
    "robust-gait": _ROBUST_GAIT,
    # ... and with the ground's friction, which the controllers know, lower in half of the envs
    # (TRAINING_GROUPS): the residual policy around the stance guard meets the guard as it acts on a
    # lower-friction ground (the benchmark's friction sweep), not only the plant's friction mismatch.
    "robust-gait-friction": _ROBUST_GAIT,
    # ... and a quarter of the envs each with a single-support torque limit of 0.8 and 0.7 N m
    # (TRAINING_GROUPS), between and below the Fig. 9 presets, not on them (tried: it walks the
    # presets and loses the pushes, docs/benchmarks.md).
    "robust-gait-friction-limits": _ROBUST_GAIT,
    # ... with an eighth of the envs each at those torque limits, a quarter in all, and the friction
    # groups on three eighths each: the main job's pair seeds up to 2026-12-24 (docs/benchmarks.md).
    "robust-gait-friction-rare-limits": _ROBUST_GAIT,
    # ... with pushes of up to 0.06 N s in every env and up to 0.12 N s in an eighth of them, the
    # strong-pushes scenario's largest (TRAINING_GROUPS): the main job's pair seeds (tried: up to
    # 0.06 or 0.08 N s everywhere without the strong eighth, `--env push_impulse=0.06` on
    # robust-gait-friction-rare-limits; docs/benchmarks.md).
    "robust-gait-strong-pushes": {**_ROBUST_GAIT, "push_impulse": 0.06},
    # ... and with sensor noise (tried: it walks the noise and loses the pushes, docs/benchmarks.md).
    "robust-gait-noise": {**_ROBUST_GAIT, **SCENARIOS["noise"].points[0].env_kwargs},
}


#: Training scenarios whose sub-environments differ in a keyword that one env batch shares (the
#: model's, known to every controller): equal groups of the training envs, each with the
#: scenario's keywords updated by its group's (train.py steps them as one ``GroupedVecEnv``).
TRAINING_GROUPS: dict[str, tuple[dict[str, Any], ...]] = {
    "robust-gait-friction": ({"friction": 0.3}, {"friction": 0.26}),
    "robust-gait-friction-limits": ({"friction": 0.3}, {"friction": 0.26}, {"friction": 0.3, "single_support_torque_limit": 0.8},
                                    {"friction": 0.3, "single_support_torque_limit": 0.7}),
    "robust-gait-friction-rare-limits": (*({"friction": 0.3},) * 3, *({"friction": 0.26},) * 3,
                                         {"friction": 0.3, "single_support_torque_limit": 0.8},
                                         {"friction": 0.3, "single_support_torque_limit": 0.7}),
    "robust-gait-strong-pushes": (*({"friction": 0.3},) * 2, {"friction": 0.3, "push_impulse": 0.12},
                                  *({"friction": 0.26},) * 3, {"friction": 0.3, "single_support_torque_limit": 0.8},
                                  {"friction": 0.3, "single_support_torque_limit": 0.7}),
}


def scenario(name: str) -> Scenario:
    try:
        return SCENARIOS[name]
    except KeyError:
        raise SystemExit(f"unknown scenario {name!r}; valid: {', '.join(SCENARIOS)}, all") from None
