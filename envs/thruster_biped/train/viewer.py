"""Runs named policies on one seed and scenario and writes the episode viewer's page
(:func:`thruster_biped.viewer.write_html`), the episodes side by side on one time axis:

    python train/viewer.py --policies runs/ppo/final_model.zip nmpc --seed 10003 --scenario pushes --value 0.06 --out page.html

Policy names are train/benchmark.py's (``nmpc``, ``nmpc-full``, ``nmpc-impact``,
``nmpc-full-impact``, ``default``, ``zero``, their options after a colon, or an SB3 ``.zip``), and
so are the conditions: the scenario's env keywords (train/scenarios.py; ``--value`` picks a
sweep's point, by default its last), reset noise 0.05, the episode seeded as the benchmark's
sub-env with that seed, so that seed ``seed_base + i`` shows the benchmark's episode ``i``. Each
episode runs up to ``--gait-steps`` gait steps (default 20) or its termination.

:func:`failure_pages` (``train/benchmark.py --viewer-pages N``) writes one page for each of the
first ``N`` failed episodes of each policy and scenario point, with the benchmark's baselines on
the same seed. This command lives in train/ (not ``python -m thruster_biped.viewer``) because it
builds the policies with the benchmark's code (thruster_biped.train.benchmark, which needs the [train] extra
for checkpoints).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np

import thruster_biped
from thruster_biped import InvalidParameterError, ThrusterBipedError
from thruster_biped.train.policy_spec import PolicySpec, parse_policy, short_name
from thruster_biped.viewer import write_html



def _benchmark() -> Any:
    from thruster_biped.train import benchmark  # imported when needed (it brings SB3 for checkpoints)

    return benchmark


def scenario_kwargs(name: str, value: float | None = None) -> tuple[dict[str, Any], float]:
    """The env keywords of scenario ``name`` at ``value`` (a sweep's last point by default) and
    that point's value; ``InvalidParameterError`` for an unknown scenario or value."""
    from thruster_biped.train.scenarios import SCENARIOS

    if name not in SCENARIOS:
        raise InvalidParameterError(f"unknown scenario {name!r}; valid: {', '.join(SCENARIOS)}")
    points = SCENARIOS[name].points
    if value is None:
        return dict(points[-1].env_kwargs), points[-1].value
    for p in points:
        if np.isclose(p.value, value):
            return dict(p.env_kwargs), p.value
    raise InvalidParameterError(f"scenario {name!r} has no point {value:g}; its points: {[p.value for p in points]}")


def run_episode(policy: str | PolicySpec, seed: int, env_kwargs: dict[str, Any] | None = None,
                gait_steps: int = 20) -> dict[str, Any]:
    """One recorded episode of ``policy`` (a benchmark name or a spec) seeded ``seed`` under ``env_kwargs``,
    as the benchmark runs it (a vector env's sub-env, reset noise 0.05): the vector env's
    ``trajectory(0)``. ``InvalidParameterError`` for an unknown policy name or a missing
    checkpoint, or a controller that cannot be built for the plant."""
    bm = _benchmark()
    spec = parse_policy(policy)
    if spec.kind == "learned" and not spec.path.is_file():
        raise InvalidParameterError(f"no checkpoint {spec.name!r}")
    envs = thruster_biped.ThrusterBipedVectorEnv(
        num_envs=1, max_gait_steps=gait_steps, reset_noise_scale=bm.RESET_NOISE, record_trajectory=True,
        **(env_kwargs or {}), **bm.policy_env_kwargs(spec),
    )
    agent = bm.make_policy(spec, envs)
    obs, _ = envs.reset(seed=seed)
    while True:
        actions, _ = agent.predict(obs, deterministic=True)
        obs, _, terminated, truncated, _ = envs.step(np.asarray(actions, np.float32).reshape(envs.action_space.shape))
        if terminated[0] or truncated[0]:
            return envs.trajectory(0)


def _unique_names(policies: list[str | PolicySpec]) -> list[str]:
    names: list[str] = []
    for p in policies:
        name = short_name(p.name if isinstance(p, PolicySpec) else p)
        while name in names:
            name += "'"
        names.append(name)
    return names


def write_page(policies: list[str | PolicySpec], seed: int, scenario: str = "nominal", value: float | None = None,
               out: str | Path = "viewer.html", gait_steps: int = 20) -> Path:
    """Runs ``policies`` on ``seed`` under ``scenario`` (at ``value``) and writes their page."""
    if not policies:
        raise InvalidParameterError("give at least one policy")
    env_kwargs, point = scenario_kwargs(scenario, value)
    episodes = {name: run_episode(p, seed, env_kwargs, gait_steps) for name, p in zip(_unique_names(policies), policies)}
    where = scenario if len(_scenario_points(scenario)) == 1 else f"{scenario} {point:g}"
    return write_html(out, episodes, title=f"{' vs '.join(episodes)}: seed {seed}, {where}")


def _scenario_points(name: str) -> tuple[Any, ...]:
    from thruster_biped.train.scenarios import SCENARIOS

    return SCENARIOS[name].points


def failure_pages(results: list[Any], out_dir: str | Path, max_pages: int = 3, gait_steps: int = 20,
                  specs: dict[str, PolicySpec] | None = None) -> list[Path]:
    """For each policy and scenario point of ``results`` (train/benchmark.py's ``Result`` list),
    a page of each of its first ``max_pages`` failed episodes with the benchmark's baselines (its
    policies that are not checkpoints) on the same seed, in ``out_dir`` as
    ``<scenario>[-<value>]_<policy>_seed<seed>.html``; returns the paths. Policies whose
    controller cannot be built for the plant are left out of a page (and said so on stderr).
    ``specs``: the specs of the results' policy names that are not shorthand (a spec file's)."""
    specs = specs or {}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    groups: dict[tuple[str, float], list[Any]] = {}
    for r in results:
        groups.setdefault((r.scenario, r.value), []).append(r)
    for (scenario, value), rows in groups.items():
        baselines = [r.policy for r in rows if parse_policy(specs.get(r.policy, r.policy)).kind != "learned"]
        env_kwargs, _ = scenario_kwargs(scenario, value)
        several = len(_scenario_points(scenario)) > 1
        for r in rows:
            failed = [i for i, ok in enumerate(r.episode_success) if not ok][:max_pages]
            for i in failed:
                seed = r.seed_base + i
                policies = [r.policy, *(b for b in baselines if b != r.policy)]
                episodes = {}
                names = _unique_names(policies)
                for name, p in zip(names, policies):
                    try:
                        episodes[name] = run_episode(specs.get(p, p), seed, env_kwargs, gait_steps)
                    except InvalidParameterError as e:
                        print(f"viewer page, {p} on seed {seed}: {e}", file=sys.stderr)
                if names[0] not in episodes:  # the failed policy's own controller is unavailable
                    continue
                where = f"{scenario} {value:g}" if several else scenario
                slug = re.sub(r"[^A-Za-z0-9.+-]+", "_", short_name(r.policy)).strip("_")
                path = out / f"{scenario}{f'-{value:g}' if several else ''}_{slug}_seed{seed}.html"
                title = f"{short_name(r.policy)} failed on seed {seed} ({where}), with the baselines"
                paths.append(write_html(path, episodes, title=title))
    return paths


def main(argv: list[str] | None = None) -> Path:
    first = _benchmark().HELD_OUT_SEED_BASE
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policies", nargs="+", required=True, help="benchmark policy names or SB3 .zip checkpoints")
    p.add_argument("--seed", type=int, default=first, help=f"the episodes' seed (default: {first}, the benchmark's first)")
    p.add_argument("--scenario", default="nominal", help="train/scenarios.py condition (default: nominal)")
    p.add_argument("--value", type=float, default=None, help="a sweep scenario's point (default: its last)")
    p.add_argument("--gait-steps", type=int, default=20, help="gait steps of an episode at most (default: 20)")
    p.add_argument("--out", type=Path, default=Path("viewer.html"), help="the page to write (default: viewer.html)")
    args = p.parse_args(argv)
    try:
        path = write_page(args.policies, args.seed, args.scenario, args.value, args.out, args.gait_steps)
    except ThrusterBipedError as e:
        p.error(str(e))
    print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)")
    return path


if __name__ == "__main__":
    main()
