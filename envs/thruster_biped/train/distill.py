"""Distillation of an NMPC into the network PPO trains: behaviour cloning on the expert's states,
then DAgger (the learner drives, the expert labels every state it visits, the data aggregates).

    python train/distill.py --expert nmpc-full-impact --out runs/distill
    python train/train.py --resume runs/distill/final_model.zip --no-residual-actions --freeze-normalization \\
        --bc runs/distill/final_model_bc_data.npz,weight=10 --learning-rate 3e-5 --timesteps 200000 \\
        --out runs/distill-ppo          # fine-tuning with PPO, from the distilled weights and statistics

The expert is any NMPC baseline of the registry or the shorthand (``nmpc-full-impact``,
``nmpc-full:thrusters=pair,thrust_phases=gait``, ...; train/benchmark.py's names). Its labels are
:meth:`thruster_biped.NmpcPolicy.label`: the NMPC's decision for the state alone, not the running
NMPC's (which depends on a history that the observation does not carry, docs/MODEL.md §12). The
NMPC decides absolute inputs, so the student drives the env with absolute actions
(``residual=None``, train.py's ``--no-residual-actions``) in the expert's channels.

The student is the PPO of train/train.py (its ``MlpPolicy``, ``VecNormalize`` of observations and
rewards, its hyperparameters), so the result is an SB3 checkpoint with its statistics and a
``run.json`` as any training writes: train/benchmark.py evaluates it and exports it as an
:class:`thruster_biped.ExportedPolicy`, train.py ``--resume`` fine-tunes it. Each round fits the
Gaussian's mean to the labels (mean squared error on the observations normalised by the
statistics of every state seen so far), and, in each learner-driven round, the value network to
that round's discounted normalised returns, so that PPO's first updates start from a
critic that knows the distilled policy's returns. The Gaussian's log standard deviation is set to
``--log-std`` at the end: a small initial action noise, so that fine-tuning starts near the
expert.

Writes ``final_model.zip``, ``final_model_vecnormalize.pkl``, ``final_model_bc_data.npz`` (every
labelled state, for the fine-tuning's behaviour-cloning term: train.py ``--bc``), ``run.json``
(train.py's record and ``distill``: the expert, each round's samples, losses and time, the label
time, the wall time and this command's arguments).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from thruster_biped import NmpcOptions, NmpcPolicy
from thruster_biped.train import training
from thruster_biped.train.behaviour_cloning import data_path, mean_action, save_data
from thruster_biped.train.policy_spec import parse_policy
from thruster_biped.train.scenarios import TRAINING, TRAINING_GROUPS


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--expert", default="nmpc-full-impact",
                   help="the NMPC to imitate: a baseline name or shorthand (default: nmpc-full-impact)")
    p.add_argument("--out", type=Path, default=Path("runs/distill"), help="output folder (default: runs/distill)")
    p.add_argument("--seed", type=int, default=0, help="seed of the envs and the network (default: 0)")
    p.add_argument("--num-envs", type=int, default=16, help="sub-environments that collect states (default: 16)")
    p.add_argument("--expert-steps", type=int, default=16_384,
                   help="env steps the expert drives (behaviour cloning's data) (default: 16384)")
    p.add_argument("--rounds", type=int, default=4, help="DAgger rounds after behaviour cloning (default: 4)")
    p.add_argument("--round-steps", type=int, default=16_384, help="env steps the learner drives per round (default: 16384)")
    p.add_argument("--epochs", type=int, default=60, help="passes over the aggregated data per round (default: 60)")
    p.add_argument("--batch-size", type=int, default=256, help="minibatch of the fit (default: 256)")
    p.add_argument("--learning-rate", type=float, default=1e-3, help="Adam's learning rate of the fit (default: 1e-3)")
    p.add_argument("--log-std", type=float, default=-2.5,
                   help="the Gaussian's log standard deviation of the result, the fine-tuning's initial action noise "
                        "(default: -2.5)")
    p.add_argument("--max-gait-steps", type=int, default=None, help="gait steps per episode before truncation "
                   "(default: train/train.py's)")
    p.add_argument("--reset-noise-scale", type=float, default=None, help="relative noise on the initial joint velocities "
                   "(default: train/train.py's)")
    p.add_argument("--scenario", choices=[s for s in TRAINING if s not in TRAINING_GROUPS], default="nominal",
                   help="the conditions the states are collected under, train.py's --scenario (the expert labels each "
                        "state on its own model, as it decides when it drives) (default: nominal)")
    p.add_argument("--label-tolerance", type=float, default=1e-6, help="NmpcPolicy.label's tolerance (default: 1e-6)")
    p.add_argument("--torch-threads", type=int, default=None, help="torch's intra-op threads (default: train/train.py's)")
    args = p.parse_args(argv)
    for name in ("num_envs", "expert_steps", "round_steps", "epochs", "batch_size"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be at least 1, got {getattr(args, name)}")
    if args.rounds < 0:
        p.error(f"--rounds must be non-negative, got {args.rounds}")
    return args


def expert_train_args(args: argparse.Namespace) -> argparse.Namespace:
    """train.py's arguments of the student: the expert's channels with absolute actions, so that
    its ``run.json`` rebuilds the env and ``--resume`` fine-tunes it."""
    spec = parse_policy(args.expert)
    if spec.kind != "nmpc":
        raise SystemExit(f"--expert must be an NMPC (nmpc, nmpc-full, nmpc-impact, nmpc-full-impact, with options), "
                         f"got {args.expert!r} ({spec.kind})")
    env = dict(spec.env_kwargs)
    flags = ["--algo", "ppo", "--action-mode", env.pop("action_mode", "thrust"), "--no-residual-actions",
             "--thrusters", str(env.pop("thrusters", "paper")), "--thrust-phases", env.pop("thrust_phases", "window"),
             "--seed", str(args.seed), "--num-envs", str(args.num_envs), "--out", str(args.out), "--scenario", args.scenario]
    for flag, value in (("--max-gait-steps", args.max_gait_steps), ("--reset-noise-scale", args.reset_noise_scale),
                        ("--torch-threads", args.torch_threads)):
        if value is not None:
            flags += [flag, str(value)]
    for key, value in env.items():
        flags += ["--env", f"{key}={json.dumps(value)}"]
    return training.parse_args(flags)


class Dataset:
    """The aggregated data: every state visited (raw observations) with the expert's label, in the
    order they were visited."""

    def __init__(self) -> None:
        self.obs: list[np.ndarray] = []
        self.labels: list[np.ndarray] = []

    def add(self, obs: np.ndarray, labels: np.ndarray) -> None:
        self.obs.append(np.array(obs, np.float32))
        self.labels.append(np.array(labels, np.float32))

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return np.concatenate(self.obs), np.concatenate(self.labels)


def _value(policy: Any, obs: Any) -> Any:
    _, latent_vf = policy.mlp_extractor(policy.extract_features(obs, policy.vf_features_extractor))
    return policy.value_net(latent_vf).squeeze(-1)


def _regress(predict: Any, params: list[Any], x: Any, y: Any, args: argparse.Namespace,
             rng: np.random.Generator) -> float:
    """``args.epochs`` passes of Adam over shuffled minibatches of the squared error between
    ``predict(x)`` and ``y``, on ``params`` only; the last pass's mean loss."""
    import torch

    optimizer = torch.optim.Adam(params, lr=args.learning_rate)
    loss_of_pass = float("nan")
    for _ in range(args.epochs):
        order = torch.as_tensor(rng.permutation(len(x)))
        losses = []
        for start in range(0, len(x), args.batch_size):
            idx = order[start:start + args.batch_size]
            loss = torch.mean((predict(x[idx]) - y[idx]) ** 2)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            losses.append(loss.item())
        loss_of_pass = float(np.mean(losses))
    return loss_of_pass


