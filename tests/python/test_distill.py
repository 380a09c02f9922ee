"""train/distill.py: behaviour cloning and DAgger from an NMPC into train.py's PPO network; the
result is a checkpoint the benchmark deploys and train.py fine-tunes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from thruster_biped import NmpcPolicy, ThrusterBipedVectorEnv
from thruster_biped.train import benchmark, distill, distill_study, training
from thruster_biped.train.behaviour_cloning import BehaviourCloning


def test_discounted_returns_stop_at_episode_ends_and_bootstrap_the_rest() -> None:
    rewards = np.array([[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]], np.float32)
    dones = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]], np.float32)
    out = distill.discounted_returns(rewards, dones, last_values=np.array([10.0, 0.0]), gamma=0.5)
    # Env 0 ends at step 1: steps 0-1 see 1 + 0.5, step 2 its own reward and the bootstrap.
    np.testing.assert_allclose(out[:, 0], [1.5, 1.0, 1.0 + 0.5 * 10.0])
    np.testing.assert_allclose(out[:, 1], [1.75, 1.5, 1.0])


def test_the_expert_must_be_an_nmpc_and_the_student_drives_absolute_inputs(tmp_path: Path) -> None:
    with pytest.raises(SystemExit, match="must be an NMPC"):
        distill.expert_train_args(distill.parse_args(["--expert", "default", "--out", str(tmp_path)]))
    a = distill.expert_train_args(distill.parse_args(["--expert", "nmpc-full:thrusters=pair,thrust_phases=gait",
                                                      "--out", str(tmp_path)]))
    kwargs = training.env_kwargs(a)
    assert (kwargs["action_mode"], kwargs["thrusters"], kwargs["thrust_phases"], kwargs["residual"]) == (
        "full", "pair", "gait", None)


def test_distillation_imitates_the_expert_and_writes_a_checkpoint_train_py_resumes(tmp_path: Path) -> None:
    out = tmp_path / "distill"
    final = distill.main(["--expert", "nmpc-full-impact", "--out", str(out), "--num-envs", "8", "--expert-steps", "2048",
                          "--rounds", "1", "--round-steps", "1024", "--epochs", "20", "--max-gait-steps", "3"])
    record = json.loads((out / "run.json").read_text())
    rounds = record["distill"]["rounds"]
    assert [r["driver"] for r in rounds] == ["expert", "learner"] and rounds[-1]["samples"] == 2048 + 1024
    assert np.isfinite(rounds[-1]["value_mse"]) and np.isnan(rounds[0]["value_mse"])
    assert rounds[-1]["action_mse"] < 0.05  # the labels lie in [-1, 1]: a mean predictor's MSE is far larger
    # Deployed as any learned policy, in the expert's channels with absolute actions; its actions
    # on fresh states are close to the expert's labels.
    policy = benchmark.LearnedPolicy(final)
    assert policy.env_kwargs["action_mode"] == "full" and policy.env_kwargs["residual"] is None
    envs = ThrusterBipedVectorEnv(num_envs=8, action_mode="full", max_gait_steps=3, reset_noise_scale=0.05)
    obs, _ = envs.reset(seed=123)
    labels, _ = NmpcPolicy(envs, horizon="impact").label(obs)
    actions, _ = policy.predict(obs)
    assert np.mean((actions - labels) ** 2) < 0.05
    assert np.allclose(policy.model.policy.log_std.detach().numpy(), -2.5)
    # Fine-tuning: train.py resumes the distilled checkpoint with its statistics, frozen (they
    # define the network's inputs), and a learning rate of its own.
    tuned = training.train(training.parse_args(["--resume", str(final), "--no-residual-actions", "--timesteps", "512",
                                                "--num-envs", "8", "--out", str(tmp_path / "tuned"), "--no-progress-bar",
                                                "--max-gait-steps", "3", "--freeze-normalization", "--learning-rate", "1e-5"]))
    fine = benchmark.LearnedPolicy(tuned)
    np.testing.assert_array_equal(fine.normalizer.obs_rms.mean, policy.normalizer.obs_rms.mean)
    np.testing.assert_array_equal(fine.normalizer.obs_rms.var, policy.normalizer.obs_rms.var)
    assert fine.model.learning_rate == 1e-5 and fine.model.num_timesteps >= 512
    with pytest.raises(SystemExit):
        training.parse_args(["--freeze-normalization"])  # nothing to keep without --resume


def test_the_distillation_study_benchmarks_expert_distilled_and_fine_tuned(tmp_path: Path,
                                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    fine_tunings: list = []
    train = training.train
    monkeypatch.setattr(training, "train", lambda a: fine_tunings.append(a) or train(a))
    data = distill_study.main(["--seeds", "2", "--fine-tune-steps", "512", "--held-out-seeds", "2", "--gait-steps", "2",
                               "--bootstrap-reps", "200", "--json", str(tmp_path / "d.json"),
                               "--fine-tune-env", "thrust_weight=0.4", "--fine-tune-env", "speed_weight=200",
                               "--scenarios", "delay", "friction=0.24", "--distill-args",
                               "--num-envs 8 --expert-steps 512 --rounds 1 --round-steps 512 --epochs 2 --max-gait-steps 3"])
    assert [r["role"] for r in data["rows"]] == ["expert", "distilled", "fine-tuned", "distilled", "fine-tuned"]
    assert [r["policy"] for r in data["rows"]][:3] == ["nmpc-full-impact", "distilled seed 0", "fine-tuned seed 0"]
    summary = {s["role"]: s for s in data["summary"]}
    assert summary["expert"]["seeds"] == 1 and summary["distilled"]["seeds"] == 2
    # Each seed fine-tuned under the default scenario with the default term, on its own labels.
    assert [(a.scenario, a.bc.weight, a.bc.half_life, a.freeze_normalization) for a in fine_tunings] == \
        [("mismatch", 10.0, 1e6, True)] * 2
    assert len({a.bc.data for a in fine_tunings}) == 2
    assert data["settings"]["fine_tune_scenario"] == "mismatch"
    # The fine-tuning's own env keywords reach each fine-tuning's env.
    assert all(training.env_kwargs(a)["thrust_weight"] == 0.4 and training.env_kwargs(a)["speed_weight"] == 200
               for a in fine_tunings)
    assert data["settings"]["fine_tune_env"] == ["thrust_weight=0.4", "speed_weight=200"]
    for s in summary.values():
        for key in distill_study.SUMMARISED:
            v = s[key]
            assert v["low"] <= v["iqm"] <= v["high"] and np.isfinite(v["iqm"])
    # The fine-tuned policy's time includes its distillation.
    rows = data["rows"]
    assert rows[2]["train_seconds"] > rows[1]["train_seconds"] > 0 and rows[0]["train_seconds"] is None
    assert json.loads((tmp_path / "d.json").read_text())["study"] == "distillation"
    # Every policy under every scenario point named, on the same held-out seeds; the across-impact
    # NMPC cannot be built for the lower friction and says so.
    for r in rows:
        assert [(p["scenario"], p["value"]) for p in r["scenarios"]] == [("delay", 0.0), ("friction", 0.24)]
        assert all(0.0 <= p["success_rate"] <= 1.0 for p in r["scenarios"])
    assert rows[0]["scenarios"][1]["failures"] == {"controller_unavailable": 2}


def test_distillation_collects_its_states_under_a_training_scenario(tmp_path: Path) -> None:
    a = distill.expert_train_args(distill.parse_args(["--scenario", "mismatch", "--out", str(tmp_path)]))
    assert training.env_kwargs(a)["randomize_masses"] == 0.2
    with pytest.raises(SystemExit):  # groups of envs: one NMPC expert cannot label them as one batch
        distill.parse_args(["--scenario", "robust-gait-strong-pushes"])


def test_the_behaviour_cloning_term_halves_and_takes_only_valid_shapes(tmp_path: Path) -> None:
    bc = BehaviourCloning(tmp_path / "d.npz", weight=4.0, half_life=1000)
    assert bc.weight_at(0) == 4.0 and bc.weight_at(1000) == 2.0 and bc.weight_at(3000) == 0.5
    for weight, half_life in ((-1.0, 1000), (float("nan"), 1000), (1.0, 0), (1.0, float("inf"))):
        with pytest.raises(ValueError):
            BehaviourCloning(tmp_path / "d.npz", weight=weight, half_life=half_life)
    for argv in (["--bc", "d.npz"],  # labels of absolute inputs for residual actions
                 ["--bc", "d.npz", "--no-residual-actions", "--algo", "sac"],
                 ["--bc", "d.npz,half_life=-5", "--no-residual-actions"],
                 ["--bc", "d.npz,weight=2,weight=3", "--no-residual-actions"],
                 ["--bc", "d.npz,wieght=2", "--no-residual-actions"],
                 ["--bc", "d.npz,weight=much", "--no-residual-actions"],
                 ["--bc", ",weight=2", "--no-residual-actions"]):
        with pytest.raises(SystemExit):
            training.parse_args(argv)
    assert training.parse_args(["--bc", "d.npz", "--no-residual-actions"]).bc == BehaviourCloning(Path("d.npz"))
    bc = training.parse_args(["--bc", "d.npz,half_life=2e4,weight=10", "--no-residual-actions"]).bc
    assert (bc.data, bc.weight, bc.half_life) == (Path("d.npz"), 10.0, 20_000)
    assert BehaviourCloning.parse(str(bc)) == bc  # run.json records the form that parses back
    assert BehaviourCloning.parse_options("half_life=100") == {"half_life": 100.0}
    assert BehaviourCloning.parse_options("") == {}
    for text in ("weight=-1", "weight=1,weight=2", "halflife=3"):
        with pytest.raises(ValueError):
            BehaviourCloning.parse_options(text)
    with pytest.raises(SystemExit):
        distill_study.parse_args(["--fine-tune-bc", "weight=-1"])
    assert distill_study.parse_args(["--fine-tune-bc", "none"]).fine_tune_bc is None  # PPO alone
    assert distill_study.parse_args([]).fine_tune_bc == distill_study.FINE_TUNE_BC
    for item in ("thrust_weight", "thrust_weigth=0.4"):
        with pytest.raises(SystemExit):
            distill_study.parse_args(["--fine-tune-env", item])


def test_fine_tuning_with_the_behaviour_cloning_term_stays_near_the_expert(tmp_path: Path) -> None:
    """Fine-tuning at a learning rate far too large for PPO alone: with the term, the policy stays
    closer to the expert's labels on the expert's states; either checkpoint is a plain PPO model."""
    from thruster_biped.train.behaviour_cloning import data_path, load_data

    final = distill.main(["--expert", "nmpc-full-impact", "--out", str(tmp_path / "distill"), "--num-envs", "8",
                          "--expert-steps", "1024", "--rounds", "0", "--epochs", "20", "--max-gait-steps", "3"])
    obs, labels, meta = load_data(data_path(final))
    assert meta["expert"] == "nmpc-full-impact" and obs.shape == (1024, 18) and labels.shape == (1024, 3)

    def fine_tune(name: str, *flags: str) -> float:
        tuned = training.train(training.parse_args([
            "--resume", str(final), "--no-residual-actions", "--freeze-normalization", "--timesteps", "1024",
            "--num-envs", "8", "--n-steps", "64", "--out", str(tmp_path / name), "--no-progress-bar",
            "--max-gait-steps", "3", "--learning-rate", "3e-3", *flags]))
        policy = benchmark.LearnedPolicy(tuned)
        actions, _ = policy.predict(obs)
        return float(np.mean((actions - labels) ** 2))

    plain = fine_tune("plain")
    cloned = fine_tune("cloned", "--bc", f"{data_path(final)},weight=100")
    assert cloned < 0.5 * plain, f"action MSE to the labels: PPO alone {plain:.2e}, with the term {cloned:.2e}"
