"""PPO on JAX: SB3's JAX version (`sbx <https://github.com/araffin/sbx>`_), behind SB3's interface,
with checkpoints in SB3's own (torch) format.

train/train.py's ``--backend jax`` (``pip install "thruster_biped[jax]"``). The learner is sbx's
PPO with SB3's network (two hidden layers of 64 tanh units for the policy and the value, a
state-independent log standard deviation) and SB3's orthogonal initialisation, whose small last
layer starts a residual policy at its reference as SB3's does (sbx's own default is off). Its update
is compiled by XLA, so on a small network it costs a fraction of torch's.

:class:`JaxPPO` saves itself as a Stable-Baselines3 ``PPO`` checkpoint: its weights copied into
SB3's ``MlpPolicy`` of the same shape, with its hyperparameters and env steps. So train/benchmark.py
evaluates its checkpoints, :class:`thruster_biped.ExportedPolicy` exports them, and ``--resume``
continues them with either backend, as any training's; the optimiser's moments are not carried over
(neither backend's checkpoint holds the other's).

XLA's CPU client runs one intra-op thread (``XLA_FLAGS``, unless the caller set it before this
module is imported): the network is small, and more threads contend with the vector env's for the
cores, as torch's do (train.py's ``--torch-threads``).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

import jax  # noqa: E402
import numpy as np  # noqa: E402
import sbx  # noqa: E402
import torch  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402

#: The layers of SB3's MlpPolicy and sbx's Actor/Critic that hold the same weights, in order:
#: (sbx network, its Dense layer, SB3's module path).
LAYERS = (
    ("actor", "Dense_0", "mlp_extractor.policy_net.0"),
    ("actor", "Dense_1", "mlp_extractor.policy_net.2"),
    ("actor", "Dense_2", "action_net"),
    ("critic", "Dense_0", "mlp_extractor.value_net.0"),
    ("critic", "Dense_1", "mlp_extractor.value_net.2"),
    ("critic", "Dense_2", "value_net"),
)
#: PPO's hyperparameters that a checkpoint records (the same names in both libraries).
HYPERPARAMETERS = ("learning_rate", "n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "clip_range",
                   "ent_coef", "vf_coef", "max_grad_norm", "normalize_advantage")


class JaxPPO(sbx.PPO):
    """sbx's PPO that saves and loads SB3 ``PPO`` checkpoints (module docstring). Construct it as
    SB3's ``PPO``; ``policy_kwargs`` default to SB3's orthogonal initialisation."""

    def __init__(self, policy: str, env: Any, **kwargs: Any) -> None:
        kwargs.pop("device", None)  # JAX chooses its own device (the CPU here)
        kwargs["policy_kwargs"] = {"ortho_init": True, **(kwargs.get("policy_kwargs") or {})}
        super().__init__(policy, env, **kwargs)

    def _params(self) -> dict[str, Any]:
        return {"actor": jax.device_get(self.policy.actor_state.params)["params"],
                "critic": jax.device_get(self.policy.vf_state.params)["params"]}

    def to_sb3(self) -> PPO:
        """SB3's ``PPO`` with this model's weights, hyperparameters and env steps."""
        # No seed: SB3's constructor would re-seed the env this model is training on.
        model = PPO("MlpPolicy", self.env, device="cpu", **_hyperparameters(self))
        model.seed = self.seed
        params = self._params()
        modules = dict(model.policy.named_modules())
        with torch.no_grad():
            for net, layer, path in LAYERS:
                modules[path].weight.copy_(torch.tensor(np.array(params[net][layer]["kernel"]).T))
                modules[path].bias.copy_(torch.tensor(np.array(params[net][layer]["bias"])))
            model.policy.log_std.copy_(torch.tensor(np.array(params["actor"]["log_std"])))
        model.num_timesteps = self.num_timesteps
        return model

    def save(self, path: str | Path, *args: Any, **kwargs: Any) -> None:  # type: ignore[override]
        """Writes an SB3 ``PPO`` checkpoint (:meth:`to_sb3`)."""
        self.to_sb3().save(path, *args, **kwargs)

    def set_sb3_weights(self, model: PPO) -> None:
        """Takes the weights of SB3's ``PPO`` ``model`` (same observation and action spaces)."""
        state = {k: v.detach().cpu().numpy() for k, v in model.policy.state_dict().items()}
        params = self._params()
        for net, layer, path in LAYERS:
            params[net][layer] = {"kernel": np.ascontiguousarray(state[f"{path}.weight"].T), "bias": state[f"{path}.bias"]}
        params["actor"]["log_std"] = state["log_std"]
        p = self.policy
        p.actor_state = p.actor_state.replace(params={"params": jax.tree.map(jax.numpy.asarray, params["actor"])})
        p.vf_state = p.vf_state.replace(params={"params": jax.tree.map(jax.numpy.asarray, params["critic"])})
        self.num_timesteps = model.num_timesteps

    @classmethod
    def load(cls, path: str | Path, env: Any = None, device: str = "cpu", custom_objects: dict[str, Any] | None = None,
             **kwargs: Any) -> JaxPPO:  # type: ignore[override]
        """Continues an SB3 ``PPO`` checkpoint (either backend's) on ``env``: its weights, hyperparameters
        and env steps (``custom_objects`` replace saved hyperparameters, as in SB3's ``load``)."""
        saved = PPO.load(path, device="cpu", custom_objects=custom_objects)
        model = cls("MlpPolicy", env, **{**_hyperparameters(saved), "seed": saved.seed, **kwargs})
        model.set_sb3_weights(saved)
        return model


def _hyperparameters(model: Any) -> dict[str, Any]:
    """A PPO's hyperparameters (either library's), as constructor keywords."""
    hyper = {name: getattr(model, name) for name in HYPERPARAMETERS}
    clip = hyper["clip_range"]  # a schedule once the model is set up
    hyper["clip_range"] = clip(1.0) if callable(clip) else clip
    return hyper
