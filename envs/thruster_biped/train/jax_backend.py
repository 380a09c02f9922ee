"""PPO on JAX: SB3's JAX version (`sbx <https://github.com/araffin/sbx>`_), behind SB3's interface,
with checkpoints in SB3's own (torch) format.

train/train.py's ``--backend jax`` (``pip install "thruster_biped[jax]"``). The learner is sbx's
PPO with SB3's network (two hidden layers of 64 tanh units for the policy and the value, a
state-independent log standard deviation) and SB3's orthogonal initialisation, whose small last
layer starts a residual policy at its reference as SB3's does (sbx's own default is off). Its update
is compiled by XLA, so on a small network it costs a fraction of torch's, and Python calls it once
per update and the policy once per vector step (:class:`JaxPPO`).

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

from functools import partial  # noqa: E402

import gymnasium as gym  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import sbx  # noqa: E402
import torch  # noqa: E402
from sbx.ppo.policies import CnnPolicy  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.buffers import RolloutBuffer  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402
from stable_baselines3.common.utils import explained_variance  # noqa: E402
from stable_baselines3.common.vec_env import VecEnv  # noqa: E402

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
    SB3's ``PPO``; ``policy_kwargs`` default to SB3's orthogonal initialisation.

    Its rollouts and its update are sbx's algorithm with fewer calls from Python, which on a
    network this small cost more than the arithmetic: a vector step is one compiled call (the
    exploration key's split, the action, its log-probability and the value), the value of every
    sub-env truncated in a step one more, and an update (every epoch's minibatches, in the order
    SB3's rollout buffer draws them) one compiled loop."""

    def __init__(self, policy: str, env: Any, **kwargs: Any) -> None:
        kwargs.pop("device", None)  # JAX chooses its own device (the CPU here)
        kwargs["policy_kwargs"] = {"ortho_init": True, **(kwargs.get("policy_kwargs") or {})}
        super().__init__(policy, env, **kwargs)
        self._checkpoint_model = self.to_sb3()  # what save() writes

    def _setup_model(self) -> None:
        super()._setup_model()
        # Strongly typed parameters and optimiser states, as the update returns them, so that the
        # update compiles once rather than again at its second call.
        p = self.policy
        p.actor_state, p.vf_state = jax.tree.map(_strongly_typed, (p.actor_state, p.vf_state))
        # The networks' functions are fixed for the model's life, so the vector step's compiled call
        # takes only the parameters: a TrainState's optimiser state would be flattened every call.
        self._act_step = jax.jit(partial(_act, p.actor_state.apply_fn, p.vf_state.apply_fn))

    def collect_rollouts(self, env: VecEnv, callback: BaseCallback, rollout_buffer: RolloutBuffer,
                         n_rollout_steps: int) -> bool:
        """sbx's rollout collection (a new exploration key every step, actions clipped to the
        box, a truncated episode's reward bootstrapped with its final observation's value), one
        compiled call per vector step."""
        if self.use_sde or not isinstance(self.action_space, gym.spaces.Box):
            return super().collect_rollouts(env, callback, rollout_buffer, n_rollout_steps)
        assert self._last_obs is not None, "No previous observation was provided"
        policy = self.policy
        rollout_buffer.reset()
        callback.on_rollout_start()
        low, high = self.action_space.low, self.action_space.high
        n_steps = 0
        while n_steps < n_rollout_steps:
            actions, log_probs, values, policy.key, policy.noise_key = self._act_step(
                policy.actor_state.params, policy.vf_state.params, policy.prepare_obs(self._last_obs)[0], policy.key)
            actions, log_probs, values = np.array(actions), np.array(log_probs), np.array(values)
            new_obs, rewards, dones, infos = env.step(np.clip(actions, low, high))
            self.num_timesteps += env.num_envs
            callback.update_locals(locals())
            if callback.on_step() is False:
                return False
            self._update_info_buffer(infos)
            n_steps += 1
            truncated = [i for i in dones.nonzero()[0] if infos[i].get("terminal_observation") is not None
                         and infos[i].get("TimeLimit.truncated", False)]
            if truncated:
                final_obs = np.array(self._last_obs, copy=True)  # the batch's shape: one compilation
                for i in truncated:
                    final_obs[i] = infos[i]["terminal_observation"]
                final_values = np.asarray(_value(policy.vf_state, policy.prepare_obs(final_obs)[0]))
                rewards = rewards.copy()
                rewards[truncated] += self.gamma * final_values[truncated]
            rollout_buffer.add(self._last_obs, actions, rewards, self._last_episode_starts,
                               torch.as_tensor(values), torch.as_tensor(log_probs))
            self._last_obs = new_obs
            self._last_episode_starts = dones
        last_values = np.array(_value(policy.vf_state, policy.prepare_obs(new_obs)[0]))
        rollout_buffer.compute_returns_and_advantage(last_values=torch.as_tensor(last_values), dones=dones)
        callback.update_locals(locals())
        callback.on_rollout_end()
        return True

    def train(self) -> None:
        """sbx's PPO update: ``n_epochs`` passes over the rollout in minibatches of ``batch_size``
        (each epoch a permutation from NumPy's global generator, as SB3's rollout buffer draws it),
        one compiled loop over all of them."""
        buffer = self.rollout_buffer
        size = buffer.buffer_size * buffer.n_envs
        if self.target_kl is not None or size % self.batch_size or isinstance(self.policy, CnnPolicy):
            return super().train()
        self._update_learning_rate([self.policy.actor_state.opt_state[1], self.policy.vf_state.opt_state[1]],
                                   learning_rate=self.lr_schedule(self._current_progress_remaining))
        clip_range = self.clip_range_schedule(self._current_progress_remaining)
        rollout = (buffer.swap_and_flatten(buffer.observations),
                   buffer.swap_and_flatten(buffer.actions).astype(np.float32, copy=False),
                   *(buffer.swap_and_flatten(getattr(buffer, name)).flatten()
                     for name in ("advantages", "returns", "log_probs")))
        batches = np.concatenate([np.random.permutation(size).reshape(-1, self.batch_size) for _ in range(self.n_epochs)])
        p = self.policy
        (p.actor_state, p.vf_state), stats = _update(p.actor_state, p.vf_state, *rollout, batches, clip_range,
                                                     self.ent_coef, self.vf_coef, self.normalize_advantage)
        pg_loss, policy_loss, entropy_loss, value_loss, approx_kl, clip_fraction = jax.device_get(stats)
        self._n_updates += self.n_epochs
        self.logger.record("train/entropy_loss", float(entropy_loss[-1]))
        self.logger.record("train/policy_gradient_loss", float(policy_loss[-1]))
        self.logger.record("train/value_loss", float(value_loss[-1]))
        self.logger.record("train/approx_kl", float(np.mean(approx_kl)))
        self.logger.record("train/clip_fraction", float(np.mean(clip_fraction)))
        self.logger.record("train/pg_loss", float(pg_loss[-1]))
        self.logger.record("train/explained_variance",
                           explained_variance(buffer.values.flatten(), buffer.returns.flatten()))
        self.logger.record("train/std", float(np.exp(p.actor_state.params["params"]["log_std"]).mean()))
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/clip_range", clip_range)

    def _params(self) -> dict[str, Any]:
        return {"actor": jax.device_get(self.policy.actor_state.params)["params"],
                "critic": jax.device_get(self.policy.vf_state.params)["params"]}

    def to_sb3(self) -> PPO:
        """SB3's ``PPO`` with this model's weights, hyperparameters and env steps (a new one each call)."""
        # No seed: SB3's constructor would re-seed the env this model is training on.
        model = PPO("MlpPolicy", self.env, device="cpu", **_hyperparameters(self))
        model.seed = self.seed
        self._copy_weights(model)
        return model

    def _copy_weights(self, model: PPO) -> None:
        params = self._params()
        modules = dict(model.policy.named_modules())
        with torch.no_grad():
            for net, layer, path in LAYERS:
                modules[path].weight.copy_(torch.tensor(np.array(params[net][layer]["kernel"]).T))
                modules[path].bias.copy_(torch.tensor(np.array(params[net][layer]["bias"])))
            model.policy.log_std.copy_(torch.tensor(np.array(params["actor"]["log_std"])))
        model.num_timesteps = self.num_timesteps

    def save(self, path: str | Path, *args: Any, **kwargs: Any) -> None:  # type: ignore[override]
        """Writes an SB3 ``PPO`` checkpoint (:meth:`to_sb3`'s). One SB3 model, built with this one,
        takes the weights of each, so that a checkpoint during training costs what SB3's own does
        (its hyperparameters are the constructor's: nothing here changes them)."""
        self._copy_weights(self._checkpoint_model)
        self._checkpoint_model.save(path, *args, **kwargs)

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


