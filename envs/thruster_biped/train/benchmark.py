"""Benchmark DS policies on the same held-out seeds: learned checkpoints, the NMPC, the default
thrust law and zero thrust.

    python train/benchmark.py --policies runs/ppo/final_model.zip nmpc default zero --seeds 50 --gait-steps 20
    python train/benchmark.py --policy-file policies.yaml --seeds 50   # specs from a file (policy_spec.py)

Per policy, over one episode per seed (sub-env ``i`` seeded ``seed_base + i``, reset noise 0.05):
success rate (episodes that reach ``--gait-steps`` gait steps) and the failures by termination
reason (``controller_unavailable``: a baseline that cannot be built for the scenario's plant,
such as the across-impact NMPC where the window-only one cannot walk from the nominal start to
find the periodic orbit); mean and 95th percentile of the window-end invariance error (docs/MODEL.md §9, rad) and
the means of its two parts, the output part ``sqrt(|y|^2 + (0.1 s |y'|)^2)`` [rad] and the
phase-velocity error ``|q1' - q1'_nominal|`` [rad/s]; the walking speed (mean hip speed of the
completed gait steps) [m/s] and its error against the nominal gait's (the env's
``nominal_speed``); the cost of transport (hip-motor work plus thrust energy over weight times
distance, and each part, docs/MODEL.md §15); the minimum friction margin [N]; the fraction of windows with a
violation (friction margin < 0 or stance normal force <= 0 anywhere in the window, or a window
that ended the episode); thrust impulse per completed gait step [N s]; and decision latency: per
action in the batched rollout (``ms/action``: the predict call for all seeds divided by their
number) and for one call with one observation of a single env (``ms/call``, the median of 100).
A policy that never ends a window gets blank (NaN in the JSON: null) error and speed entries. A checkpoint is deployed as :class:`thruster_biped.ExportedPolicy` (its network evaluated
natively; its actions equal SB3's ``predict`` to float32 rounding, checked at load). Prints a table,
writes ``results.json``, ``results.csv`` and ``benchmark.png`` into ``--out``.

Policies are named as train/ names them (:mod:`thruster_biped.train.policy_spec`): a registered
baseline (``nmpc``, ``nmpc-full``, ``nmpc-impact``, ``nmpc-full-impact``, ``default``, ``zero``
and the pair robot's), a base name with options after a colon
(``nmpc-full:thrusters=pair,thrust_phases=gait,single_support=off``), a spec of a YAML or JSON
file (``--policy-file``), or the path of an SB3 ``.zip`` (PPO or SAC; its VecNormalize statistics next to it, and
the env keywords it was trained with in the ``run.json`` of its run folder, written by
train/train.py: residual actions, action mode). An RL Zoo model (``python -m rl_zoo3.train ...
--conf-file train/hyperparams/ppo.yml``) is read from its run folder the same way:
``logs/ppo/ThrusterBiped-v0_1/ThrusterBiped-v0.zip`` (or ``best_model.zip``) with the
``vecnormalize.pkl`` and the ``config.yml`` (its ``env_kwargs``) of ``ThrusterBiped-v0/`` beside it.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import pickle
import sys
import time
import zipfile
from collections import Counter
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

import thruster_biped
from thruster_biped import DefaultLawPolicy, ExportedPolicy, InvalidParameterError, NmpcOptions, NmpcPolicy, ZeroThrustPolicy

from thruster_biped.train.policy_spec import PolicySpec, PolicySpecError, parse_policy, policy_specs, short_name
from thruster_biped.train.scenarios import SCENARIOS, Scenario, scenario

DT = 0.002  # one env step (DS control interval) [s]
#: Relative noise on the initial joint velocities of every benchmark episode.
RESET_NOISE = 0.05
#: The first of the benchmark's held-out seeds (episode ``i`` starts on seed ``HELD_OUT_SEED_BASE + i``).
HELD_OUT_SEED_BASE = 10_000


@dataclass
class Result:
    policy: str
    episodes: int
    success_rate: float
    mean_invariance: float
    p95_invariance: float
    mean_output_error: float
    mean_phase_velocity_error: float
    speed: float
    speed_error: float
    cost_of_transport: float
    cot_hip: float
    cot_thrust: float
    min_friction_margin: float
    violation_fraction: float
    thrust_impulse_per_step: float
    latency_ms: float
    latency_single_ms: float
    failures: dict[str, int] = field(default_factory=dict)
    scenario: str = "nominal"
    value: float = 0.0
    #: Fraction of the steps in which the residual shield (``residual.shield``) applied the
    #: reference's input (the stance guard's thrust, the NMPC's in the window) in place of the
    #: policy's correction (0 without a shield).
    shielded_fraction: float = 0.0
    #: The episodes' seeds are ``seed_base + i``; ``episode_success[i]`` is episode ``i``'s outcome.
    #: Every policy of one benchmark meets the same plants and starts on the same seed (the
    #: domain-randomisation draws and the reset noise come from the seed alone), so two policies'
    #: outcomes pair up episode by episode (train/select_policy.py's paired counts).
    seed_base: int = 10_000
    episode_success: list[bool] = field(default_factory=list)


class LearnedPolicy:
    """An SB3 checkpoint with its observation normalisation, deployed as an
    :class:`thruster_biped.ExportedPolicy` (its network evaluated natively, checked against SB3's
    ``predict`` when loaded); ``sb3_predict`` is SB3's own path, for comparison."""

    def __init__(self, path: Path) -> None:
        from stable_baselines3 import PPO, SAC

        with zipfile.ZipFile(path) as z:
            data = json.loads(z.read("data"))
        algo = SAC if "SAC" in json.dumps(data.get("policy_class", "")) else PPO
        self.model = algo.load(path, device="cpu")
        stats = learned_vecnormalize_path(path)
        self.normalizer = pickle.loads(stats.read_bytes()) if stats.exists() else None
        self.action_dim = self.model.action_space.shape[0]
        self.env_kwargs = run_env_kwargs(path, self.action_dim)
        self.exported = ExportedPolicy.from_sb3(self.model, self.normalizer)
        self.predict = self.exported.predict  # SB3's predict signature, without a wrapper call

    def sb3_predict(self, obs: np.ndarray, deterministic: bool = True):
        if self.normalizer is not None:
            obs = self.normalizer.normalize_obs(obs)
        return self.model.predict(obs, deterministic=deterministic)


