"""Baseline policies with the Stable-Baselines3 ``predict`` interface."""

from __future__ import annotations

import math

from pathlib import Path
from typing import Any

import numpy as np

from thruster_biped._core import InvalidParameterError
from thruster_biped.env import ThrusterBipedEnv
from thruster_biped.options import NmpcOptions
from thruster_biped.vector_env import ThrusterBipedVectorEnv


def _bind(env: Any, name: str) -> tuple[Any, bool]:
    base = getattr(env, "unwrapped", env)
    if hasattr(base, "venv") and isinstance(getattr(base, "venv"), ThrusterBipedVectorEnv):
        base = base.venv  # thruster_biped.sb3.ThrusterBipedVecEnv
    if not isinstance(base, (ThrusterBipedEnv, ThrusterBipedVectorEnv)):
        raise InvalidParameterError(f"{name} needs a ThrusterBiped-v0 env or its native vector env, got {type(env).__name__}")
    return base, isinstance(base, ThrusterBipedVectorEnv)


class DefaultLawPolicy:
    """The default DS thrust law (the constant thrust per window that returns the nominal stance
    velocity at the window's end, docs/MODEL.md §10) with SB3's ``predict``; bound to its env like
    :class:`NmpcPolicy`. With absolute actions it needs ``action_mode="thrust"``; with a
    ``residual`` option (either mode) its action is zero, the residual's reference. The
    actions are float64, so that the env decodes exactly the law's thrust."""

    def __init__(self, env: Any) -> None:
        self.env, self.vectorized = _bind(env, "DefaultLawPolicy")

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        if self.vectorized:
            return self.env._sim.default_law_actions(), None
        action = self.env._sim.default_law_action()
        return (action[None, :] if np.asarray(observation).ndim == 2 else action), None


class ZeroThrustPolicy:
    """Thrusters off: every thruster channel at the entry of zero thrust (``-1`` for a one-way
    thruster, ``0`` for a bidirectional one), the torque channels of ``"full"`` mode at zero; the
    gait must fail within a few steps. Meant for absolute actions (``residual=None``)."""

    def __init__(self, env: Any) -> None:
        self.env, self.vectorized = _bind(env, "ZeroThrustPolicy")
        self.shape = self.env.single_action_space.shape if self.vectorized else self.env.action_space.shape
        # The inverse of the env's affine thrust map at 0 N, per thruster (-1 for an empty range, as the core's).
        low = np.asarray(self.env._spec["thrust_low"], np.float64)
        high = np.asarray(self.env._spec["thrust_high"], np.float64)
        self.action = np.zeros(self.shape, np.float32)
        span = high - low
        self.action[: len(low)] = np.where(span > 0, -1.0 - 2.0 * low / np.where(span > 0, span, 1.0), -1.0)

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        obs = np.asarray(observation)
        batch = obs.shape[:-1]
        return np.broadcast_to(self.action, (*batch, *self.shape)).copy(), None


