"""One trial of the sweep, run in a Ray worker: train (a learned trial) and benchmark, then report
every benchmark figure, the node and the times to Ray Tune."""

from __future__ import annotations

import json
import math
import os
import socket
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from thruster_biped.train.scenarios import SCENARIOS


def rayon_threads_started() -> int | None:
    """Threads the native vector env's first parallel step starts (its rayon pool), counted from
    /proc (None elsewhere, or if the pool was already running)."""
    from thruster_biped.sb3 import ThrusterBipedVecEnv

    task = Path("/proc/self/task")
    if not task.exists():
        return None
    before = len(os.listdir(task))
    envs = ThrusterBipedVecEnv(num_envs=4, seed=0)
    envs.reset()
    envs.step(np.zeros((4, *envs.action_space.shape), np.float32))
    return len(os.listdir(task)) - before or None


def run_trial(config: dict[str, Any]) -> None:
    """Ray Tune's function trainable: train (learned trials) and benchmark, then report every
    benchmark figure, the node and the times. Writes into ``run/`` of the trial's working
    directory, which Ray keeps in the trial's folder of the storage."""
    spec = config["trial"]
    # Before the extension's first parallel call: the vector env's rayon pool is built once per process.
    os.environ["RAYON_NUM_THREADS"] = str(spec["cpus"])
    import ray
    from ray import tune

    started = time.time()
    rayon = rayon_threads_started()
    from thruster_biped.train import benchmark
    from thruster_biped.train import training as train

    out = Path.cwd() / "run"
    out.mkdir(parents=True, exist_ok=True)
    report: dict[str, Any] = dict(node_id=ray.get_runtime_context().get_node_id(), hostname=socket.gethostname(),
                                  rayon_threads=rayon, rayon_num_threads_env=int(os.environ["RAYON_NUM_THREADS"]),
                                  started=started, train_seconds=0.0, total_timesteps=0, run_dir=str(out))
    if spec["kind"] == "learned":
        args = train.parse_args([*spec["train_argv"], "--out", str(out), "--no-progress-bar"])
        report["torch_threads"] = args.torch_threads
        final = train.train(args)
        run = json.loads((out / "run.json").read_text())
        report.update(train_seconds=run["train_seconds"], total_timesteps=run["total_timesteps"])
        policy = str(final)
    else:
        policy = spec["policy"]
    ev = spec["eval"]
    point = SCENARIOS[ev["scenario"]].points[0]
    t0 = time.perf_counter()
    result = benchmark.evaluate(policy, ev["seeds"], ev["gait_steps"], ev["seed_base"], env_kwargs=point.env_kwargs,
                                time_single_call=ev["scenario"] == "nominal", scenario=ev["scenario"])
    benchmark.write_results([result], out / "benchmark")
    report["benchmark_seconds"] = time.perf_counter() - t0
    figures = {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
               for k, v in asdict(result).items() if k not in ("policy", "scenario")}
    report.update(figures, finished=time.time())
    tune.report(report)
