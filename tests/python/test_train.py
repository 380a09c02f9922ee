"""Smoke tests of train/: a short training run, save and reload, and the benchmark's numbers."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import stable_baselines3  # noqa: F401
import matplotlib  # noqa: F401
from thruster_biped.train import animate, benchmark, figures
from thruster_biped.train import training as train


def test_train_save_reload_and_benchmark(tmp_path: Path) -> None:
    args = train.parse_args(["--timesteps", "2048", "--num-envs", "4", "--n-steps", "128", "--batch-size", "128",
                             "--out", str(tmp_path / "ppo"), "--no-progress-bar", "--checkpoint-every", "1024"])
    final = train.train(args)
    assert final.exists() and train.vecnormalize_path(final).exists()
    assert sorted(p.name for p in (tmp_path / "ppo" / "checkpoints").iterdir())  # checkpoints with statistics
    # Each checkpoint's training wall time (train/curves.py draws against it).
    times = json.loads((tmp_path / "ppo" / "checkpoints" / "times.json").read_text())
    assert [t["timesteps"] for t in times] == [1024, 2048]
    assert 0 < times[0]["seconds"] < times[1]["seconds"]
    assert all((tmp_path / "ppo" / "checkpoints" / f"ppo_{t['timesteps']}_steps.zip").is_file() for t in times)
    # Resume from a checkpoint with its statistics.
    checkpoint = next((tmp_path / "ppo" / "checkpoints").glob("ppo_*_steps.zip"))
    resumed = train.train(train.parse_args(["--resume", str(checkpoint), "--timesteps", "512", "--num-envs", "4",
                                            "--out", str(tmp_path / "resumed"), "--no-progress-bar"]))
    assert resumed.exists()
    results = benchmark.main(["--policies", str(final), "nmpc", "zero", "--seeds", "3", "--gait-steps", "3",
                              "--out", str(tmp_path / "bench")])
    saved = json.loads((tmp_path / "bench" / "results.json").read_text())
    assert [r["policy"] for r in saved] == [str(final), "nmpc", "zero"]
    assert (tmp_path / "bench" / "benchmark.png").stat().st_size > 1000
    nmpc, zero = results[1], results[2]
    assert nmpc.success_rate == 1.0 and nmpc.violation_fraction == 0.0
    assert zero.success_rate == 0.0 and zero.thrust_impulse_per_step == 0.0
    # The deployed (exported) policy is the trained one.
    learned = benchmark.LearnedPolicy(final)
    probe = np.random.default_rng(0).standard_normal((32, *learned.model.observation_space.shape)).astype(np.float32)
    np.testing.assert_allclose(learned.predict(probe)[0], learned.sb3_predict(probe)[0], atol=2e-5)
    assert all(np.isfinite(r.latency_single_ms) and r.latency_single_ms > 0 for r in results)  # speed: docs/benchmarks.md
    # The paper's figures for the learned policy beside the NMPC.
    paths = figures.main(["--steps", "2", "--policies", "nmpc", str(final), "--out", str(tmp_path / "figures")])
    assert [p.stat().st_size > 10_000 for p in paths] == [True] * 4


def test_benchmark_numbers_match_a_direct_rollout() -> None:
    """The benchmark's figures for one seed, recomputed by stepping a single env by hand."""
    import thruster_biped
    from thruster_biped import NmpcPolicy

    result = benchmark.evaluate("nmpc", seeds=1, gait_steps=3, seed_base=42)
    env = thruster_biped.ThrusterBipedEnv(max_gait_steps=3, reset_noise_scale=0.05)
    policy = NmpcPolicy(env)
    obs, _ = env.reset(seed=42)
    errors, impulse, margin, done = [], 0.0, np.inf, False
    while not done:
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        margin = min(margin, info["min_friction_margin"])
        impulse += abs(info["thrust"][0]) * 0.002
        if info["window_end"]:
            errors.append(np.sqrt(info["invariance_error"]))
        done = terminated or truncated
    assert truncated and not terminated and result.success_rate == 1.0
    assert result.mean_invariance == pytest.approx(np.mean(errors), rel=1e-12)
    assert result.min_friction_margin == pytest.approx(margin, rel=1e-12)
    assert result.thrust_impulse_per_step == pytest.approx(impulse / info["gait_steps"], rel=1e-12)


