"""RL Zoo trains ThrusterBiped-v0 with the shipped hyperparameters (train/hyperparams/ppo.yml),
and train/benchmark.py loads the model it saves."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import thruster_biped

from helpers import TRAIN

# Not imported here: importing rl_zoo3 patches gymnasium's TimeLimit (its info gains
# "TimeLimit.truncated") for the rest of the test session.
# The test extra declares it: a machine without it fails here, never skips.
assert importlib.util.find_spec("rl_zoo3") is not None, "rl_zoo3 is missing: bash scripts/install.sh test"
import stable_baselines3  # noqa: F401
from thruster_biped.train import benchmark, training

CONF = TRAIN / "hyperparams" / "ppo.yml"
# The README's command; RL Zoo does not give the file's env_kwargs to its evaluation env.
EVAL_ENV_KWARGS = ["action_mode:'full'", "residual:dict()", "max_gait_steps:20", "reset_noise_scale:0.05"]


def test_rl_zoo_trains_with_the_shipped_hyperparameters(tmp_path: Path) -> None:
    import yaml

    with open(CONF) as f:
        shipped = yaml.safe_load(f)[thruster_biped.ENV_ID]
    # The file is train/train.py's defaults (the shipped recipe), key by key.
    defaults = training.parse_args([])
    assert (shipped["n_envs"], shipped["n_steps"], shipped["batch_size"], shipped["n_epochs"]) == (
        defaults.num_envs, defaults.n_steps, defaults.batch_size, defaults.n_epochs)
    assert (shipped["learning_rate"], shipped["gamma"]) == (defaults.learning_rate, defaults.gamma)
    assert defaults.log_std_init is None and shipped["policy_kwargs"] == "dict(log_std_init=-1)"  # train.py's -1 for PPO
    # One rollout of the shipped size, evaluated twice for one episode.
    rollout = shipped["n_envs"] * shipped["n_steps"]
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", thruster_biped.ENV_ID,
           "--gym-packages", "thruster_biped", "--conf-file", str(CONF), "--num-threads", "1", "--seed", "0",
           "-n", str(rollout), "--eval-freq", str(rollout // 2), "--eval-episodes", "1", "--log-folder", str(tmp_path),
           "--eval-env-kwargs", *EVAL_ENV_KWARGS]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert f"Loading hyperparameters from: {CONF}" in run.stdout
    assert "Using 'default' hyperparameters" not in run.stdout
    assert f"Using {shipped['n_envs']} environments" in run.stdout and "Eval num_timesteps=" in run.stdout

    folder = tmp_path / "ppo" / f"{thruster_biped.ENV_ID}_1"
    model_path = folder / f"{thruster_biped.ENV_ID}.zip"
    saved = benchmark.rl_zoo_config(folder / thruster_biped.ENV_ID / "config.yml")
    for key in ("n_envs", "n_steps", "batch_size", "n_epochs", "learning_rate", "gamma", "normalize", "policy_kwargs", "env_kwargs"):
        assert saved[key] == shipped[key], key
    assert shipped["env_kwargs"]["action_mode"] == "full" and shipped["env_kwargs"]["residual"] == {}

    # What trained: PPO with the file's rollout and initial log std, on the file's env (full,
    # residual), normalised; train/benchmark.py rebuilds that env and deploys the policy.
    policy = benchmark.LearnedPolicy(model_path)
    assert (policy.model.n_steps, policy.model.n_envs, policy.model.batch_size, policy.model.n_epochs) == (
        shipped["n_steps"], shipped["n_envs"], shipped["batch_size"], shipped["n_epochs"])
    log_std = policy.model.policy.log_std.detach().numpy()
    assert log_std.shape == (3,) and np.allclose(log_std, -1.0, atol=0.1)  # SB3's default is 0
    assert policy.env_kwargs == {"action_mode": "full", "residual": {}}
    assert policy.normalizer is not None and policy.normalizer.obs_rms.mean.shape == (18,)
    result = benchmark.evaluate(str(model_path), seeds=2, gait_steps=2, time_single_call=False)
    assert result.episodes == 2 and np.isfinite(result.latency_ms)