#: The env keywords of a learned policy's channels and their encoding (the evaluation conditions are
#: the benchmark's own).
CHANNEL_KEYWORDS = ("action_mode", "residual", "action_delay", "thrusters", "thrust_phases")


def run_env_kwargs(path: Path, action_dim: int) -> dict[str, Any]:
    """The env keywords a checkpoint was trained with: ``env_kwargs`` of the ``run.json`` in its
    folder or the one above (checkpoints/), or of an RL Zoo run's ``config.yml`` (the flat
    ``residual_*`` keywords of older runs upgraded to the ``residual`` option,
    :func:`thruster_biped.upgrade_env_kwargs`); without either, absolute actions in the mode its
    action size implies (one thruster)."""
    for folder in (path.parent, path.parent.parent):
        run = folder / "run.json"
        if run.exists():
            kwargs = json.loads(run.read_text()).get("env_kwargs")
            if kwargs is not None:
                return {k: v for k, v in thruster_biped.upgrade_env_kwargs(kwargs).items() if k in CHANNEL_KEYWORDS}
    params = rl_zoo_params(path)
    if params is not None:
        kwargs = rl_zoo_config(params / "config.yml").get("env_kwargs") or {}
        return {k: v for k, v in thruster_biped.upgrade_env_kwargs(kwargs).items() if k in CHANNEL_KEYWORDS}
    return {"action_mode": "full" if action_dim == 3 else "thrust"}


