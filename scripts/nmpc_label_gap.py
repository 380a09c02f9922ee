"""How far the running NMPC (a real-time iteration: one warm-started QP step per env step, with an
adapted speed offset) is from its history-independent label (``NmpcPolicy.label``: the NMPC's
problem posed at the state alone, iterated to convergence from a cold start) along the running
NMPC's own trajectories (issue 36).

For each NMPC option (horizon ``window``/``impact``, action mode ``thrust``/``full``) the running
NMPC walks ``--episodes`` seeded episodes; at every window step the label of the same state is
computed and the gap ``max_i |a_running,i - a_label,i|`` (normalised action units, largest entry)
recorded. Writes ``results/nmpc_label_gap.json`` (the commit, the machine, per option the mean,
median, 95th percentile and largest gap, the share of labels that converged, their iterations).

    python scripts/nmpc_label_gap.py
    python scripts/nmpc_label_gap.py --episodes 2 --steps 40 --out /tmp/gap.json
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import time
from pathlib import Path

import numpy as np

import thruster_biped
from thruster_biped import NmpcPolicy


def measure(horizon: str, action_mode: str, episodes: int, steps: int, tolerance: float) -> dict:
    gaps, iterations, converged = [], [], []
    started = time.perf_counter()
    for seed in range(episodes):
        env = thruster_biped.ThrusterBipedEnv(action_mode=action_mode)
        policy = NmpcPolicy(env, horizon=horizon)
        obs, _ = env.reset(seed=100 + seed)
        for _ in range(steps):
            action, _ = policy.predict(obs)
            if str(env._sim.state()["phase"]).startswith("window"):
                label, info = policy.label(obs, tolerance=tolerance)
                gaps.append(float(np.max(np.abs(action.astype(np.float64) - label.astype(np.float64)))))
                iterations.append(int(info["nmpc_label_iterations"]))
                converged.append(bool(info["nmpc_label_converged"]))
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
    g = np.array(gaps)
    return {
        "horizon": horizon,
        "action_mode": action_mode,
        "episodes": episodes,
        "window_steps": len(gaps),
        "gap_mean": float(g.mean()) if g.size else None,
        "gap_median": float(np.median(g)) if g.size else None,
        "gap_p95": float(np.percentile(g, 95)) if g.size else None,
        "gap_max": float(g.max()) if g.size else None,
        "label_converged_share": float(np.mean(converged)) if converged else None,
        "label_iterations_mean": float(np.mean(iterations)) if iterations else None,
        "label_iterations_max": int(np.max(iterations)) if iterations else None,
        "seconds": round(time.perf_counter() - started, 1),
    }


def commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True,
                              cwd=Path(__file__).parent).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--steps", type=int, default=200, help="env steps per episode at most")
    parser.add_argument("--tolerance", type=float, default=1e-6, help="the label's convergence tolerance")
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent.parent / "results" / "nmpc_label_gap.json")
    args = parser.parse_args()
    runs = []
    for horizon in ("window", "impact"):
        for mode in ("thrust", "full"):
            r = measure(horizon, mode, args.episodes, args.steps, args.tolerance)
            runs.append(r)
            print(f"horizon={horizon} action_mode={mode}: {r['window_steps']} window steps, gap mean {r['gap_mean']:.4f}, "
                  f"median {r['gap_median']:.4f}, p95 {r['gap_p95']:.4f}, max {r['gap_max']:.4f}; labels converged "
                  f"{r['label_converged_share']:.3f}, iterations mean {r['label_iterations_mean']:.1f} max {r['label_iterations_max']}")
    report = {
        "script": "scripts/nmpc_label_gap.py",
        "commit": commit(),
        "machine": {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
                    "python": platform.python_version()},
        "tolerance": args.tolerance,
        "runs": runs,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