def _strongly_typed(x: Any) -> Any:
    return jnp.asarray(x, dtype=jnp.result_type(x)) if isinstance(x, (jax.Array, float, int)) else x


def _act(actor_apply: Any, vf_apply: Any, actor_params: Any, vf_params: Any, observations: jax.Array,
         key: jax.Array) -> tuple[jax.Array, ...]:
    """A vector step's sampled actions, their log-probabilities and the values, with the policy's
    next key and the noise key used (sbx's ``reset_noise`` then ``predict_all``); compiled per model
    with its networks' functions bound (``JaxPPO._act_step``)."""
    key, noise_key = jax.random.split(key, 2)
    dist = actor_apply(actor_params, observations)
    actions = dist.sample(seed=noise_key)
    values = vf_apply(vf_params, observations).flatten()
    return actions, dist.log_prob(actions), values, key, noise_key


@jax.jit
def _value(vf_state: Any, observations: jax.Array) -> jax.Array:
    return vf_state.apply_fn(vf_state.params, observations).flatten()


@partial(jax.jit, static_argnames=["normalize_advantage"])
def _update(actor_state: Any, vf_state: Any, observations: jax.Array, actions: jax.Array, advantages: jax.Array,
            returns: jax.Array, old_log_prob: jax.Array, batches: jax.Array, clip_range: float, ent_coef: float,
            vf_coef: float, normalize_advantage: bool) -> tuple[Any, tuple[jax.Array, ...]]:
    """sbx's ``_one_update`` over each row of ``batches`` (indices into the flattened rollout), in
    order; the losses, approximate KL divergence and clip fraction of every minibatch."""

    def minibatch(states: Any, index: jax.Array) -> tuple[Any, tuple[jax.Array, ...]]:
        states, (pg_loss, policy_loss, entropy_loss, value_loss, ratio) = sbx.PPO._one_update(
            *states, observations[index], actions[index], advantages[index], returns[index], old_log_prob[index],
            clip_range, ent_coef, vf_coef, normalize_advantage=normalize_advantage)
        eps = 1e-7  # as sbx's
        approx_kl = jnp.mean((ratio - 1.0 + eps) - jnp.log(ratio + eps))
        clip_fraction = jnp.mean(jnp.abs(ratio - 1) > clip_range)
        return states, (pg_loss, policy_loss, entropy_loss, value_loss, approx_kl, clip_fraction)

    return jax.lax.scan(minibatch, (actor_state, vf_state), batches)


def _hyperparameters(model: Any) -> dict[str, Any]:
    """A PPO's hyperparameters (either library's), as constructor keywords."""
    hyper = {name: getattr(model, name) for name in HYPERPARAMETERS}
    clip = hyper["clip_range"]  # a schedule once the model is set up
    hyper["clip_range"] = clip(1.0) if callable(clip) else clip
    return hyper
