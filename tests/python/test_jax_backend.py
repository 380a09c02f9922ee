"""train.py's --backend jax (sbx's PPO, thruster_biped.train.jax_backend): its compiled rollouts and
update are sbx's algorithm, its checkpoints are SB3 PPO checkpoints that act as the JAX model does,
it resumes from and into torch, and a seed gives the same network bit for bit."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

import jax
import sbx
from sbx.common.on_policy_algorithm import OnPolicyAlgorithmJax
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from thruster_biped.sb3 import ThrusterBipedVecEnv
from thruster_biped.train import benchmark
from thruster_biped.train import jax_backend
from thruster_biped.train import training as train
from thruster_biped.train.jax_backend import JaxPPO

SMALL = ["--timesteps", "1024", "--num-envs", "4", "--n-steps", "64", "--batch-size", "64", "--no-progress-bar"]


def _train(out: Path, *flags: str) -> Path:
    return train.train(train.parse_args([*SMALL, "--backend", "jax", "--out", str(out), *flags]))


class SbxLoops(JaxPPO):
    """JaxPPO with sbx's own rollout collection and update: one call from Python per step and per minibatch."""

    collect_rollouts = OnPolicyAlgorithmJax.collect_rollouts
    train = sbx.PPO.train


def _learn(algo: type[JaxPPO], batch_size: int) -> tuple[JaxPPO, VecNormalize]:
    # max_episode_steps=5: truncations in every rollout, whose rewards are bootstrapped with a value.
    env = VecNormalize(VecMonitor(ThrusterBipedVecEnv(num_envs=8, seed=0, max_episode_steps=5)))
    model = algo("MlpPolicy", env, n_steps=32, batch_size=batch_size, n_epochs=3, seed=0,
                 policy_kwargs=dict(log_std_init=-1.0))
    model.learn(8 * 32 * 3)
    return model, env


@pytest.mark.parametrize("batch_size", [128, 96])  # 96 does not divide the rollout: sbx's update
@pytest.mark.filterwarnings("ignore:You have specified a mini-batch size of 96")
def test_the_compiled_rollouts_and_update_are_sbx_s_ppo(batch_size: int) -> None:
    compiled_before = jax_backend._update._cache_size()
    fast, fast_env = _learn(JaxPPO, batch_size)
    reference, reference_env = _learn(SbxLoops, batch_size)
    # The same minibatches in the same order, the same exploration noise: the same network, to
    # float rounding (XLA fuses the one compiled step differently from sbx's separate calls).
    for mine, theirs in zip(jax.tree.leaves(jax.device_get(fast._params())),
                            jax.tree.leaves(jax.device_get(reference._params()))):
        np.testing.assert_allclose(mine, theirs, rtol=0, atol=1e-6)
    np.testing.assert_allclose(fast_env.obs_rms.mean, reference_env.obs_rms.mean, rtol=0, atol=1e-6)
    assert fast.num_timesteps == reference.num_timesteps == 8 * 32 * 3
    assert fast.ep_info_buffer and len(fast.ep_info_buffer) == len(reference.ep_info_buffer)
    # Three updates, one compilation (the parameters start with the types the update returns).
    assert jax_backend._update._cache_size() - compiled_before == (1 if batch_size == 128 else 0)


def test_a_jax_checkpoint_is_an_sb3_ppo_that_acts_as_the_jax_model(tmp_path: Path) -> None:
    final = _train(tmp_path / "jax", "--checkpoint-every", "512")
    times = json.loads((tmp_path / "jax" / "checkpoints" / "times.json").read_text())
    assert [t["timesteps"] for t in times] == [512, 1024]
    assert json.loads((tmp_path / "jax" / "run.json").read_text())["backend"] == "jax"
    learned = benchmark.LearnedPolicy(final)  # SB3's PPO.load, and the export checked against it
    assert learned.model.num_timesteps == 1024 and learned.model.n_steps == 64 and learned.model.batch_size == 64
    probe = np.random.default_rng(0).standard_normal((32, *learned.model.observation_space.shape)).astype(np.float32)
    normalized = learned.normalizer.normalize_obs(probe)
    jax_model = JaxPPO.load(final, env=ThrusterBipedVecEnv(num_envs=1, **learned.env_kwargs))
    np.testing.assert_allclose(jax_model.predict(normalized, deterministic=True)[0],
                               learned.model.predict(normalized, deterministic=True)[0], atol=1e-5)
    np.testing.assert_allclose(learned.predict(probe)[0], learned.sb3_predict(probe)[0], atol=2e-5)
    assert learned.model.policy.log_std.detach().numpy() == pytest.approx(-1.0, abs=0.05)  # train.py's log_std_init


def test_jax_resumes_a_torch_checkpoint_and_torch_a_jax_one(tmp_path: Path) -> None:
    torch_final = train.train(train.parse_args([*SMALL, "--out", str(tmp_path / "torch")]))
    resumed = _train(tmp_path / "jax", "--resume", str(torch_final), "--timesteps", "256")
    back = train.train(train.parse_args([*SMALL, "--resume", str(resumed), "--timesteps", "256",
                                         "--out", str(tmp_path / "torch2")]))
    steps = [benchmark.LearnedPolicy(p).model.num_timesteps for p in (torch_final, resumed, back)]
    assert steps == [1024, 1024 + 256, 1024 + 512]


def test_a_seed_gives_the_same_jax_network_bit_for_bit(tmp_path: Path) -> None:
    weights = []
    for run in ("a", "b", "c"):
        final = _train(tmp_path / run, "--seed", "1" if run == "c" else "0")
        with zipfile.ZipFile(final) as z:
            weights.append(z.read("policy.pth"))
    assert weights[0] == weights[1]
    assert weights[0] != weights[2]


@pytest.mark.parametrize("flags, message", [
    (["--algo", "sac"], "--backend jax trains PPO"),
    (["--no-residual-actions", "--bc", "missing.npz"], "--backend torch"),
])
def test_jax_backend_rejects_what_it_cannot_train(flags: list[str], message: str,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        train.parse_args(["--backend", "jax", *flags])
    assert message in capsys.readouterr().err