def fit(model: Any, normalize: Any, data: Dataset, returns: tuple[np.ndarray, np.ndarray] | None,
        args: argparse.Namespace, rng: np.random.Generator) -> dict[str, float]:
    """One round's fit: the policy's mean to the labels of every state so far and, given the
    learner-driven states with their returns, the value network to them. Returns the last epoch's
    mean losses."""
    import torch

    policy = model.policy
    obs, labels = data.arrays()
    action_mse = _regress(lambda x: mean_action(policy, x),
                          [*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters()],
                          torch.as_tensor(normalize(obs)), torch.as_tensor(labels), args, rng)
    value_mse = float("nan")
    if returns is not None:
        value_mse = _regress(lambda x: _value(policy, x),
                             [*policy.mlp_extractor.value_net.parameters(), *policy.value_net.parameters()],
                             torch.as_tensor(normalize(returns[0])), torch.as_tensor(returns[1]), args, rng)
    return dict(action_mse=action_mse, value_mse=value_mse)


def discounted_returns(rewards: np.ndarray, dones: np.ndarray, last_values: np.ndarray, gamma: float) -> np.ndarray:
    """Per step the discounted sum of the rewards to the episode's end (``rewards``, ``dones``:
    ``(steps, envs)``), bootstrapped with ``last_values`` where the data ends mid-episode."""
    out = np.zeros_like(rewards, dtype=np.float32)
    running = np.asarray(last_values, np.float32)
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running * (1.0 - dones[t])
        out[t] = running
    return out