def test_figure_script_writes_non_empty_pngs(tmp_path: Path) -> None:
    paths = figures.main(["--steps", "2", "--policies", "default", "--out", str(tmp_path)])
    assert len(paths) == 4
    for p in paths:
        assert p.stat().st_size > 10_000, p
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_animation_writes_a_gif_covering_the_walk(tmp_path: Path) -> None:
    from PIL import Image

    out = animate.main(["--steps", "1", "--policy", "default", "--out", str(tmp_path / "walk.gif")])
    with Image.open(out) as gif:
        assert gif.size == (480, 360)
        assert gif.n_frames > 20  # one per 10 ms over a ~0.25 s gait step


@pytest.mark.parametrize("algo", ["PPO", "A2C", "SAC"])
def test_exported_policy_matches_sb3_predict(algo: str, tmp_path: Path) -> None:
    """The natively evaluated export of an SB3 policy gives SB3's deterministic actions, with and
    without VecNormalize statistics, in thrust and full mode, and survives save/load."""
    import gymnasium as gym
    import stable_baselines3
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from thruster_biped import ExportedPolicy, InvalidParameterError

    for mode in ("thrust", "full"):
        env = gym.make("ThrusterBiped-v0", action_mode=mode)
        model = getattr(stable_baselines3, algo)("MlpPolicy", env, seed=1, device="cpu")
        norm = VecNormalize(DummyVecEnv([lambda: gym.make("ThrusterBiped-v0", action_mode=mode)]))
        rng = np.random.default_rng(3)
        norm.obs_rms.mean = rng.standard_normal(env.observation_space.shape)
        norm.obs_rms.var = rng.uniform(0.1, 4.0, env.observation_space.shape)
        obs = (norm.obs_rms.mean + rng.standard_normal((64, *env.observation_space.shape))).astype(np.float32)
        for stats in (None, norm):
            exported = ExportedPolicy.from_sb3(model, stats)
            expected, _ = model.predict(stats.normalize_obs(obs) if stats else obs, deterministic=True)
            got, _ = exported.predict(obs)
            assert got.shape == expected.shape == (64, env.action_space.shape[0]) and got.dtype == np.float32
            np.testing.assert_allclose(got, expected, atol=2e-5)
            single, _ = exported.predict(obs[0])
            np.testing.assert_allclose(single, got[0], atol=1e-7)
        exported.save(tmp_path / f"{algo}_{mode}.npz")
        again = ExportedPolicy.load(tmp_path / f"{algo}_{mode}.npz")
        np.testing.assert_array_equal(again.predict(obs)[0], exported.predict(obs)[0])
        with pytest.raises(InvalidParameterError):
            exported.predict(obs[0, :5])
        with pytest.raises(InvalidParameterError):
            exported.predict(obs, deterministic=False)


def test_full_mode_training_with_the_defaults_beats_falling_at_once(tmp_path: Path) -> None:
    """train.py's defaults (the paper's channels, residual actions): a short run gives a policy
    whose return is far above that of a policy that falls at once, and that completes gait steps."""
    import thruster_biped

    args = train.parse_args(["--timesteps", "8192", "--num-envs", "8", "--out", str(tmp_path / "full"),
                             "--no-progress-bar", "--max-gait-steps", "5"])
    assert args.action_mode == "full" and args.residual_actions
    final = train.train(args)
    learned = benchmark.LearnedPolicy(final)
    assert learned.env_kwargs["residual"] == thruster_biped.Residual().as_dict() and learned.env_kwargs["action_mode"] == "full"

    def episode_return(policy, env, seed: int) -> tuple[float, int]:
        obs, _ = env.reset(seed=seed)
        total, done, info = 0.0, False, {}
        while not done:
            action, _ = policy(obs)
            obs, reward, terminated, truncated, info = env.step(action)
            total += reward
            done = terminated or truncated
        return total, info["gait_steps"]

    env = thruster_biped.ThrusterBipedEnv(max_gait_steps=5, reset_noise_scale=0.05, **learned.env_kwargs)
    absolute = thruster_biped.ThrusterBipedEnv(max_gait_steps=5, action_mode="full")
    learned_runs = [episode_return(learned.predict, env, s) for s in range(4)]
    falling = [episode_return(lambda o: (np.array([-1.0, 1.0, 1.0]), None), absolute, s) for s in range(4)]
    assert max(r for r, _ in falling) < -5.0  # the termination penalty
    assert np.mean([r for r, _ in learned_runs]) > np.mean([r for r, _ in falling]) + 5.0
    assert np.mean([steps for _, steps in learned_runs]) >= 2
