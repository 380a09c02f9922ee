"""The sweep's statistics (rliable, Agarwal et al. 2021): per configuration and metric the
median and the IQM over training seeds with 95 % stratified-bootstrap intervals, and the
probability that a learned configuration's seed improves on a baseline."""

from __future__ import annotations

import contextlib
import math
import warnings
from dataclasses import dataclass
from typing import Any, Iterator

import numpy as np


@dataclass(frozen=True)
class Metric:
    key: str          # the summary's name
    field: str        # benchmark.Result's field
    label: str
    higher_is_better: bool | None  # None: no better direction (speed, compared through its error)
    absolute: bool = False  # the score is |field|


#: The summarised metrics. ``speed`` is shown as measured, and compared through |speed error|.
METRICS = (
    Metric("success", "success_rate", "success rate", True),
    Metric("invariance", "mean_invariance", "mean window-end invariance error [rad]", False),
    Metric("speed", "speed", "walking speed [m/s]", None),
    Metric("speed_error", "speed_error", "|speed error| against the nominal gait", False, absolute=True),
    Metric("cot", "cost_of_transport", "cost of transport", False),
)
#: The metrics compared with the baselines (speed through its error).
COMPARED = ("success", "invariance", "speed_error", "cot")


def _scores(values: list[float | None], metric: Metric) -> np.ndarray:
    v = np.array([np.nan if x is None else x for x in values], float)
    return np.abs(v) if metric.absolute else v


@contextlib.contextmanager
def _global_numpy_seed(seed: int) -> Iterator[None]:
    """rliable's bootstraps draw from numpy's global generator: seed it, and restore it after."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


def _bootstrap(scores: np.ndarray, reps: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Median and IQM of each column of ``scores`` (runs x metrics) with 95 % stratified-bootstrap
    percentile intervals (rliable's ``get_interval_estimates``; each column resampled on its own)."""
    import scipy.stats
    from rliable import library

    def stats(s: np.ndarray) -> np.ndarray:
        # The IQM column by column: rliable's aggregate_iqm (scipy's 25 % trim_mean) of each metric.
        return np.concatenate([np.median(s, axis=0), scipy.stats.trim_mean(s, 0.25, axis=0)])

    if scores.shape[0] == 1:  # one run: a point mass
        point = stats(scores)
        return point, point, point
    with _global_numpy_seed(seed):
        point, interval = library.get_interval_estimates({"x": scores}, stats, reps=reps)
    return point["x"], interval["x"][0], interval["x"][1]


def probability_of_improvement(x: np.ndarray, y: np.ndarray, higher_is_better: bool, reps: int,
                               seed: int) -> tuple[float, float, float]:
    """P(a run of X improves on a run of Y) (rliable's ``probability_of_improvement``: the
    Mann-Whitney U over the pairs, a tie counting one half) with its 95 % stratified-bootstrap
    interval (X and Y resampled independently). A run with no value (NaN) counts as the worst."""
    from rliable import library, metrics

    sign = 1.0 if higher_is_better else -1.0
    x, y = (np.nan_to_num(sign * a, nan=-np.inf).reshape(-1, 1) for a in (x, y))
    with warnings.catch_warnings():
        # scipy's Mann-Whitney warns on infinite entries (a run with no value); U is exact there.
        warnings.simplefilter("ignore", RuntimeWarning)
        point = float(metrics.probability_of_improvement(x, y))
        if x.shape[0] == 1 and y.shape[0] == 1:
            return point, point, point
        with _global_numpy_seed(seed):
            _, interval = library.get_interval_estimates({"p": [x, y]}, metrics.probability_of_improvement, reps=reps)
    lo, hi = np.asarray(interval["p"], float).reshape(2)
    return point, float(lo), float(hi)


