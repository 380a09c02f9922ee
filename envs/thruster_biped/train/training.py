"""Train a DS policy on ThrusterBiped-v0 with Stable-Baselines3.

By default in the paper's channels (thrust and hip torques) with residual actions around the
built-in reference (the default thrust law, the window's virtual-constraint torques); PPO with
SB3's hyperparameters but 64 envs of 64-step rollouts, 512-sample minibatches and ``log_std_init``
-1 (the fast recipe: docs/benchmarks.md's "Time to a policy that walks"). The native Rust
vector env through the SB3 adapter, VecMonitor and VecNormalize; checkpoints with their
normalisation statistics; TensorBoard logs (when tensorboard is installed); resumable (the env is
rebuilt from this call's arguments, so pass the same channel flags as the run resumed).

    python train/train.py --timesteps 600000 --out runs/full
    python train/train.py --action-mode thrust --scenario robust --out runs/thrust_robust
    python train/train.py --action-mode thrust --thrusters pair --thrust-phases gait --scenario hard-pushes --out runs/gait
    python train/train.py --resume runs/full/final_model.zip --timesteps 100000 --out runs/full2
    python train/train.py --resume runs/distill/final_model.zip --no-residual-actions --freeze-normalization \
        --bc runs/distill/final_model_bc_data.npz,weight=10 --learning-rate 3e-5 --out runs/distill-ppo

Outputs in ``--out``: ``final_model.zip`` and ``final_model_vecnormalize.pkl``,
``checkpoints/<algo>_<steps>_steps.zip`` with ``<algo>_vecnormalize_<steps>_steps.pkl`` and their
training wall times (``checkpoints/times.json``), ``tb/`` (TensorBoard) and ``run.json`` (the arguments and the env keywords, written when training
starts and completed at its end; train/benchmark.py rebuilds the policy's env from it).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
from pathlib import Path
from typing import Any

from stable_baselines3 import PPO, SAC
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback
try:  # SB3 >= 2.6; get_schedule_fn before (deprecated since)
    from stable_baselines3.common.utils import FloatSchedule as schedule
except ImportError:  # pragma: no cover
    from stable_baselines3.common.utils import get_schedule_fn as schedule
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

import thruster_biped
from thruster_biped.sb3 import GroupedVecEnv, ThrusterBipedVecEnv

from thruster_biped.train.behaviour_cloning import BehaviourCloning, BehaviourCloningPPO
from thruster_biped.train.scenarios import TRAINING, TRAINING_GROUPS

ALGORITHMS = {"ppo": PPO, "sac": SAC}
#: The defaults that depend on the algorithm: PPO's fast recipe (docs/benchmarks.md, "Time to a
#: policy that walks"); SAC's take one gradient step per vector step, so fewer envs.
ALGORITHM_DEFAULTS = {"ppo": dict(num_envs=64, batch_size=512), "sac": dict(num_envs=16, batch_size=256)}


def _behaviour_cloning(spec: str) -> BehaviourCloning:
    try:
        return BehaviourCloning.parse(spec)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", choices=sorted(ALGORITHMS), default="ppo", help="learning algorithm (default: ppo)")
    p.add_argument("--backend", choices=["torch", "jax"], default="torch",
                   help="PPO's learner: SB3's own (torch) or SB3's JAX version, sbx, whose update XLA compiles (jax: "
                        "pip install \"thruster_biped[jax]\"; thruster_biped.train.jax_backend); both write SB3 PPO "
                        "checkpoints (default: torch)")
    p.add_argument("--timesteps", type=int, default=200_000, help="environment steps to train for (default: 200000)")
    p.add_argument("--num-envs", type=int, default=None,
                   help="sub-environments of the native vector env (default: 64 for PPO, 16 for SAC)")
    p.add_argument("--seed", type=int, default=0, help="seed of the envs and the learner (default: 0)")
    p.add_argument("--action-mode", choices=["thrust", "full"], default="full",
                   help="env action channels: thrust and hip torques (full, the paper's) or thrust only (default: full)")
    p.add_argument("--residual-actions", action=argparse.BooleanOptionalAction, default=True,
                   help="actions are corrections around the built-in reference (default law thrust, virtual-constraint "
                        "torques) rather than absolute inputs (default: on)")
    p.add_argument("--residual-thrust-scale", type=float, default=None, help="largest thrust correction [N] (default: the env's)")
    p.add_argument("--residual-torque-scale", type=float, default=None, help="largest hip-torque correction [N m] (default: the env's)")
    p.add_argument("--residual-single-support", choices=["off", "guard"], default=None,
                   help="reference of residual actions in single support with --thrust-phases gait: the thrusters off, or the "
                        "NMPC baseline's stance guard, so that the policy corrects the baseline (default: the env's, off)")
    p.add_argument("--residual-window", choices=["default", "nmpc"], default=None,
                   help="reference of residual actions in the DS window: the default thrust law and the built-in torques, or "
                        "the NMPC baseline's inputs, so that the policy corrects the baseline (default: the env's, default)")
    p.add_argument("--residual-shield", action=argparse.BooleanOptionalAction, default=None,
                   help="apply a correction only where it keeps the margins of a reference that has them (the guard of "
                        "--residual-single-support guard, the NMPC of --residual-window nmpc), the reference's input "
                        "otherwise (default: off)")
    p.add_argument("--thrusters", default="paper",
                   help='thruster set: "paper" (one, along the torso) or "pair" (two, 30 degrees either side) (default: paper)')
    p.add_argument("--thrust-phases", choices=["window", "gait"], default="window",
                   help="when the thrusters act: the DS window only (the paper) or the whole gait (default: window)")
    p.add_argument("--scenario", choices=list(TRAINING), default="nominal",
                   help="training conditions (train/scenarios.py's TRAINING): nominal; mismatch (plant masses, lengths, "
                        "friction and thrust limit drawn per episode); pushes (a push of up to 0.03 N s each single "
                        "support); noise (the noise scenario's sensor noise); robust (mismatch and pushes); hard-pushes "
                        "(pushes of up to 0.04 N s); strong-pushes (pushes of up to 0.10 N s); robust-gait-strong-pushes "
                        "(the pair robot's: mismatch, pushes of up to 0.06 N s and, in groups of envs, up to 0.12 N s, "
                        "a ground of friction 0.26 and "
                        "single-support torque limits) (default: nominal)")
    p.add_argument("--env", dest="env_overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="any other env keyword, VALUE as JSON (e.g. --env invariance_weight=100 --env push_probability=1); repeatable")
    p.add_argument("--log-std-init", type=float, default=None,
                   help="initial log standard deviation of the Gaussian policy (default: -1 for PPO, so that the untrained "
                        "policy's corrections spread over a third of their range; SB3's -3 for SAC)")
    p.add_argument("--max-gait-steps", type=int, default=20, help="gait steps per episode before truncation (default: 20)")
    p.add_argument("--reset-noise-scale", type=float, default=0.05, help="relative noise on the initial joint velocities (default: 0.05)")
    p.add_argument("--learning-rate", type=float, default=None,
                   help="learning rate (default: 3e-4; with --resume, the resumed model's)")
    p.add_argument("--n-steps", type=int, default=64, help="PPO: rollout length per env (default: 64)")
    p.add_argument("--batch-size", type=int, default=None, help="minibatch size (default: 512 for PPO, 256 for SAC)")
    p.add_argument("--n-epochs", type=int, default=10, help="PPO: passes over each rollout in the update (default: 10)")
    p.add_argument("--gamma", type=float, default=0.99, help="discount factor (default: 0.99)")
    p.add_argument("--checkpoint-every", type=int, default=50_000, help="environment steps between checkpoints (default: 50000)")
    p.add_argument("--out", type=Path, default=Path("runs/ppo"), help="output folder (default: runs/ppo)")
    p.add_argument("--resume", type=Path, default=None, help="continue from this model .zip (its VecNormalize statistics next to it)")
    p.add_argument("--freeze-normalization", action="store_true",
                   help="keep the VecNormalize statistics of --resume as they are (the observations' and the "
                        "returns'), as fine-tuning a distilled network needs: its inputs are defined by them")
    p.add_argument("--bc", type=_behaviour_cloning, default=None, metavar="DATA[,weight=W][,half_life=STEPS]",
                   help="PPO: add a decaying behaviour-cloning term to the loss, on the expert's labelled states in DATA "
                        "(train/distill.py's final_model_bc_data.npz; thruster_biped.train.behaviour_cloning), of weight "
                        f"W at the start (default {BehaviourCloning.weight:g}) halving every STEPS env steps (default "
                        f"{BehaviourCloning.half_life:g}); the labels are absolute inputs, so with --no-residual-actions "
                        "(default: none)")
    p.add_argument("--device", default="cpu", help="torch device (default: cpu)")
    p.add_argument("--torch-threads", type=int, default=1,
                   help="torch's intra-op threads (default: 1: the network is small, and more threads contend with the "
                        "vector env's for the cores)")
    p.add_argument("--progress-file", default=None, metavar="PATH",
                   help="where to write the training's progress (env steps done, the target, seconds) after every "
                        "rollout; '{seed}' is replaced by the seed (default: progress.json in --out)")
    p.add_argument("--progress-bar", action=argparse.BooleanOptionalAction, default=None,
                   help="show a progress bar (default: when standard error is a terminal)")
    args = p.parse_args(argv)
    if args.freeze_normalization and args.resume is None:
        p.error("--freeze-normalization keeps the statistics of --resume: give --resume")
    if args.backend == "jax":
        if args.algo != "ppo":
            p.error(f"--backend jax trains PPO: --algo ppo, got {args.algo}")
        if args.bc is not None:
            p.error("--bc adds its term to torch PPO's loss: --backend torch")
    if args.bc is not None:
        if args.algo != "ppo":
            p.error(f"--bc adds its term to PPO's loss: --algo ppo, got {args.algo}")
        if args.residual_actions:
            p.error("--bc's labels are absolute inputs: give --no-residual-actions")
    if args.learning_rate is None and args.resume is None:
        args.learning_rate = 3e-4
    for key, value in ALGORITHM_DEFAULTS[args.algo].items():
        if getattr(args, key) is None:
            setattr(args, key, value)
    return args


class ProgressFile(BaseCallback):
    """Writes ``progress.json`` (env steps done, the target, seconds since the start) into the run
    folder after every rollout, so that a driver running trainings in other processes (the main
    job) can show their progress."""

    def __init__(self, path: Path, total: int) -> None:
        super().__init__()
        self.path, self.total, self.t0 = path, total, time.perf_counter()

    def _write(self) -> None:
        record = dict(timesteps=int(self.num_timesteps), total=self.total, seconds=time.perf_counter() - self.t0)
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(record))
        tmp.replace(self.path)

    def _on_rollout_end(self) -> None:
        self._write()

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        self._write()


class TimedCheckpoints(CheckpointCallback):
    """SB3's checkpoints, each also recorded with the training's wall time when it was saved
    (``checkpoints/times.json``: a list of ``{"timesteps", "seconds"}``), so that a learning curve
    can be drawn against wall time (train/curves.py)."""

    def _init_callback(self) -> None:
        super()._init_callback()
        self.t0 = time.perf_counter()
        self.times: list[dict[str, float]] = []

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq == 0:
            self.times.append(dict(timesteps=int(self.num_timesteps), seconds=time.perf_counter() - self.t0))
        keep_going = super()._on_step()
        if self.n_calls % self.save_freq == 0:
            (Path(self.save_path) / "times.json").write_text(json.dumps(self.times, indent=1))
        return keep_going


def vecnormalize_path(model_path: Path) -> Path:
    """The VecNormalize statistics saved with a model: ``x.zip -> x_vecnormalize.pkl`` for final
    models, ``<algo>_<n>_steps.zip -> <algo>_vecnormalize_<n>_steps.pkl`` for checkpoints."""
    stem = model_path.with_suffix("").name
    if stem.endswith("_steps"):
        prefix, n, _ = stem.rsplit("_", 2)
        return model_path.with_name(f"{prefix}_vecnormalize_{n}_steps.pkl")
    return model_path.with_name(f"{stem}_vecnormalize.pkl")


def env_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """The env keywords of a run (saved in run.json, so the benchmark rebuilds the same env)."""
    kwargs: dict[str, Any] = dict(action_mode=args.action_mode, thrusters=args.thrusters, thrust_phases=args.thrust_phases,
                                  max_gait_steps=args.max_gait_steps,
                                  reset_noise_scale=args.reset_noise_scale, **TRAINING[args.scenario])
    # The residual flags make the env's residual option (thruster_biped.Residual, as a dict in run.json).
    residual = {key: value for key, value in [("thrust_scale", args.residual_thrust_scale), ("torque_scale", args.residual_torque_scale),
                                              ("single_support", args.residual_single_support), ("window", args.residual_window)]
                if value is not None}
    if args.residual_shield:
        residual["shield"] = {}
    if not args.residual_actions and (residual or args.residual_shield):
        raise SystemExit(f"--no-residual-actions takes no other --residual-* option, got {sorted(residual) or ['shield']}")
    kwargs["residual"] = thruster_biped.Residual(**residual).as_dict() if args.residual_actions else None
    for item in args.env_overrides:
        try:
            key, value = env_override(item)
        except ValueError as e:
            raise SystemExit(f"--env {e}") from None
        kwargs[key] = value
    return kwargs


def env_override(item: str) -> tuple[str, Any]:
    """An ``--env KEY=VALUE`` item: the keyword and its value (JSON, else the bare string, e.g.
    ``action_mode=full``); ``ValueError`` without ``=``. The env checks the keyword itself."""
    key, sep, value = item.partition("=")
    if not sep:
        raise ValueError(f"expects KEY=VALUE, got {item!r}")
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        return key, value


def env_groups(args: argparse.Namespace) -> list[dict[str, Any]]:
    """The keywords of each group of training envs: one group, or the scenario's TRAINING_GROUPS."""
    kwargs = env_kwargs(args)
    return [{**kwargs, **group} for group in TRAINING_GROUPS.get(args.scenario, ({},))]