def distill(args: argparse.Namespace) -> Path:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    targs = expert_train_args(args)
    torch.set_num_threads(targs.torch_threads)
    torch.manual_seed(args.seed)
    started = time.perf_counter()
    args.out.mkdir(parents=True, exist_ok=True)
    raw = training.make_env(targs)
    env = VecNormalize(VecMonitor(raw), gamma=targs.gamma)
    model = PPO("MlpPolicy", env, learning_rate=targs.learning_rate, n_steps=targs.n_steps, batch_size=targs.batch_size,
                n_epochs=targs.n_epochs, gamma=targs.gamma, seed=args.seed, device="cpu", verbose=0,
                policy_kwargs=dict(log_std_init=args.log_std))
    expert = NmpcPolicy(raw.venv, options=NmpcOptions(**parse_policy(args.expert).options))
    rng = np.random.default_rng(args.seed)
    data = Dataset()
    label_seconds = 0.0
    rounds: list[dict[str, Any]] = []
    env.reset()
    # One running decision builds each sub-env's NMPC (the across-impact model is linearised
    # then, once): labels clone it, rather than building a cold NMPC for every state.
    expert.predict(env.get_original_obs())
    low, high = raw.action_space.low, raw.action_space.high

    def label(obs: np.ndarray) -> np.ndarray:
        nonlocal label_seconds
        t0 = time.perf_counter()
        labels, _ = expert.label(obs, tolerance=args.label_tolerance)
        label_seconds += time.perf_counter() - t0
        return labels

    def collect(steps: int, learner_drives: bool) -> tuple[np.ndarray, np.ndarray] | None:
        """Steps the envs ``steps`` env steps, labelling every state; the learner-driven states
        with their discounted normalised returns."""
        visited, rewards, dones = [], [], []
        for _ in range(max(steps // args.num_envs, 1)):
            obs = env.get_original_obs()
            labels = label(obs)
            data.add(obs, labels)
            if learner_drives:
                with torch.no_grad():
                    action = mean_action(model.policy, torch.as_tensor(env.normalize_obs(obs))).numpy()
                action = np.clip(action, low, high)
                visited.append(obs)
            else:
                action = labels
            _, reward, done, _ = env.step(action)
            if learner_drives:
                rewards.append(reward)
                dones.append(done.astype(np.float32))
        if not learner_drives:
            return None
        with torch.no_grad():
            last = _value(model.policy, torch.as_tensor(env.normalize_obs(env.get_original_obs()))).numpy()
        returns = discounted_returns(np.array(rewards), np.array(dones), last, targs.gamma)
        return np.concatenate(visited), returns.reshape(-1)

    for round_index in range(args.rounds + 1):
        learner = round_index > 0
        t0 = time.perf_counter()
        returns = collect(args.round_steps if learner else args.expert_steps, learner)
        losses = fit(model, env.normalize_obs, data, returns, args, rng)
        rounds.append(dict(round=round_index, driver="learner" if learner else "expert", samples=int(sum(map(len, data.obs))),
                           seconds=time.perf_counter() - t0, **losses))
        print(f"round {round_index} ({rounds[-1]['driver']} drives): {rounds[-1]['samples']} labelled states, action MSE "
              f"{losses['action_mse']:.2e}, value MSE {losses['value_mse']:.2e}, {rounds[-1]['seconds']:.0f} s", flush=True)
    with torch.no_grad():
        model.policy.log_std.fill_(args.log_std)
    elapsed = time.perf_counter() - started
    final = args.out / "final_model.zip"
    model.save(final)
    env.save(str(training.vecnormalize_path(final)))
    save_data(data_path(final), *data.arrays(), expert=args.expert)
    record = training.run_record(targs)
    record.update(train_seconds=elapsed, total_timesteps=0,
                  distill=dict(expert=args.expert, rounds=rounds, label_seconds=label_seconds, seconds=elapsed,
                               arguments={k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}))
    (args.out / "run.json").write_text(json.dumps(record, indent=2))
    print(f"distilled {args.expert} in {elapsed:.0f} s ({label_seconds:.0f} s of labels) -> {final}")
    return final


def main(argv: list[str] | None = None) -> Path:
    """``python train/distill.py``: distils with the command line's options."""
    return distill(parse_args(argv))


if __name__ == "__main__":
    main()