def summarize(trials: list[dict[str, Any]], reps: int = 50_000, poi_reps: int = 2_000, seed: int = 0) -> dict[str, Any]:
    """The sweep's summary from its trial records (``collect``): per configuration and metric the
    seeds, the median and IQM with their intervals; per learned configuration and baseline of its
    channels the probability of improvement on each compared metric; the failed trials."""
    finished = [t for t in trials if t["status"] == "finished"]
    configs: dict[str, dict[str, Any]] = {}
    for t in trials:
        configs.setdefault(t["config"], dict(config=t["config"], kind=t["kind"], channels=t["channels"],
                                             trials=0, finished=0, failed=0, seeds=[]))
        c = configs[t["config"]]
        c["trials"] += 1
        c["finished"] += t["status"] == "finished"
        c["failed"] += t["status"] == "failed"
    scores: dict[str, dict[str, np.ndarray]] = {}
    for i, (name, c) in enumerate(configs.items()):
        runs = [t for t in finished if t["config"] == name]
        c["seeds"] = [t["seed"] for t in runs]
        scores[name] = {m.key: _scores([t["metrics"].get(m.field) for t in runs], m) for m in METRICS}
        c["metrics"] = {}
        if not runs:
            continue
        # Bootstrap together the metrics with the same runs defined (NaN: the figure was never produced).
        groups: dict[tuple[bool, ...], list[Metric]] = {}
        for m in METRICS:
            groups.setdefault(tuple(np.isfinite(scores[name][m.key])), []).append(m)
        for j, (mask, ms) in enumerate(groups.items()):
            keep = np.array(mask)
            for m in ms:
                c["metrics"][m.key] = dict(n=int(keep.sum()), higher_is_better=m.higher_is_better, per_seed=[
                    None if not math.isfinite(v) else float(v) for v in scores[name][m.key]])
            if not keep.any():
                continue
            block = np.column_stack([scores[name][m.key][keep] for m in ms])
            med, lo, hi = _bootstrap(block, reps, seed + 1000 * i + j)
            k = len(ms)
            for col, m in enumerate(ms):
                c["metrics"][m.key].update(median=float(med[col]), median_ci=[float(lo[col]), float(hi[col])],
                                           iqm=float(med[k + col]), iqm_ci=[float(lo[k + col]), float(hi[k + col])])
    improvement = []
    baselines = [c for c in configs.values() if c["kind"] == "baseline"]
    for i, c in enumerate(c for c in configs.values() if c["kind"] == "learned"):
        for b in baselines:
            if b["channels"] not in ("any", c["channels"]):
                continue
            row: dict[str, Any] = dict(config=c["config"], baseline=b["config"], metrics={})
            if c["finished"] and b["finished"]:
                for j, key in enumerate(COMPARED):
                    m = next(m for m in METRICS if m.key == key)
                    p, lo, hi = probability_of_improvement(scores[c["config"]][key], scores[b["config"]][key],
                                                           m.higher_is_better, poi_reps, seed + 7919 * i + 31 * j)
                    row["metrics"][key] = dict(p=p, ci=[lo, hi])
            improvement.append(row)
    failed = [dict(name=t["name"], config=t["config"], seed=t["seed"], error=t["error"], error_file=t.get("error_file"))
              for t in trials if t["status"] == "failed"]
    unfinished = [t["name"] for t in trials if t["status"] == "unfinished"]
    nodes: dict[str, dict[str, Any]] = {}
    for t in finished:
        node = t["metrics"]["node_id"]
        n = nodes.setdefault(node, dict(node_id=node, hostname=t["metrics"].get("hostname"), trials=0,
                                        busy_seconds=0.0, first_start=math.inf, last_end=-math.inf))
        n["trials"] += 1
        n["busy_seconds"] += t["metrics"]["finished"] - t["metrics"]["started"]
        n["first_start"] = min(n["first_start"], t["metrics"]["started"])
        n["last_end"] = max(n["last_end"], t["metrics"]["finished"])
    return dict(configs=list(configs.values()), improvement=improvement, failed=failed, unfinished=unfinished,
                nodes=list(nodes.values()), bootstrap_reps=reps, improvement_reps=poi_reps,
                confidence=0.95)