def run_record(args: argparse.Namespace) -> dict[str, Any]:
    """``run.json``'s record of a run: its arguments and env keywords (and groups), from which
    train/benchmark.py rebuilds the policy's env."""
    record: dict[str, Any] = {k: str(v) if isinstance(v, (Path, BehaviourCloning)) else v for k, v in vars(args).items()}
    record["env_kwargs"] = env_kwargs(args)
    if args.scenario in TRAINING_GROUPS:
        record["env_groups"] = env_groups(args)
    return record


def make_env(args: argparse.Namespace) -> ThrusterBipedVecEnv | GroupedVecEnv:
    groups = env_groups(args)
    if len(groups) == 1:
        return ThrusterBipedVecEnv(num_envs=args.num_envs, seed=args.seed, **groups[0])
    if args.num_envs % len(groups):
        raise SystemExit(f"--scenario {args.scenario} splits the envs into {len(groups)} groups: "
                         f"--num-envs must be a multiple of {len(groups)}, got {args.num_envs}")
    size = args.num_envs // len(groups)
    return GroupedVecEnv([ThrusterBipedVecEnv(num_envs=size, **kwargs) for kwargs in groups], seed=args.seed)


def train(args: argparse.Namespace) -> Path:
    import torch

    torch.set_num_threads(args.torch_threads)
    args.out.mkdir(parents=True, exist_ok=True)
    algo = BehaviourCloningPPO if args.bc is not None else ALGORITHMS[args.algo]
    if args.backend == "jax":
        from thruster_biped.train.jax_backend import JaxPPO

        algo = JaxPPO
    venv = VecMonitor(make_env(args))
    tensorboard = str(args.out / "tb") if importlib.util.find_spec("tensorboard") else None
    if args.resume:
        env = VecNormalize.load(str(vecnormalize_path(args.resume)), venv)
        env.training = not args.freeze_normalization
        # A learning rate given with --resume replaces the saved one (fine-tuning a distilled
        # network wants a smaller one than training from scratch).
        custom = ({} if args.learning_rate is None else
                  dict(learning_rate=args.learning_rate, lr_schedule=schedule(args.learning_rate)))
        model = algo.load(args.resume, env=env, device=args.device, tensorboard_log=tensorboard, custom_objects=custom)
    else:
        env = VecNormalize(venv, gamma=args.gamma)
        kwargs = dict(learning_rate=args.learning_rate, batch_size=args.batch_size, gamma=args.gamma, seed=args.seed,
                      device=args.device, tensorboard_log=tensorboard, verbose=0)
        if args.algo == "ppo":
            kwargs.update(n_steps=args.n_steps, n_epochs=args.n_epochs)
        log_std_init = args.log_std_init if args.log_std_init is not None else (-1.0 if args.algo == "ppo" else None)
        if log_std_init is not None:
            kwargs["policy_kwargs"] = dict(log_std_init=log_std_init)
        model = algo("MlpPolicy", env, **kwargs)
    if args.bc is not None:
        model.set_behaviour_cloning(args.bc)
    checkpoints = TimedCheckpoints(
        save_freq=max(args.checkpoint_every // args.num_envs, 1),
        save_path=str(args.out / "checkpoints"),
        name_prefix=args.algo,
        save_vecnormalize=True,
    )
    record = run_record(args)
    # Written before training too, so that checkpoints can be benchmarked while it runs.
    (args.out / "run.json").write_text(json.dumps(record, indent=2))
    wanted = args.progress_bar if args.progress_bar is not None else sys.stderr.isatty()
    progress = wanted and all(importlib.util.find_spec(m) for m in ("tqdm", "rich"))
    t0 = time.perf_counter()
    progress_path = Path(args.progress_file.replace("{seed}", str(args.seed))) if args.progress_file else args.out / "progress.json"
    progress_path.parent.mkdir(parents=True, exist_ok=True)
    progress_file = ProgressFile(progress_path, args.timesteps)
    model.learn(total_timesteps=args.timesteps, callback=[checkpoints, progress_file], progress_bar=progress,
                reset_num_timesteps=args.resume is None)
    elapsed = time.perf_counter() - t0
    final = args.out / "final_model.zip"
    model.save(final)
    env.save(str(vecnormalize_path(final)))
    record.update(train_seconds=elapsed, total_timesteps=int(model.num_timesteps))
    (args.out / "run.json").write_text(json.dumps(record, indent=2))
    print(f"trained {args.algo} for {model.num_timesteps} env steps in {elapsed:.0f} s -> {final}")
    return final


def main(argv: list[str] | None = None) -> Path:
    """``python train/train.py``: trains with the command line's options."""
    return train(parse_args(argv))


if __name__ == "__main__":
    main()