class NmpcPolicy:
    """The reference NMPC of the DS window (Rust, QP by Clarabel) as a policy.

    ``predict(obs, state=None, episode_start=None, deterministic=True)`` has SB3's signature and
    returns ``(actions, None)``, so it drops in wherever a learned policy does. The NMPC needs the
    full simulator state, not the observation, so the policy is bound to the env it controls
    (a :class:`ThrusterBipedEnv`, possibly wrapped by wrappers that leave the observation as it
    is, or the native :class:`ThrusterBipedVectorEnv`); ``obs`` must be that env's current
    observation (a batch of every sub-env's, for a vector env), else
    :class:`InvalidParameterError` (a stale or foreign observation). For a vector env every
    sub-env's action is computed inside Rust in one parallel call. The solver report of the last
    call (fallbacks, status, solve times) is in :attr:`last_info`.

    ``predict`` is the running NMPC, a real-time iteration: one QP step per env step, warm-started
    from its plan, with a window-end speed offset adapted step to step. It decides once per env
    step: calling it again before the env steps returns the same action (the plan advances only
    when the env steps). Its decision depends on that history, which the observation does not
    carry; :meth:`label` is the history-independent decision of a state (the NMPC's problem posed
    at that state alone and iterated to convergence from a cold start), the label to imitate.
    ``scripts/nmpc_label_gap.py`` measures how far the two are apart (docs/MODEL.md §12).

    ``options`` (:class:`thruster_biped.NmpcOptions`) chooses the NMPC; its fields may be given as
    keywords instead, a shorthand (``NmpcPolicy(env, horizon="impact")`` is ``NmpcPolicy(env,
    options=NmpcOptions(horizon="impact"))``; not both at once):

    ``horizon`` chooses what the NMPC's cost sees (docs/MODEL.md §12):

    - ``"window"`` (default): the paper's baseline, the DS window only, tracking the interpolated
      reference along it;
    - ``"impact"``: plans across the impact, for the env's metric. Its cost is the window-end
      invariance error plus the step-to-step value of the window-end state (single support,
      impact and the following windows, linearised about the periodic orbit once when the NMPC is
      built, on the first ``predict`` of each env), with the phase velocity held so that it does
      not trade speed for error, and a friction reserve.

    ``model`` chooses the system the NMPC plans on (docs/MODEL.md §14): ``"nominal"`` (default)
    the env's nominal model, as a controller on a real robot would; ``"true"`` the episode's plant,
    an oracle that knows the domain-randomised masses, lengths, friction and thrust limit. They
    differ only under domain randomisation (``randomize_*``), where a ``"true"`` NMPC is rebuilt
    for each episode.

    ``single_support`` chooses its thrust in single support, where the NMPC itself does not act
    (only with ``thrust_phases="gait"``; docs/MODEL.md §18): ``"guard"`` (default) the stance
    guard, the least thrust that keeps the stance foot's friction and normal-force margins now and
    right after a design push either way, planned on the same model as the NMPC; ``"off"`` the
    thrusters off, the paper's window controller. ``design_push`` is the guard's design impulse
    [N s] (``None``: its default, 0.04 N s, the bound the gait-thrust policies train under); more
    guards against larger pushes at more thrust. ``friction_backoff`` ``b`` in [0, 1) is the
    guard's friction reserve for a ground more slippery than the model's: the guard takes its
    friction margins on the cone ``(1 - b) mu`` of the model it plans on, and the window NMPC
    plans on the reserve combined with its own, the larger backoff (``None``: the guard's 0 and the
    NMPC's own 0.05; docs/MODEL.md §18).

    Any other name or value raises :class:`InvalidParameterError`; :attr:`options` holds the
    options.
    """

    def __init__(self, env: Any, horizon: str = "window", model: str = "nominal", single_support: str = "guard",
                 design_push: float | None = None, friction_backoff: float | None = None, *,
                 options: NmpcOptions | None = None) -> None:
        self.env, self.vectorized = _bind(env, "NmpcPolicy")
        #: The NMPC's options.
        self.options = NmpcOptions.resolve(options, horizon=horizon, model=model, single_support=single_support,
                                           design_push=design_push, friction_backoff=friction_backoff)
        #: Solver report of the last :meth:`predict`.
        self.last_info: dict[str, Any] = {}

    @property
    def horizon(self) -> str:
        """What the NMPC's cost sees: ``"window"`` or ``"impact"`` (``options.horizon``)."""
        return self.options.horizon

    @property
    def model(self) -> str:
        """The system it plans on: ``"nominal"`` or ``"true"`` (``options.model``)."""
        return self.options.model

    @property
    def single_support(self) -> str:
        """Its thrust in single support: ``"guard"`` or ``"off"`` (``options.single_support``)."""
        return self.options.single_support

    @property
    def design_push(self) -> float | None:
        """The stance guard's design impulse [N s] (``None``: its default)."""
        return self.options.design_push

    @property
    def friction_backoff(self) -> float | None:
        """The stance guard's friction reserve, the window NMPC's too (``None``: the defaults)."""
        return self.options.friction_backoff

    def _check_observation(self, observation: Any) -> bool:
        """Raises :class:`InvalidParameterError` unless ``observation`` is the bound env's current
        observation (a batch of every sub-env's for a vector env; a batch of one for a single env
        is allowed). Returns whether a single env's observation came as a batch."""
        try:
            obs = np.asarray(observation)
            if obs.dtype.kind not in "biuf":
                raise TypeError(f"dtype {obs.dtype}")
            obs = obs.astype(np.float32, copy=False)
        except (TypeError, ValueError, OverflowError) as e:
            raise InvalidParameterError(f"NmpcPolicy.predict needs the env's observation, an array of real numbers: {e}") from e
        current = self.env._sim.observations() if self.vectorized else self.env._sim.observation()
        batched = not self.vectorized and obs.ndim == 2 and obs.shape[0] == 1
        seen = obs[0] if batched else obs
        if seen.shape != current.shape:
            raise InvalidParameterError(
                f"NmpcPolicy.predict: observation of shape {obs.shape} does not belong to the bound env "
                f"(its current observation has shape {current.shape})"
            )
        if not np.array_equal(seen, current):
            raise InvalidParameterError(
                "NmpcPolicy.predict: the observation is not the bound env's current one (stale, from another env, "
                "or transformed by a wrapper): the NMPC decides for the env's current state only"
            )
        return batched

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        batched = self._check_observation(observation)
        if self.vectorized:
            actions, info = self.env.nmpc_actions(options=self.options)
            self.last_info = info
            return actions, None
        action, info = self.env.nmpc_action(options=self.options)
        self.last_info = info
        return (action[None, :] if batched else action), None

    def label(self, observation: np.ndarray, tolerance: float = 1e-6, max_iterations: int = 50) -> tuple[np.ndarray, dict[str, Any]]:
        """The NMPC's history-independent decision for the bound env's current state (``observation``
        checked as in :meth:`predict`): ``(actions, info)``, float32 actions shaped as
        :meth:`predict`'s.

        The NMPC problem of this NMPC's options is posed at the current state alone (a fresh NMPC:
        the window's reference anchored at this state, no adapted speed offset, the increment cost
        about the env's last applied action, which the observation carries), and its QP step is
        repeated at this state from a cold start, each step about the plan the previous one left,
        until no planned entry moves by more than ``tolerance`` (normalised action units) or after
        ``max_iterations`` steps. ``info`` has ``nmpc_label_converged`` (the tolerance was met),
        ``nmpc_label_iterations`` and ``nmpc_label_last_change`` (the last step's largest change),
        per sub-env arrays for a vector env. In single support (``thrust_phases="gait"``) the label
        is :meth:`predict`'s stance-guard thrust, a function of the state already. The running
        NMPC (:meth:`predict`'s plan) is not touched; the same state gives the same label whatever
        came before it, on a copy of the env too.
        """
        if isinstance(tolerance, bool) or not isinstance(tolerance, (int, float)) or not 0 < tolerance < math.inf:
            raise InvalidParameterError(f"NmpcPolicy.label tolerance must be a finite number > 0, got {tolerance!r}")
        if isinstance(max_iterations, bool) or not isinstance(max_iterations, (int, np.integer)) or not 1 <= max_iterations <= 10_000:
            raise InvalidParameterError(f"NmpcPolicy.label max_iterations must be an integer in [1, 10000], got {max_iterations!r}")
        batched = self._check_observation(observation)
        if self.vectorized:
            actions, info = self.env._sim.nmpc_labels(self.options.as_dict(), float(tolerance), int(max_iterations))
            return actions.astype(np.float32), info
        action, info = self.env._sim.nmpc_label(self.options.as_dict(), float(tolerance), int(max_iterations))
        action = action.astype(np.float32)
        return (action[None, :] if batched else action), info