def rl_zoo_params(path: Path) -> Path | None:
    """The parameter folder of the RL Zoo run a model belongs to, ``<run>/ThrusterBiped-v0/``
    (``config.yml``, ``vecnormalize.pkl``), beside ``<run>/ThrusterBiped-v0.zip``, ``best_model.zip``
    and the ``rl_model_<n>_steps.zip`` checkpoints; None for other models."""
    folder = path.parent / thruster_biped.ENV_ID
    return folder if (folder / "config.yml").is_file() else None


def rl_zoo_config(path: Path) -> dict[str, Any]:
    """RL Zoo's saved hyperparameters (``config.yml``, an ``OrderedDict`` in YAML's Python tag),
    read without YAML's unsafe loader."""
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    Loader.add_constructor(
        "tag:yaml.org,2002:python/object/apply:collections.OrderedDict",
        lambda loader, node: dict(loader.construct_sequence(node.value[0], deep=True)),
    )
    return yaml.load(path.read_text(), Loader=Loader)


def learned_vecnormalize_path(path: Path) -> Path:
    """The VecNormalize statistics of a model: train.py's beside it (see ``vecnormalize_path``) or,
    for an RL Zoo model, its run's ``ThrusterBiped-v0/vecnormalize.pkl`` (RL Zoo saves the final
    statistics there; its checkpoints have none of their own, so they get those too)."""
    from thruster_biped.train.training import vecnormalize_path

    own = vecnormalize_path(path)
    params = rl_zoo_params(path)
    if not own.exists() and params is not None and (params / "vecnormalize.pkl").exists():
        return params / "vecnormalize.pkl"
    return own


class ZeroCorrectionPolicy:
    """A zero residual action: the reference of a residual env, as its own controller."""

    def __init__(self, envs: Any) -> None:
        self.shape = envs.action_space.shape

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        return np.zeros((*np.shape(obs)[:-1], self.shape[-1]), np.float32), None


def make_policy(policy: str | PolicySpec, envs: Any) -> Any:
    """The controller a policy name or spec stands for, bound to ``envs`` (an env made with its
    ``policy_env_kwargs``): an NMPC with the spec's options (:class:`thruster_biped.NmpcOptions`),
    the default law (a zero correction in a residual env), zero thrust, or a learned checkpoint."""
    spec = parse_policy(policy)
    if spec.kind == "learned":
        return LearnedPolicy(spec.path)
    if spec.kind == "nmpc":
        return NmpcPolicy(envs, options=NmpcOptions(**spec.options))
    if spec.kind == "default":
        return ZeroCorrectionPolicy(envs) if envs.unwrapped.config["residual"] is not None else DefaultLawPolicy(envs)
    return ZeroThrustPolicy(envs)


def policy_env_kwargs(policy: str | PolicySpec) -> dict[str, Any]:
    """The env keywords of the channels a policy drives (a learned policy's from its run, a
    baseline's from its spec)."""
    spec = parse_policy(policy)
    if spec.kind == "learned":
        return LearnedPolicy(spec.path).env_kwargs
    return dict(spec.env_kwargs)


def single_call_latency(name: str | PolicySpec, seed: int, calls: int = 100,
                        policy_factory: Callable[[Any], Any] | None = None, env_kwargs: dict[str, Any] | None = None) -> float:
    """Median time [s] of one ``predict`` for one observation of a single env (the episode's
    first ``calls`` decisions; episodes that end are reset)."""
    env = thruster_biped.ThrusterBipedEnv(reset_noise_scale=RESET_NOISE, **(env_kwargs or {}), **policy_env_kwargs(name))
    policy = policy_factory(env) if policy_factory else make_policy(name, env)
    obs, _ = env.reset(seed=seed)
    times = []
    for _ in range(calls):
        t0 = time.perf_counter()
        action, _ = policy.predict(obs, deterministic=True)
        times.append(time.perf_counter() - t0)
        obs, _, terminated, truncated, _ = env.step(np.asarray(action, np.float32).reshape(env.action_space.shape))
        if terminated or truncated:
            obs, _ = env.reset()
    return float(np.median(times))


