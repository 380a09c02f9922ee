"""Episode ends under uniformly random actions, by reason, in both action modes (issue 36).

Drives the native vector env with actions drawn uniformly from the action space until at least
``--ends`` episodes have ended in each action mode, and counts the ends by reason. A
``"numerical"`` end is a singular or non-finite state (every impact is resolved, docs/MODEL.md §5),
so the expected count of those is zero. Writes ``results/numerical_ends.json`` (the commit, the
machine and the counts) and prints a one-line summary per mode.

    python scripts/numerical_ends.py            # 10^5 ends per mode
    python scripts/numerical_ends.py --ends 20000 --out /tmp/ends.json
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import time
from collections import Counter
from pathlib import Path

import numpy as np

import thruster_biped


def count_ends(action_mode: str, ends: int, num_envs: int, seed: int) -> dict:
    """Steps ``num_envs`` sub-envs under uniform random actions until ``ends`` episodes ended."""
    env = thruster_biped.ThrusterBipedVectorEnv(num_envs=num_envs, action_mode=action_mode)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    reasons: Counter[str] = Counter()
    truncated_ends, steps = 0, 0
    started = time.perf_counter()
    while sum(reasons.values()) + truncated_ends < ends:
        actions = rng.uniform(-1.0, 1.0, size=(num_envs, *env.single_action_space.shape)).astype(np.float32)
        _, _, terminated, truncated, info = env.step(actions)
        steps += num_envs
        for i in np.flatnonzero(terminated):
            reasons[str(info["termination_reason"][i])] += 1
        truncated_ends += int(np.sum(truncated & ~terminated))
    env.close()
    return {
        "action_mode": action_mode,
        "num_envs": num_envs,
        "seed": seed,
        "env_steps": steps,
        "episode_ends": sum(reasons.values()) + truncated_ends,
        "terminations": dict(sorted(reasons.items())),
        "truncations": truncated_ends,
        "numerical": reasons.get("numerical", 0),
        "seconds": round(time.perf_counter() - started, 2),
    }


def commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True,
                              cwd=Path(__file__).parent).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--ends", type=int, default=100_000, help="episode ends per action mode (default 10^5)")
    parser.add_argument("--num-envs", type=int, default=200)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent.parent / "results" / "numerical_ends.json")
    args = parser.parse_args()
    runs = [count_ends(mode, args.ends, args.num_envs, args.seed) for mode in ("thrust", "full")]
    for r in runs:
        print(f"{r['action_mode']}: {r['episode_ends']} episode ends in {r['env_steps']} env steps, "
              f"{r['numerical']} numerical; terminations {r['terminations']}, truncations {r['truncations']}")
    report = {
        "script": "scripts/numerical_ends.py",
        "commit": commit(),
        "machine": {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
                    "python": platform.python_version()},
        "runs": runs,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
