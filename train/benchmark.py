"""Benchmark DS policies on the same held-out seeds: learned checkpoints, the NMPC, the default
thrust law and zero thrust.

    python train/benchmark.py --policies runs/ppo/final_model.zip nmpc default zero --seeds 50 --gait-steps 20

Per policy, over one episode per seed (sub-env ``i`` seeded ``seed_base + i``, reset noise 0.05):
success rate (episodes that reach ``--gait-steps`` gait steps), mean and 95th percentile of the
window-end invariance error (docs/MODEL.md §9, rad), minimum friction margin [N], fraction of
windows with a violation (friction margin < 0 or stance normal force <= 0 anywhere in the window,
or a window that ended the episode), thrust impulse per completed gait step [N s], and decision
latency: per action in the batched rollout (``ms/action``: the predict call for all seeds divided
by their number) and for one call with one observation of a single env (``ms/call``, the median of
100). A checkpoint is deployed as :class:`thruster_biped.ExportedPolicy` (its network evaluated
natively; its actions equal SB3's ``predict`` to float32 rounding, checked at load). Prints a table,
writes ``results.json``, ``results.csv`` and ``benchmark.png`` into ``--out``.

Policy names: ``nmpc`` (thrust channels), ``nmpc-full`` (thrust and hip torques), ``default``,
``zero``, or the path of an SB3 ``.zip`` (PPO or SAC; its VecNormalize statistics next to it).
"""

from __future__ import annotations

import argparse
import csv
import json
import pickle
import sys
import time
import zipfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

import thruster_biped
from thruster_biped import DefaultLawPolicy, ExportedPolicy, NmpcPolicy, ZeroThrustPolicy

sys.path.insert(0, str(Path(__file__).resolve().parent))
from train import vecnormalize_path  # noqa: E402

DT = 0.002  # one env step (DS control interval) [s]


@dataclass
class Result:
    policy: str
    episodes: int
    success_rate: float
    mean_invariance: float
    p95_invariance: float
    min_friction_margin: float
    violation_fraction: float
    thrust_impulse_per_step: float
    latency_ms: float
    latency_single_ms: float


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
        stats = vecnormalize_path(path)
        self.normalizer = pickle.loads(stats.read_bytes()) if stats.exists() else None
        self.action_dim = self.model.action_space.shape[0]
        self.exported = ExportedPolicy.from_sb3(self.model, self.normalizer)
        self.predict = self.exported.predict  # SB3's predict signature, without a wrapper call

    def sb3_predict(self, obs: np.ndarray, deterministic: bool = True):
        if self.normalizer is not None:
            obs = self.normalizer.normalize_obs(obs)
        return self.model.predict(obs, deterministic=deterministic)


def make_policy(name: str, envs: Any) -> Any:
    if name in ("nmpc", "nmpc-full"):
        return NmpcPolicy(envs)
    if name == "default":
        return DefaultLawPolicy(envs)
    if name == "zero":
        return ZeroThrustPolicy(envs)
    return LearnedPolicy(Path(name))


def action_mode_of(name: str) -> str:
    if name == "nmpc-full":
        return "full"
    if name.endswith(".zip"):
        return "full" if LearnedPolicy(Path(name)).action_dim == 3 else "thrust"
    return "thrust"


def single_call_latency(name: str, seed: int, calls: int = 100,
                        policy_factory: Callable[[Any], Any] | None = None) -> float:
    """Median time [s] of one ``predict`` for one observation of a single env (the episode's
    first ``calls`` decisions; episodes that end are reset)."""
    env = thruster_biped.ThrusterBipedEnv(reset_noise_scale=0.05, action_mode=action_mode_of(name))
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


