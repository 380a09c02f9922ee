"""Behaviour cloning shared by the distillation (train/distill.py) and the fine-tuning after it
(train/train.py ``--bc``): the expert's labelled states, saved beside a distilled model, and
PPO with a decaying behaviour-cloning term in its loss (as DAPG's augmented policy gradient:
reinforcement learning that starts at the expert and is kept near it while the critic and the
advantages are still poor, then let go).

The term at a PPO gradient step, ``t`` env steps into the fine-tuning::

    weight * 0.5 ** (t / half_life) * mean over a minibatch of the expert's states of |mu(s) - a*(s)|^2

with ``mu`` the Gaussian's mean (PPO's deterministic action) of the state normalised by the run's
VecNormalize statistics and ``a*`` the expert's label (an absolute input, so the policy's actions
must be absolute: ``--no-residual-actions``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3 import PPO


def data_path(model_path: Path) -> Path:
    """The labelled states saved with a distilled model: ``x.zip -> x_bc_data.npz``."""
    return model_path.with_name(f"{model_path.with_suffix('').name}_bc_data.npz")


def save_data(path: Path, obs: np.ndarray, labels: np.ndarray, expert: str) -> None:
    """Raw (unnormalised) observations ``(n, obs_dim)`` and the expert's labels ``(n, action_dim)``."""
    np.savez_compressed(path, obs=np.asarray(obs, np.float32), labels=np.asarray(labels, np.float32),
                        meta=np.array(json.dumps(dict(expert=expert))))


def load_data(path: Path) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """What :func:`save_data` wrote: the observations, the labels and ``{"expert": name}``."""
    with np.load(path) as f:
        return f["obs"], f["labels"], json.loads(str(f["meta"]))


def mean_action(policy: Any, obs: Any) -> Any:
    """The Gaussian's mean (PPO's deterministic action before clipping) of normalised observations."""
    latent_pi, _ = policy.mlp_extractor(policy.extract_features(obs, policy.pi_features_extractor))
    return policy.action_net(latent_pi)


@dataclass(frozen=True)
class BehaviourCloning:
    """The behaviour-cloning term of :class:`BehaviourCloningPPO`'s loss."""

    #: The expert's labelled states (:func:`save_data`; train/distill.py writes
    #: ``final_model_bc_data.npz`` beside its model).
    data: Path
    #: The term's weight at the start of the fine-tuning [-] (default 1.0).
    weight: float = 1.0
    #: Env steps over which the weight halves [env steps] (default 50,000).
    half_life: float = 50_000

    def __post_init__(self) -> None:
        if not (self.weight >= 0 and np.isfinite(self.weight)):
            raise ValueError(f"the behaviour-cloning weight must be finite and non-negative, got {self.weight}")
        if not (self.half_life > 0 and np.isfinite(self.half_life)):
            raise ValueError(f"the behaviour-cloning half-life must be positive [env steps], got {self.half_life}")

    @classmethod
    def parse(cls, spec: str) -> BehaviourCloning:
        """From the command line's ``DATA[,weight=W][,half_life=STEPS]`` (train.py ``--bc``)."""
        data, _, options = spec.partition(",")
        if not data:
            raise ValueError(f"--bc starts with the labelled states' file: DATA[,weight=W][,half_life=STEPS], got {spec!r}")
        return cls(Path(data), **cls.parse_options(options))

    @classmethod
    def parse_options(cls, text: str) -> dict[str, float]:
        """``weight=W,half_life=STEPS`` (each optional, in any order; empty: the defaults) as the
        keywords of this class, checked (distill_study.py's ``--fine-tune-bc``, whose data is each
        distilled model's)."""
        options: dict[str, float] = {}
        for item in text.split(",") if text else []:
            key, sep, value = item.partition("=")
            if not sep or key not in ("weight", "half_life") or key in options:
                raise ValueError(f"the behaviour-cloning term takes weight=W and half_life=STEPS, each once, got {item!r}")
            try:
                options[key] = float(value)
            except ValueError:
                raise ValueError(f"the behaviour-cloning {key} must be a number, got {value!r}") from None
        cls(Path(), **options)  # the values' checks
        return options

    def __str__(self) -> str:
        """The command line's form, which :meth:`parse` reads back."""
        return f"{self.data},weight={self.weight:g},half_life={self.half_life:g}"

    def weight_at(self, steps: int) -> float:
        """The weight ``steps`` env steps into the fine-tuning."""
        return self.weight * 0.5 ** (steps / self.half_life)


class BehaviourCloningPPO(PPO):
    """PPO with :class:`BehaviourCloning`'s term (:meth:`set_behaviour_cloning`; plain PPO until
    then). SB3's ``PPO.train`` runs unchanged: at each of its gradient steps the term's gradient on
    a minibatch of the expert's states joins the PPO loss's just before the optimiser's step, and
    the sum is clipped to ``max_grad_norm`` again. The saved model is a plain PPO checkpoint (the
    term and its data are not saved); ``train/bc_loss`` and ``train/bc_weight`` are logged."""

    _bc: BehaviourCloning | None = None

    def set_behaviour_cloning(self, bc: BehaviourCloning) -> None:
        import torch

        obs, labels, _ = load_data(bc.data)
        obs_dim, action_dim = self.observation_space.shape[0], self.action_space.shape[0]
        if obs.ndim != 2 or obs.shape[1] != obs_dim or labels.shape != (len(obs), action_dim) or len(obs) == 0:
            raise ValueError(f"{bc.data}: states {obs.shape} and labels {labels.shape} do not fit this env's "
                             f"observations ({obs_dim},) and actions ({action_dim},)")
        self._bc = bc
        self._bc_obs = obs
        self._bc_labels = torch.as_tensor(labels)
        self._bc_start = self.num_timesteps
        self._bc_rng = np.random.default_rng(self.seed)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_bc", "_bc_obs", "_bc_labels", "_bc_start", "_bc_rng"]

    def train(self) -> None:
        if self._bc is None:
            return super().train()
        import torch

        weight = self._bc.weight_at(self.num_timesteps - self._bc_start)
        normalize = self.get_vec_normalize_env()
        obs = torch.as_tensor(normalize.normalize_obs(self._bc_obs) if normalize is not None else self._bc_obs)
        optimizer = self.policy.optimizer
        ppo_step, own_step = optimizer.step, "step" in vars(optimizer)
        losses: list[float] = []

        def step_with_bc(*args: Any, **kwargs: Any) -> Any:
            idx = torch.as_tensor(self._bc_rng.integers(len(obs), size=self.batch_size))
            loss = torch.mean((mean_action(self.policy, obs[idx]) - self._bc_labels[idx]) ** 2)
            (weight * loss).backward()
            torch.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            losses.append(loss.item())
            return ppo_step(*args, **kwargs)

        optimizer.step = step_with_bc  # type: ignore[method-assign]
        try:
            super().train()
        finally:
            if own_step:
                optimizer.step = ppo_step  # type: ignore[method-assign]
            else:
                del optimizer.step  # the class's step again
        self.logger.record("train/bc_weight", weight)
        if losses:
            self.logger.record("train/bc_loss", float(np.mean(losses)))