def _real(value: Any, ndim: int, what: str) -> np.ndarray:
    """``value`` as a contiguous float64 array with ``ndim`` dimensions, else ``InvalidParameterError``."""
    try:
        a = np.asarray(value)
        if a.dtype.kind not in "biuf":
            raise TypeError(f"dtype {a.dtype} is not a real number type")
        a = np.ascontiguousarray(a, np.float64)
    except (TypeError, ValueError, OverflowError) as e:
        raise InvalidParameterError(f"{what} must be an array of real numbers: {e}") from e
    if a.ndim != ndim:
        raise InvalidParameterError(f"{what} must have {ndim} dimension(s), got shape {a.shape}")
    return a


def _checked_layer(k: int, layer: Any) -> tuple[np.ndarray, np.ndarray, str]:
    """``(weight (out, in), bias (out,), activation)`` of layer ``k``; sizes and values are checked by the core."""
    try:
        w, b, a = layer
    except (TypeError, ValueError) as e:
        raise InvalidParameterError(f"layer {k} must be a (weight, bias, activation) triple") from e
    return _real(w, 2, f"layer {k} weight"), _real(b, 1, f"layer {k} bias"), str(a)


#: Activations of SB3 networks the exported policy evaluates (torch module class name -> core name).
_ACTIVATIONS = {"Tanh": "tanh", "ReLU": "relu"}


