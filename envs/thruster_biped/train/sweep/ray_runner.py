"""Running the sweep on Ray Tune: a local Ray, simulated nodes or an existing cluster; the trials
as records in the grid's order; a resumed sweep that keeps its finished trials."""

from __future__ import annotations

import argparse
import json
import os
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from thruster_biped.train.sweep.grid import Config, trial_specs
from thruster_biped.train.sweep.report import summary_table, write_summary
from thruster_biped.train.sweep.statistics import summarize
from thruster_biped.train.sweep.trial import run_trial


def collect(results: Any, specs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Ray's ResultGrid as trial records in the grid's order (``specs``): the spec, status
    (finished, failed, unfinished), metrics, error."""
    by_name = {s["name"]: s for s in specs}
    trials = []
    for r in results:
        # A trial's folder is named after it (trial_dirname_creator); a restored failed trial has no config.
        spec = (r.config or {}).get("trial") or by_name[str(r.path).rstrip("/").rsplit("/", 1)[-1]]
        metrics = dict(r.metrics or {})
        if r.error is not None:
            status, error = "failed", (str(r.error).strip().splitlines() or [repr(r.error)])[-1]
        elif "success_rate" in metrics:
            status, error = "finished", None
        else:
            status, error = "unfinished", None
        error_file = str(Path(r.path) / "error.txt") if r.error is not None and r.path else None
        trials.append(dict(name=spec["name"], config=spec["config"], kind=spec["kind"], channels=spec["channels"],
                           seed=spec["seed"], status=status, error=error, error_file=error_file,
                           path=r.path, metrics=metrics if status == "finished" else {}))
    seen = {t["name"] for t in trials}
    for spec in specs:  # trials an interrupted sweep had not started yet
        if spec["name"] not in seen:
            trials.append(dict(name=spec["name"], config=spec["config"], kind=spec["kind"], channels=spec["channels"],
                               seed=spec["seed"], status="unfinished", error=None, error_file=None, path=None,
                               metrics={}))
    order = {s["name"]: i for i, s in enumerate(specs)}
    return sorted(trials, key=lambda t: order[t["name"]])


def _start_ray(args: argparse.Namespace) -> Any:
    import ray

    # The workers import the trial's code from the installed package (on a cluster, every node's).
    runtime_env = {"env_vars": {"RAYON_NUM_THREADS": str(args.cpus_per_trial), "OMP_NUM_THREADS": "1",
                                "PYTHONWARNINGS": "ignore::DeprecationWarning"}}
    cluster = None
    if args.simulate_nodes:
        from ray.cluster_utils import Cluster

        per_node = (args.num_cpus or os.cpu_count() or 1) // args.simulate_nodes
        if per_node < args.cpus_per_trial:
            raise SystemExit(f"--simulate-nodes {args.simulate_nodes}: {per_node} CPUs per node, below "
                             f"--cpus-per-trial {args.cpus_per_trial}")
        node = dict(num_cpus=per_node, object_store_memory=args.object_store_mb * 2**20)
        cluster = Cluster(initialize_head=True, head_node_args=dict(node, include_dashboard=False))
        for _ in range(args.simulate_nodes - 1):
            cluster.add_node(**node)
        cluster.wait_for_nodes()
        ray.init(address=cluster.address, runtime_env=runtime_env)
    elif args.address:
        ray.init(address=args.address, runtime_env=runtime_env)
    else:
        # address="local": a new Ray of our own, even where another one runs on this machine.
        ray.init(address="local", num_cpus=args.num_cpus, include_dashboard=False, runtime_env=runtime_env,
                 object_store_memory=args.object_store_mb * 2**20)
    largest = max((n["Resources"].get("CPU", 0) for n in ray.nodes() if n["Alive"]), default=0)
    if largest < args.cpus_per_trial:
        ray.shutdown()
        if cluster:
            cluster.shutdown()
        raise SystemExit(f"--cpus-per-trial {args.cpus_per_trial}: no Ray node has that many CPUs (largest: {largest:g})")
    return cluster


def run_sweep(args: argparse.Namespace, configs: list[Config] | None = None) -> dict[str, Any]:
    """Runs (or resumes) the sweep and writes its summary; returns the summary with the trials."""
    import ray
    from ray import tune

    specs = trial_specs(args, configs)
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    storage = args.storage or str(out)
    experiment = f"{storage.rstrip('/')}/{args.name}"
    record_path = out / "sweep.json"
    record = json.loads(record_path.read_text()) if record_path.exists() else None
    resume = tune.Tuner.can_restore(experiment)
    if resume and record is not None and record["specs"] != json.loads(json.dumps(specs)):
        raise SystemExit(f"{out} holds a sweep with another grid (sweep.json); pass the same options to resume it, "
                         f"or another --out")
    if record is None or not resume:
        record = dict(specs=specs, runs=[])
    t0 = time.time()
    cluster = _start_ray(args)
    try:
        trainable = tune.with_resources(run_trial, {"cpu": args.cpus_per_trial})
        if resume:
            print(f"resuming the sweep in {experiment}", flush=True)
            tuner = tune.Tuner.restore(experiment, trainable, resume_unfinished=True, resume_errored=False,
                                       restart_errored=args.retry_failed)
        else:
            tuner = tune.Tuner(
                trainable,
                param_space={"trial": tune.grid_search(specs)},
                tune_config=tune.TuneConfig(max_concurrent_trials=args.max_concurrent,
                                            trial_dirname_creator=lambda t: t.config["trial"]["name"],
                                            trial_name_creator=lambda t: t.config["trial"]["name"]),
                run_config=tune.RunConfig(name=args.name, storage_path=storage, verbose=1,
                                          failure_config=tune.FailureConfig(max_failures=0, fail_fast=False),
                                          sync_config=tune.SyncConfig(sync_artifacts=True)),
            )
        results = tuner.fit()
        wall = time.time() - t0
        trials = collect(results, specs)
    finally:
        ray.shutdown()
        if cluster:
            cluster.shutdown()
    record["runs"].append(dict(started=datetime.fromtimestamp(t0, timezone.utc).isoformat(timespec="seconds"),
                               wall_seconds=wall, resumed=resume, address=args.address,
                               simulated_nodes=args.simulate_nodes,
                               finished=[t["name"] for t in trials if t["status"] == "finished"]))
    record_path.write_text(json.dumps(record, indent=2))
    summary = summarize(trials, args.bootstrap_reps, min(args.bootstrap_reps, args.improvement_reps))
    summary.update(wall_seconds=sum(r["wall_seconds"] for r in record["runs"]), runs=len(record["runs"]),
                   experiment=experiment)
    write_summary(summary, trials, out)
    print(summary_table(summary), flush=True)
    print(f"summary: {out}/summary.{{txt,csv,json,png}}, trials.csv; trial folders: {experiment}/", flush=True)
    return dict(summary, trials=trials)