def evaluate(name: str | PolicySpec, seeds: int, gait_steps: int, seed_base: int = HELD_OUT_SEED_BASE,
             policy_factory: Callable[[Any], Any] | None = None, env_kwargs: dict[str, Any] | None = None,
             time_single_call: bool = True, scenario: str = "nominal", value: float = 0.0) -> Result:
    """One episode per seed of the policy ``name`` (a name or a spec; or built by
    ``policy_factory``), in the env made with ``env_kwargs`` (a scenario's conditions) and the
    policy's own channels. ``time_single_call=False`` skips the single-call timing (NaN)."""
    spec = parse_policy(name)
    envs = thruster_biped.ThrusterBipedVectorEnv(
        num_envs=seeds, max_gait_steps=gait_steps, reset_noise_scale=RESET_NOISE, **(env_kwargs or {}), **policy_env_kwargs(spec)
    )
    weight, nominal_speed = envs.robot_weight, envs.nominal_speed
    policy = policy_factory(envs) if policy_factory else make_policy(spec, envs)
    obs, _ = envs.reset(seed=seed_base)
    active = np.ones(seeds, bool)
    success = np.zeros(seeds, bool)
    completed = np.zeros(seeds)
    impulse = np.zeros(seeds)
    window_bad = np.zeros(seeds, bool)
    windows = violating = 0
    steps = shielded_steps = 0
    min_margin = np.inf
    errors: list[float] = []
    output_errors: list[float] = []
    phase_errors: list[float] = []
    speeds: list[float] = []
    hip_work = thrust_energy = distance = 0.0
    failures: Counter[str] = Counter()
    latency = []
    while active.any():
        t0 = time.perf_counter()
        try:
            actions, _ = policy.predict(obs, deterministic=True)
        except InvalidParameterError as e:
            # A controller that cannot be built for this plant (the across-impact NMPC needs the
            # window-only one to walk from the nominal start): every running episode fails with it.
            print(f"{spec.name}: {e}", file=sys.stderr)
            failures["controller_unavailable"] += int(active.sum())
            break
        latency.append((time.perf_counter() - t0) / seeds)
        in_window = obs[:, 6] > 0  # time left in the window; 0 in single support (thrust_phases="gait")
        obs, _, terminated, truncated, info = envs.step(np.asarray(actions, np.float32))
        a = active.copy()
        steps += int(a.sum())
        shielded_steps += int((a & info["shielded"]).sum())
        min_margin = min(min_margin, float(info["min_friction_margin"][a].min()))
        window_bad |= a & ((info["min_friction_margin"] < 0) | (info["min_stance_normal"] <= 0))
        impulse += np.where(a, np.abs(info["thrust"]).sum(axis=1) * DT, 0.0)
        hip_work += float(info["hip_work"][a].sum())
        thrust_energy += float(info["thrust_energy"][a].sum())
        distance += float(info["hip_advance"][a].sum())
        ended_window = a & (info["window_end"] | terminated)
        windows += int(ended_window.sum())
        # A termination in a window-end step happened in the single support after it (stall, fall),
        # and so did one in a single-support step of thrust_phases="gait".
        failed_in_window = terminated & ~info["window_end"] & in_window
        violating += int((ended_window & (window_bad | failed_in_window)).sum())
        window_bad[ended_window] = False
        at_window_end = a & info["window_end"]
        errors.extend(np.sqrt(info["invariance_error"][at_window_end]).tolist())
        output_errors.extend(info["invariance_output_error"][at_window_end].tolist())
        phase_errors.extend(np.abs(info["phase_velocity_error"][at_window_end]).tolist())
        speeds.extend(info["gait_step_speed"][a & info["step_completed"]].tolist())
        completed = np.where(a, info["gait_steps"], completed)
        done = a & (terminated | truncated)
        for i in np.flatnonzero(done & terminated):
            failures[str(info["termination_reason"][i])] += 1
        success |= done & truncated & ~terminated
        active &= ~done
    mean = lambda v: float(np.mean(v)) if v else math.nan  # noqa: E731
    speed = mean(speeds)
    work = hip_work + thrust_energy
    per_weight_distance = weight * distance if distance > 0 else math.nan
    return Result(
        policy=spec.name,
        episodes=seeds,
        success_rate=float(success.mean()),
        mean_invariance=mean(errors),
        p95_invariance=float(np.percentile(errors, 95)) if errors else math.nan,
        mean_output_error=mean(output_errors),
        mean_phase_velocity_error=mean(phase_errors),
        speed=speed,
        speed_error=(speed - nominal_speed) / nominal_speed,
        cost_of_transport=work / per_weight_distance,
        cot_hip=hip_work / per_weight_distance,
        cot_thrust=thrust_energy / per_weight_distance,
        min_friction_margin=float(min_margin),
        violation_fraction=violating / max(windows, 1),
        thrust_impulse_per_step=float((impulse / np.maximum(completed, 1)).mean()),
        latency_ms=float(np.median(latency) * 1e3) if latency else math.nan,
        latency_single_ms=(single_call_latency(spec, seed_base, policy_factory=policy_factory, env_kwargs=env_kwargs) * 1e3
                           if time_single_call and latency else math.nan),
        failures=dict(failures),
        scenario=scenario,
        value=value,
        shielded_fraction=shielded_steps / max(steps, 1),
        seed_base=seed_base,
        episode_success=success.tolist(),
    )


