"""The sweep's grid: its learned configurations (algorithm, action channels, reference, training
scenario, extra env keywords) and every trial as a plain dict (Ray's param space, saved in
sweep.json): the learned configurations' training seeds and the baselines."""

from __future__ import annotations

import argparse
import shlex
from dataclasses import dataclass
from typing import Any

from thruster_biped.train.policy_spec import BASELINES as BASELINES_REGISTRY
from thruster_biped.train.policy_spec import PAPER_NMPC, PLAIN_BASELINES

ALGOS = ("ppo", "sac")
CHANNELS = ("full", "thrust")
REFERENCES = ("residual", "absolute")
#: The baselines a sweep takes (policy_spec's plain ones) and the channels each drives ("any":
#: compared with every learned configuration).
BASELINES = {name: BASELINES_REGISTRY[name].channels for name in PLAIN_BASELINES}
#: train.py options that the grid sets; --train-args may not.
GRID_FLAGS = ("--algo", "--seed", "--out", "--action-mode", "--scenario", "--timesteps", "--resume",
              "--residual-actions", "--no-residual-actions", "--num-envs", "--progress-bar", "--no-progress-bar")


@dataclass(frozen=True)
class Config:
    """One learned configuration (the grid without the seed)."""

    algo: str = "ppo"
    channels: str = "full"
    reference: str = "residual"
    scenario: str = "nominal"
    #: Extra env keywords ``KEY=VALUE`` (train.py's ``--env``) for this configuration only.
    env: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        extra = "".join(f"-{item}" for item in self.env)
        return f"{self.algo}-{self.channels}-{self.reference}-{self.scenario}{extra}"


def parse_timesteps(items: list[str]) -> dict[str, int]:
    """``--timesteps 600000 sac=300000`` -> ``{"ppo": 600000, "sac": 300000}``."""
    out: dict[str, int] = {}
    default = None
    for item in items:
        algo, sep, value = item.rpartition("=")
        if sep and algo not in ALGOS:
            raise SystemExit(f"--timesteps: unknown algorithm {algo!r} in {item!r}; valid: {', '.join(ALGOS)}")
        try:
            n = int(value)
        except ValueError:
            raise SystemExit(f"--timesteps expects N or ALGO=N (e.g. 600000 sac=300000), got {item!r}") from None
        if n <= 0:
            raise SystemExit(f"--timesteps must be positive, got {item!r}")
        if sep:
            out[algo] = n
        else:
            default = n
    return {a: out.get(a, default if default is not None else 600_000) for a in ALGOS}


def trial_specs(args: argparse.Namespace, configs: list[Config] | None = None) -> list[dict[str, Any]]:
    """Every trial of the sweep as a plain dict (Ray's param space; also saved in sweep.json)."""
    from thruster_biped.train import training as train

    configs = configs if configs is not None else [
        Config(a, c, r, s) for a in args.algos for c in args.channels for r in args.reference for s in args.scenarios]
    timesteps = parse_timesteps(args.timesteps)
    extra = shlex.split(args.train_args)
    for flag in extra:
        if flag.split("=")[0] in GRID_FLAGS:
            raise SystemExit(f"--train-args: {flag} is set by the sweep's grid (use --algos, --channels, --reference, "
                             f"--scenarios, --seeds, --timesteps, --num-envs)")
    evaluation = dict(seeds=args.eval_seeds, gait_steps=args.eval_gait_steps, seed_base=args.eval_seed_base,
                      scenario=args.eval_scenario)
    specs = []
    for config in configs:
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            argv = ["--algo", config.algo, "--action-mode", config.channels,
                    "--residual-actions" if config.reference == "residual" else "--no-residual-actions",
                    "--scenario", config.scenario, "--seed", str(seed), "--timesteps", str(timesteps[config.algo]),
                    *(["--num-envs", str(args.num_envs)] if args.num_envs is not None else []), *[a for item in config.env for a in ("--env", item)], *extra]
            try:
                parsed = train.parse_args([*argv, "--out", "unused"])
                train.env_kwargs(parsed)
            except SystemExit as e:
                raise SystemExit(f"--train-args {args.train_args!r}: train/train.py refuses {argv} "
                                 f"(its message is above){': ' + str(e.code) if isinstance(e.code, str) else ''}") from None
            if parsed.torch_threads > args.cpus_per_trial:
                raise SystemExit(f"--train-args: --torch-threads {parsed.torch_threads} exceeds --cpus-per-trial "
                                 f"{args.cpus_per_trial}")
            specs.append(dict(kind="learned", name=f"{config.name}_seed{seed}", config=config.name, algo=config.algo,
                              channels=config.channels, reference=config.reference, scenario=config.scenario,
                              seed=seed, train_argv=argv, cpus=args.cpus_per_trial, eval=evaluation))
    baselines = args.baselines if args.baselines is not None else [
        PAPER_NMPC[c].name for c in dict.fromkeys(config.channels for config in configs)]
    for name in dict.fromkeys(baselines):
        specs.append(dict(kind="baseline", name=f"baseline_{name}", config=name, policy=name,
                          channels=BASELINES[name], seed=None, cpus=args.cpus_per_trial, eval=evaluation))
    return specs