def _dense_layers(modules: Any) -> list[tuple[np.ndarray, np.ndarray, str]]:
    """``(weight, bias, activation)`` of a torch ``Sequential`` of Linear layers and activations."""
    layers: list[list[Any]] = []
    for m in modules:
        kind = type(m).__name__
        if kind == "Linear":
            layers.append([m.weight.detach().cpu().double().numpy(), m.bias.detach().cpu().double().numpy(), "identity"])
        elif kind in _ACTIVATIONS and layers and layers[-1][2] == "identity":
            layers[-1][2] = _ACTIVATIONS[kind]
        elif kind not in ("Flatten", "Identity"):
            raise InvalidParameterError(f"cannot export a network with a {kind} module (Linear, Tanh and ReLU only)")
    return [(w, b, a) for w, b, a in layers]


class ExportedPolicy:
    """A trained Stable-Baselines3 policy as plain weights, evaluated natively (Rust).

    The deployable form of a learned DS policy: the actor network of a PPO/A2C (Gaussian, mean
    action clipped to the bounds) or SAC (squashed) ``MlpPolicy``, with the observation
    normalisation of its ``VecNormalize`` statistics, evaluated by ``thruster_biped._core.MlpPolicy``
    (about a microsecond per decision, no torch). Its actions equal SB3's deterministic
    ``predict`` to float32 rounding; :meth:`from_sb3` checks that on a probe batch.

    ``predict(obs, state=None, episode_start=None, deterministic=True)`` has SB3's signature;
    only deterministic actions are exported. :meth:`save` / :meth:`load` keep it as ``.npz``.
    """

    def __init__(self, layers: list[tuple[np.ndarray, np.ndarray, str]], output: str, low: np.ndarray, high: np.ndarray,
                 obs_mean: np.ndarray | None = None, obs_var: np.ndarray | None = None,
                 obs_epsilon: float = 1e-8, obs_clip: float = 10.0) -> None:
        from thruster_biped._core import MlpPolicy

        self.layers = [_checked_layer(k, layer) for k, layer in enumerate(layers)]
        self.output = output
        self.low, self.high = np.asarray(low, np.float64), np.asarray(high, np.float64)
        self.obs_mean = None if obs_mean is None else np.asarray(obs_mean, np.float64)
        self.obs_var = None if obs_var is None else np.asarray(obs_var, np.float64)
        self.obs_epsilon, self.obs_clip = float(obs_epsilon), float(obs_clip)
        if (self.obs_mean is None) != (self.obs_var is None):
            raise InvalidParameterError("obs_mean and obs_var go together")
        normalizer = (None if self.obs_mean is None else
                      (self.obs_mean.tolist(), self.obs_var.tolist(), self.obs_epsilon, self.obs_clip))
        self._net = MlpPolicy(self.layers, output, self.low.tolist(), self.high.tolist(), normalizer)
        # The Rust method itself serves predict: no Python frame in the microsecond-long call.
        self.predict = self._net.predict  # type: ignore[method-assign]

    @classmethod
    def from_sb3(cls, model: Any, vecnormalize: Any = None, check: bool = True) -> "ExportedPolicy":
        """Exports ``model`` (PPO, A2C or SAC with an ``MlpPolicy``) and, if given, the observation
        statistics of ``vecnormalize`` (a ``VecNormalize``). With ``check``, the exported actions
        are compared with ``model.predict`` on 256 probe observations (``RuntimeError`` if they
        differ by more than 1e-4)."""
        policy = model.policy
        space = model.action_space
        if getattr(policy, "features_extractor", None) is not None and type(policy.features_extractor).__name__ != "FlattenExtractor":
            raise InvalidParameterError("only policies with SB3's default FlattenExtractor can be exported")
        if hasattr(policy, "mlp_extractor") and hasattr(policy, "action_net"):  # PPO, A2C
            if getattr(policy, "use_sde", False) or policy.squash_output:
                raise InvalidParameterError("gSDE or squashed Gaussian policies cannot be exported")
            layers = _dense_layers(policy.mlp_extractor.policy_net) + _dense_layers([policy.action_net])
            output = "clip"
        elif hasattr(policy, "actor") and hasattr(policy.actor, "latent_pi"):  # SAC
            if policy.actor.use_sde:
                raise InvalidParameterError("gSDE policies cannot be exported")
            layers = _dense_layers(policy.actor.latent_pi) + _dense_layers([policy.actor.mu])
            output = "tanh"
        else:
            raise InvalidParameterError(f"cannot export a {type(policy).__name__} (PPO, A2C or SAC MlpPolicy)")
        stats = {}
        if vecnormalize is not None and getattr(vecnormalize, "norm_obs", False):
            stats = dict(obs_mean=vecnormalize.obs_rms.mean, obs_var=vecnormalize.obs_rms.var,
                         obs_epsilon=vecnormalize.epsilon, obs_clip=vecnormalize.clip_obs)
        exported = cls(layers, output, space.low, space.high, **stats)
        if check:
            rng = np.random.default_rng(0)
            shape = model.observation_space.shape
            mean = stats.get("obs_mean", np.zeros(shape))
            std = np.sqrt(stats.get("obs_var", np.ones(shape)))
            probe = (mean + std * rng.standard_normal((256, *shape))).astype(np.float32)
            expected, _ = model.predict(vecnormalize.normalize_obs(probe) if stats else probe, deterministic=True)
            got, _ = exported.predict(probe)
            worst = float(np.max(np.abs(got - expected)))
            if worst > 1e-4:
                raise RuntimeError(f"the exported policy differs from SB3's predict by {worst:.2e}")
        return exported

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        """SB3's ``predict`` for a float32 or float64 array of shape ``(obs_dim,)`` or
        ``(n, obs_dim)``: ``(float32 actions, None)`` (served by the Rust method, bound in
        ``__init__``; this definition documents it)."""
        return self._net.predict(observation, state, episode_start, deterministic)

    def save(self, path: str | Path) -> None:
        """Writes the weights, the output map, the bounds and the normalisation to ``path`` (.npz)."""
        arrays: dict[str, Any] = {"output": np.array(self.output), "low": self.low, "high": self.high,
                                  "activations": np.array([a for _, _, a in self.layers]),
                                  "obs_epsilon": self.obs_epsilon, "obs_clip": self.obs_clip}
        for k, (w, b, _) in enumerate(self.layers):
            arrays[f"weight_{k}"], arrays[f"bias_{k}"] = w, b
        if self.obs_mean is not None:
            arrays["obs_mean"], arrays["obs_var"] = self.obs_mean, self.obs_var
        np.savez(path, **arrays)

    @classmethod
    def load(cls, path: str | Path) -> "ExportedPolicy":
        """Reads a policy written by :meth:`save`. A missing or unreadable file raises the usual
        ``OSError`` (``FileNotFoundError``, ...); a file that is not such a policy (not an ``.npz``,
        corrupt, entries missing or of the wrong kind, a network the core refuses) raises
        :class:`thruster_biped.InvalidParameterError` naming the file. Pickled data is never loaded."""
        with open(path, "rb") as file:  # ours to close: np.load leaks the handle of a corrupt zip
            try:
                with np.load(file, allow_pickle=False) as z:
                    activations = [str(a) for a in np.atleast_1d(z["activations"])]
                    layers = [(z[f"weight_{k}"], z[f"bias_{k}"], a) for k, a in enumerate(activations)]
                    return cls(layers, str(z["output"]), z["low"], z["high"],
                               z["obs_mean"] if "obs_mean" in z else None, z["obs_var"] if "obs_var" in z else None,
                               float(z["obs_epsilon"]), float(z["obs_clip"]))
            except InvalidParameterError as e:
                raise InvalidParameterError(f"{path}: not a valid exported policy: {e}") from e
            except Exception as e:  # zipfile, numpy, KeyError, ...: the file's fault, not the caller's code
                raise InvalidParameterError(
                    f"{path}: not a policy written by ExportedPolicy.save ({type(e).__name__}: {e})"
                ) from e