def evaluate(name: str, seeds: int, gait_steps: int, seed_base: int = 10_000,
             policy_factory: Callable[[Any], Any] | None = None) -> Result:
    """One episode per seed of the policy called ``name`` (or built by ``policy_factory``)."""
    envs = thruster_biped.ThrusterBipedVectorEnv(
        num_envs=seeds, max_gait_steps=gait_steps, reset_noise_scale=0.05, action_mode=action_mode_of(name)
    )
    policy = policy_factory(envs) if policy_factory else make_policy(name, envs)
    obs, _ = envs.reset(seed=seed_base)
    active = np.ones(seeds, bool)
    success = np.zeros(seeds, bool)
    completed = np.zeros(seeds)
    impulse = np.zeros(seeds)
    window_bad = np.zeros(seeds, bool)
    windows = violating = 0
    min_margin = np.inf
    errors: list[float] = []
    latency = []
    while active.any():
        t0 = time.perf_counter()
        actions, _ = policy.predict(obs, deterministic=True)
        latency.append((time.perf_counter() - t0) / seeds)
        obs, _, terminated, truncated, info = envs.step(np.asarray(actions, np.float32))
        a = active.copy()
        min_margin = min(min_margin, float(info["min_friction_margin"][a].min()))
        window_bad |= a & ((info["min_friction_margin"] < 0) | (info["min_stance_normal"] <= 0))
        impulse += np.where(a, np.abs(info["thrust"]).sum(axis=1) * DT, 0.0)
        ended_window = a & (info["window_end"] | terminated)
        windows += int(ended_window.sum())
        # A termination in a window-end step happened in the single support after it (stall, fall).
        failed_in_window = terminated & ~info["window_end"]
        violating += int((ended_window & (window_bad | failed_in_window)).sum())
        window_bad[ended_window] = False
        at_window_end = a & info["window_end"]
        errors.extend(np.sqrt(info["invariance_error"][at_window_end]).tolist())
        completed = np.where(a, info["gait_steps"], completed)
        done = a & (terminated | truncated)
        success |= done & truncated & ~terminated
        active &= ~done
    errors_a = np.asarray(errors) if errors else np.array([np.nan])
    return Result(
        policy=name,
        episodes=seeds,
        success_rate=float(success.mean()),
        mean_invariance=float(errors_a.mean()),
        p95_invariance=float(np.percentile(errors_a, 95)),
        min_friction_margin=float(min_margin),
        violation_fraction=violating / max(windows, 1),
        thrust_impulse_per_step=float((impulse / np.maximum(completed, 1)).mean()),
        latency_ms=float(np.median(latency) * 1e3),
        latency_single_ms=single_call_latency(name, seed_base, policy_factory=policy_factory) * 1e3,
    )


def table(results: list[Result]) -> str:
    head = (f"{'policy':28} {'success':>8} {'mean inv':>9} {'p95 inv':>9} {'min margin':>11} {'viol. win':>10} "
            f"{'impulse/step':>13} {'ms/action':>10} {'ms/call':>9}")
    rows = [head, "-" * len(head)]
    for r in results:
        rows.append(f"{r.policy[-28:]:28} {r.success_rate:8.2f} {r.mean_invariance:9.4f} {r.p95_invariance:9.4f} "
                    f"{r.min_friction_margin:11.3f} {r.violation_fraction:10.3f} {r.thrust_impulse_per_step:13.4f} "
                    f"{r.latency_ms:10.4f} {r.latency_single_ms:9.4f}")
    return "\n".join(rows)


def plot(results: list[Result], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [Path(r.policy).stem if r.policy.endswith(".zip") else r.policy for r in results]
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.6))
    for ax, (key, label) in zip(axes, [("success_rate", "success rate"), ("mean_invariance", "mean invariance error [rad]"),
                                       ("violation_fraction", "windows with a violation"), ("latency_ms", "decision latency per action [ms]")]):
        values = [getattr(r, key) for r in results]
        ax.bar(names, values, color="tab:blue")
        if key == "latency_ms":
            ax.set_yscale("log")  # the NMPC and a network differ by orders of magnitude
        else:
            ax.set_ylim(0, 1.15 * max(max(values), 0.05 if key == "violation_fraction" else 1e-9))
        ax.set_title(label, fontsize=10)
        ax.tick_params(axis="x", rotation=30, labelsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> list[Result]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policies", nargs="+", default=["nmpc", "default", "zero"], help="policies to compare (default: nmpc default zero)")
    p.add_argument("--seeds", type=int, default=50, help="held-out seeds, one episode each (default: 50)")
    p.add_argument("--gait-steps", type=int, default=20, help="gait steps an episode must reach to count as a success (default: 20)")
    p.add_argument("--seed-base", type=int, default=10_000, help="first held-out seed (default: 10000)")
    p.add_argument("--out", type=Path, default=Path("runs/benchmark"), help="output folder (default: runs/benchmark)")
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    results = [evaluate(name, args.seeds, args.gait_steps, args.seed_base) for name in args.policies]
    print(table(results))
    (args.out / "results.json").write_text(json.dumps([asdict(r) for r in results], indent=2))
    with open(args.out / "results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(asdict(results[0])))
        w.writeheader()
        w.writerows(asdict(r) for r in results)
    plot(results, args.out / "benchmark.png")
    return results


if __name__ == "__main__":
    main()