def _fmt(value: float, width: int, digits: int) -> str:
    """A table cell, blank for a figure the policy never produced (NaN)."""
    return f"{'':>{width}}" if not math.isfinite(value) else f"{value:{width}.{digits}f}"


#: Table columns: (header, Result field, width, digits, scale).
COLUMNS = [
    ("success", "success_rate", 8, 2, 1.0),
    ("mean inv", "mean_invariance", 9, 4, 1.0),
    ("p95 inv", "p95_invariance", 9, 4, 1.0),
    ("inv y", "mean_output_error", 8, 4, 1.0),
    ("|dq1'|", "mean_phase_velocity_error", 8, 4, 1.0),
    ("speed", "speed", 7, 3, 1.0),
    ("spd err%", "speed_error", 9, 1, 100.0),
    ("CoT", "cost_of_transport", 7, 2, 1.0),
    ("CoT hip", "cot_hip", 8, 3, 1.0),
    ("min margin", "min_friction_margin", 11, 3, 1.0),
    ("viol. win", "violation_fraction", 10, 3, 1.0),
    ("impulse/step", "thrust_impulse_per_step", 13, 4, 1.0),
    ("ms/action", "latency_ms", 10, 4, 1.0),
    ("ms/call", "latency_single_ms", 9, 4, 1.0),
    ("shielded", "shielded_fraction", 9, 3, 1.0),
]


def table(results: list[Result]) -> str:
    head = f"{'policy':28} " + " ".join(f"{h:>{w}}" for h, _, w, _, _ in COLUMNS) + "  failures"
    rows = [head, "-" * len(head)]
    for r in results:
        cells = " ".join(_fmt(getattr(r, key) * scale, w, d) for _, key, w, d, scale in COLUMNS)
        failures = ", ".join(f"{k} {v}" for k, v in sorted(r.failures.items())) or "-"
        rows.append(f"{short_name(r.policy)[-28:]:28} {cells}  {failures}")
    return "\n".join(rows)


def _json_ready(r: Result) -> dict[str, Any]:
    """``asdict`` with NaN as None (JSON has no NaN)."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(r).items()}


def write_results(results: list[Result], out: Path) -> None:
    """``results.json``, ``results.csv`` (blank cells for figures a policy never produced) and
    ``benchmark.png`` in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    rows = [_json_ready(r) for r in results]
    (out / "results.json").write_text(json.dumps(rows, indent=2))
    with open(out / "results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        for row in rows:
            w.writerow({k: ("" if v is None else json.dumps(v) if isinstance(v, (dict, list)) else v) for k, v in row.items()})
    first = results[0]
    plot([r for r in results if (r.scenario, r.value) == (first.scenario, first.value)], out / "benchmark.png")


def plot(results: list[Result], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [short_name(r.policy) for r in results]
    panels = [("success_rate", "success rate"), ("mean_invariance", "mean invariance error [rad]"),
              ("speed", "walking speed [m/s]"), ("cost_of_transport", "cost of transport"),
              ("violation_fraction", "windows with a violation"), ("latency_ms", "decision latency per action [ms]")]
    fig, axes = plt.subplots(1, len(panels), figsize=(3.4 * len(panels), 3.8))
    for ax, (key, label) in zip(axes, panels):
        values = np.array([getattr(r, key) for r in results], float)
        shown = np.where(np.isfinite(values), values, 0.0)
        bars = ax.bar(names, shown, color="tab:blue")
        for bar, v in zip(bars, values):
            if not np.isfinite(v):  # a policy that never produced the figure
                ax.annotate("n/a", (bar.get_x() + bar.get_width() / 2, 0), ha="center", va="bottom", fontsize=8)
        finite = values[np.isfinite(values)]
        if key == "latency_ms":
            if finite.size and finite.min() > 0:
                ax.set_yscale("log")  # the NMPC and a network differ by orders of magnitude
        else:
            top = float(finite.max()) if finite.size else 0.0
            ax.set_ylim(0, 1.15 * max(top, 0.05 if key == "violation_fraction" else 1e-9))
        ax.set_title(label, fontsize=10)
        ax.tick_params(axis="x", rotation=30, labelsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


#: Sweeps drawn as one curve: the strong pushes continue the pushes' axis.
CURVE_OF = {"strong-pushes": "pushes"}


def survived_impulse(results: list[Result], policy: str, level: float = 0.9) -> float:
    """The largest push impulse of the ``pushes`` sweep (continued by ``strong-pushes`` when it
    ran) at which ``policy`` succeeds on at least ``level`` of the seeds, every smaller impulse of
    the sweeps included (0 if none)."""
    best = 0.0
    rows = {r.value: r for r in results if CURVE_OF.get(r.scenario, r.scenario) == "pushes" and r.policy == policy}
    for r in sorted(rows.values(), key=lambda r: r.value):
        if r.success_rate < level:
            break
        best = r.value
    return best


def plot_curves(results: list[Result], out: Path) -> list[Path]:
    """One PNG per sweep in ``results``: success rate against the swept value, a line per policy."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for name, sc in SCENARIOS.items():
        if name in CURVE_OF:
            continue
        merged = {(r.policy, r.value): r for r in results if CURVE_OF.get(r.scenario, r.scenario) == name}
        rows = list(merged.values())
        if len(sc.points) < 2 or not rows:
            continue
        fig, ax = plt.subplots(figsize=(7.5, 3.8))
        for i, policy in enumerate(dict.fromkeys(r.policy for r in rows)):
            pts = sorted((r.value, r.success_rate) for r in rows if r.policy == policy)
            # Past the ten colours of the cycle, another line style and marker keep lines apart.
            style = "o-" if i < 10 else "s--"
            ax.plot([v for v, _ in pts], [y for _, y in pts], style, label=short_name(policy))
        ax.set_xlabel(sc.axis)
        ax.set_ylabel(f"success over {rows[0].episodes} seeds")
        ax.set_ylim(-0.05, 1.05)
        ax.set_title(sc.description if len(sc.description) < 60 else name, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.02, 0.5))
        fig.tight_layout()
        path = out / f"curve_{name}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


def scenario_points(names: list[str]) -> list[Scenario]:
    """The scenarios named, in order (``all``: every one), each ``NAME=VALUE`` as its scenario with
    that point alone; the points of one sweep named one by one are merged into one scenario."""
    if "all" in names:
        return list(SCENARIOS.values())
    out: dict[str, Scenario] = {}
    for item in names:
        name, eq, value = item.partition("=")
        sc = scenario(name)
        if not eq:
            out[name] = sc
            continue
        try:
            point = next(p for p in sc.points if math.isclose(p.value, float(value)))
        except (ValueError, StopIteration):
            raise SystemExit(f"no point {value!r} in scenario {name!r}; its points: "
                             f"{', '.join(f'{p.value:g}' for p in sc.points)}") from None
        kept = out[name].points if name in out and out[name] is not sc else ()
        out[name] = replace(sc, points=(*kept, point))
    return list(out.values())


def main(argv: list[str] | None = None) -> list[Result]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policies", nargs="+", default=None,
                   help="policies to compare, by name (default: nmpc default zero, or none with --policy-file)")
    p.add_argument("--policy-file", type=Path, action="append", default=[], metavar="SPEC",
                   help="a YAML or JSON file of policy specs (thruster_biped.train.policy_spec), compared after "
                        "--policies; repeatable")
    p.add_argument("--seeds", type=int, default=50, help="held-out seeds, one episode each (default: 50)")
    p.add_argument("--gait-steps", type=int, default=20, help="gait steps an episode must reach to count as a success (default: 20)")
    p.add_argument("--seed-base", type=int, default=HELD_OUT_SEED_BASE,
                   help=f"first held-out seed (default: {HELD_OUT_SEED_BASE})")
    p.add_argument("--scenario", nargs="+", default=["nominal"],
                   help=f"conditions to evaluate under (default: nominal; 'all' for every one; NAME=VALUE for one "
                        f"point of a sweep, e.g. strong-pushes=0.12): {', '.join(SCENARIOS)}")
    p.add_argument("--out", type=Path, default=Path("runs/benchmark"), help="output folder (default: runs/benchmark)")
    p.add_argument("--viewer-pages", type=int, nargs="?", const=3, default=0, metavar="N",
                   help="write an episode viewer page (train/viewer.py) for each of the first N failed episodes of each "
                        "policy and scenario point, with the baselines on the same seed, into OUT/viewer/ (N: 3 if not given)")
    args = p.parse_args(argv)
    names = args.policies if args.policies is not None else ([] if args.policy_file else ["nmpc", "default", "zero"])
    try:
        specs = policy_specs(names, args.policy_file)
    except PolicySpecError as e:
        p.error(str(e))
    if not specs:
        p.error("no policies: name some with --policies or --policy-file")
    args.out.mkdir(parents=True, exist_ok=True)
    results = []
    for sc in scenario_points(args.scenario):
        block = [evaluate(name, args.seeds, args.gait_steps, args.seed_base, env_kwargs=point.env_kwargs,
                          time_single_call=sc.name == "nominal", scenario=sc.name, value=point.value)
                 for point in sc.points for name in specs]
        print(f"\n== {sc.name}: {sc.description} ==")
        if sc.axis:
            for point in sc.points:
                print(f"-- {sc.axis} = {point.value:g}")
                print(table([r for r in block if r.value == point.value]))
        else:
            print(table(block))
        results.extend(block)
    if any(r.scenario == "pushes" for r in results):
        print("\nlargest push impulse survived on 90 % of seeds [N s]: "
              + ", ".join(f"{s.short_name} {survived_impulse(results, s.name):g}" for s in specs))
    write_results(results, args.out)
    plot_curves(results, args.out)
    if args.viewer_pages > 0:
        from thruster_biped.train.viewer import failure_pages

        pages = failure_pages(results, args.out / "viewer", args.viewer_pages, args.gait_steps,
                              specs={s.name: s for s in specs})
        print(f"\n{len(pages)} viewer pages of failed episodes in {args.out / 'viewer'}")
    return results


if __name__ == "__main__":
    main()
