"""The single Gymnasium environment ``ThrusterBiped-v0`` (a thin shell over the Rust core)."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from thruster_biped import _core
from thruster_biped._core import InvalidParameterError
from thruster_biped.options import NmpcOptions, legacy_keyword_error, residual_keyword

#: Valid values of the ``action_mode`` keyword (the Rust core's list).
ACTION_MODES: tuple[str, ...] = tuple(_core.ACTION_MODES)
#: Valid values of the ``render_mode`` keyword.
RENDER_MODES: tuple[str | None, ...] = (None, "rgb_array", "rgb_array_list", "human")


def valid_keywords() -> list[str]:
    """Every keyword argument the environment accepts (besides ``render_mode``)."""
    return list(_core.default_config().keys())


def check_keywords(action_mode: str, render_mode: str | None, kwargs: dict[str, Any], extra: tuple[str, ...] = ()) -> None:
    """Raises ``TypeError`` for unknown keywords and ``ValueError`` for unsupported modes;
    ``extra`` names the caller's own keywords for the message.

    Value ranges of the numeric keywords are checked by the Rust core
    (``InvalidParameterError``, a ``ValueError``). The old flat ``residual_*`` keywords raise a
    ``TypeError`` that names the ``residual`` option (see :func:`thruster_biped.upgrade_env_kwargs`).
    """
    legacy = legacy_keyword_error(kwargs)
    if legacy is not None:
        raise legacy
    unknown = sorted(set(kwargs) - set(_core.default_config()))
    if unknown:
        raise TypeError(
            f"unknown keyword argument(s) {', '.join(map(repr, unknown))}; "
            f"valid ones are: {', '.join(['render_mode', *extra, *valid_keywords()])}"
        )
    if action_mode not in ACTION_MODES:
        raise InvalidParameterError(
            f"action_mode={action_mode!r} is not supported; valid values: {list(ACTION_MODES)}"
        )
    if render_mode not in RENDER_MODES:
        raise InvalidParameterError(
            f"render_mode={render_mode!r} is not supported yet; valid values: {list(RENDER_MODES)}"
        )


def core_keywords(kwargs: dict[str, Any]) -> dict[str, Any]:
    """``kwargs`` as the Rust core takes them: a :class:`thruster_biped.Residual` (or a dict of its
    fields) as the dict of every field."""
    if "residual" not in kwargs:
        return kwargs
    return {**kwargs, "residual": residual_keyword(kwargs["residual"])}


def spaces_from_spec(spec: dict[str, Any]) -> tuple[spaces.Box, spaces.Box]:
    """(observation space, action space) of one environment."""
    observation_space = spaces.Box(low=spec["obs_low"], high=spec["obs_high"], dtype=np.float32)
    n = int(spec["act_dim"])
    action_space = spaces.Box(low=-1.0, high=1.0, shape=(n,), dtype=np.float32)
    return observation_space, action_space


#: numpy dtype kinds an action may have: bool, signed and unsigned integers, real floats.
_REAL_KINDS = "biuf"


def as_real_array(value: Any, shape: tuple[int, ...], what: str = "action") -> np.ndarray:
    """``value`` as a contiguous float64 array of ``shape``; ``InvalidParameterError`` (a
    ``ValueError``) for a wrong shape or anything but real numbers: strings, ``None``, complex
    numbers (whose imaginary part would be dropped), datetimes, numbers beyond float64 and masked
    arrays with masked entries (whose mask would be ignored)."""
    if isinstance(value, np.ma.MaskedArray):
        if np.ma.getmaskarray(value).any():
            raise InvalidParameterError(f"{what} has masked entries; pass a plain array")
        value = value.data
    try:
        a = np.asarray(value)
        if a.dtype.kind not in _REAL_KINDS:
            if a.dtype.kind != "O":
                raise TypeError(f"dtype {a.dtype} is not a real number type")
            a = a.astype(np.float64)  # Python objects (e.g. huge ints): convertible or refused
        a = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as e:
        raise InvalidParameterError(f"{what} must hold real numbers with shape {shape}: {e}") from e
    if a.shape != shape:
        raise InvalidParameterError(f"{what} has shape {a.shape}, expected {shape}")
    return np.ascontiguousarray(a)  # after the shape check: it makes a 0-d array 1-d


def check_seed(seed: Any) -> None:
    """A reset seed is None or an integer in ``[0, 2**64)``; ``InvalidParameterError`` otherwise
    (before gymnasium's own seeding, which raises its own error class)."""
    if seed is None:
        return
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or not 0 <= int(seed) < 2**64:
        raise InvalidParameterError(f"seed must be None or an integer in [0, 2**64), got {seed!r}")


def check_reset_options(options: Any) -> None:
    """Reset takes no options yet: ``None`` or an empty dict; ``InvalidParameterError`` otherwise."""
    if options is None or (isinstance(options, dict) and not options):
        return
    if isinstance(options, dict):
        raise InvalidParameterError(f"reset options are not supported yet, got the keys {sorted(map(str, options))}")
    raise InvalidParameterError(f"reset options must be None or a dict (none are supported yet), got {type(options).__name__}")


class ThrusterBipedEnv(gym.Env[np.ndarray, np.ndarray]):
    r"""Thruster-assisted planar three-link biped (Dangol and Ramezani), simulated in Rust.

    ## Description

    A planar biped with two point-foot legs and a torso (three point masses on rigid links), walking
    on flat ground with Coulomb friction, with thrusters fixed to the torso (one by default, the
    paper's; ``thrusters`` sets others). Its hip torques come
    from the built-in hybrid-zero-dynamics controller (feedback linearisation plus PD on the virtual
    constraints of the default gait); the agent commands the thrust (with ``action_mode="full"``,
    the thrust and the two hip torques), and only inside the *double-support (DS) window*: the first ``window_intervals * ds_interval`` = 10 x 2 ms = 20 ms
    after each touchdown, during which the rear foot may still be on the ground. The task is to
    keep the gait on its nominal orbit (invariance of the zero-dynamics manifold and the nominal
    phase velocity) without slipping or lifting the stance foot, with little thrust.

    **One env step is one DS control interval** (``ds_interval`` = 2 ms): the thrust is held, the
    hybrid dynamics are integrated (RK4 substeps, rear-foot lift-off/touchdown, slip, lift-off and
    fall located to 1e-12 s). After the last interval of a window the same step also runs single
    support (thrusters off) up to the next swing-foot impact, applies the impact map and the leg
    relabelling, and returns the first observation of the next window. So an episode of ``k`` gait
    steps lasts ``10 k`` env steps, and the env never asks for an action outside a window.

    **Thrust through the whole gait** (``thrust_phases="gait"``): the thrusters act in single
    support too, and one env step is one 2 ms control interval everywhere (about 170 per single
    support of the nominal gait). In single support the step holds the action's thrust for the
    interval while the built-in HZD controller and its explicit reference governor (ERG) set the
    hip torques, both accounting for the thrust (the thrust's generalized force enters their
    model, as in the window); the torque entries of a ``"full"`` action are ignored there. The
    window, the impacts and the relabelling are the same, and with the thrusters off in single
    support the gait is bit for bit the ``"window"`` env's. Observation entry 6 (time left in the
    window) is 0 exactly in single support. Rewards and truncation stay per gait step (the
    invariance term at window ends, the step and speed terms at impacts); the friction and thrust
    terms are charged every step, so in single support too.

    ## Action Space

    ``Box(-1, 1, (n_thrusters,), float32)``, plus two entries in ``"full"`` mode; one thruster with
    the default ``thrusters="paper"``, two with ``"pair"``. Entry ``i`` is
    scaled affinely to the thruster's range: ``thrust_i = min_i + (a_i + 1) / 2 * (max_i - min_i)``.
    The default thruster is unidirectional with ``max = 60 N``: ``-1 -> 0 N``, ``0 -> 30 N``,
    ``+1 -> 60 N`` (a bidirectional thruster would map ``[-1, 1]`` to ``[-max, max]``). The thrust
    acts along the torso, towards the hip. Entries outside ``[-1, 1]`` are clipped; an action with a
    wrong shape, a non-numeric entry, NaN or infinity raises ``InvalidParameterError`` (a
    ``ValueError``) and leaves the state unchanged.

    | Num | Action                                  | Min | Max | Maps to          | Unit |
    |-----|-----------------------------------------|-----|-----|------------------|------|
    | 0   | thrust of thruster 0                    | -1  | 1   | [0, 60] N        | -    |
    | 1   | hip torque ``u2`` (``action_mode="full"``) | -1  | 1   | [-5, 5] N m      | -    |
    | 2   | hip torque ``u3`` (``action_mode="full"``) | -1  | 1   | [-5, 5] N m      | -    |

    Entries map affinely onto each thruster's range (``-1 -> min``, ``+1 -> max``; the default
    thruster pushes along the torso towards the hip, 0 to 60 N) and, in ``"full"`` mode, onto
    ``[-torque_limit, torque_limit]``; otherwise the built-in virtual-constraint controller sets
    the hip torques in the window (thrust included). Out-of-range entries are clipped; NaN, inf or
    a wrong shape raise ``InvalidParameterError`` (a ``ValueError``). The decoding is the core's
    ``decode_action``, the same the NMPC baseline uses.

    **Residual actions** (``residual=thruster_biped.Residual(...)``, or a dict of its fields; ``None``,
    the default, is absolute actions): each entry is a bounded correction around a reference input
    instead of an absolute input. ``Residual(window="default" | "nmpc", single_support="off" |
    "guard", thrust_scale=20.0, torque_scale=1.0, shield=None | thruster_biped.Shield(
    friction_backoff=0.0, check_default_law=False))``; every combination of its fields is valid
    with every other keyword, and where a part has no effect it is said below. Thruster entry ``i``
    adds ``a_i * thrust_scale`` newtons to the reference's thrust, within the thruster's range; in
    ``"full"`` mode the torque entries add ``a * torque_scale`` to the reference's hip torques
    (saturated at ``torque_limit``; no effect in ``"thrust"`` mode).

    - ``window="default"``: in the window the reference is the default thrust law (the level that
      returns the nominal stance velocity at the window's end, docs/MODEL.md §10) with the built-in
      virtual-constraint controller's torques (evaluated continuously, with the thrust). A zero
      action is exactly that law with the built-in controller (:class:`thruster_biped.DefaultLawPolicy`
      on the absolute thrust env, bit for bit).
    - ``window="nmpc"``: the NMPC baseline's inputs (window-only, on the nominal model, thrust and
      in ``"full"`` mode hip torques, the torque entries adding to the NMPC's held torques); its
      decisions run inside the env's step.
    - ``single_support="off"``: in single support (``thrust_phases="gait"``) the thrusters off, so
      thruster entry ``i`` gives ``max(0, a_i) * thrust_scale`` newtons for a one-way thruster;
      ``"guard"``: the NMPC baseline's stance guard with its default parameters on the nominal
      model (docs/MODEL.md §18), so that the policy learns corrections of the baseline there. With
      ``window="nmpc"`` and ``single_support="guard"`` a zero action is the guarded NMPC baseline
      (bit for bit in the core; to the float32 rounding of its actions against
      :class:`thruster_biped.NmpcPolicy`). With ``thrust_phases="window"`` no env step falls in single
      support (its thrusters are off): ``single_support`` has no effect there.
    - ``shield``: a correction applies only where the corrected input keeps the margins of the
      phase's reference, the reference's input otherwise (``info["shielded"]``), so that the policy
      acts inside the baseline's constraints: around the guard its worst margin over the guard's
      cases (at least 0, or at least the guard's own where that is negative), around the NMPC its
      force constraints at the interval's start and end, both on the nominal model. The default
      window law and the thrusters off keep no margins: around them the shield has no effect,
      except that ``check_default_law=True`` checks the default law's corrections too (their NMPC
      force margins of one interval at least 0, or at least the law's own input's where that is
      negative; an overridden step applies the law's thrust and the built-in torques).
      ``friction_backoff=b`` in [0, 1) is the shield's friction reserve: it takes those friction
      margins on the cone ``(1 - b) mu`` of the nominal model (combined with the reference's own
      reserve, the larger backoff), so that a ground up to a fraction ``b`` less grippy than the
      model's keeps them too.

    Like the baselines, the reference reads the simulator's state, not the (possibly noisy)
    observation. The NMPC decides absolute inputs and refuses a residual env; a restored state's
    (``set_state``, pickling) window reference plans afresh, as after a reset. docs/MODEL.md §15.
    The flat keywords of earlier versions (``residual_actions``, ``residual_thrust_scale``, ...)
    raise a ``TypeError`` that names this option; ``thruster_biped.upgrade_env_kwargs`` converts
    them (old ``run.json`` files).

    **Thrusters** (``thrusters``): ``"paper"`` is one one-way thruster at the torso mass pushing
    along the torso towards the hip; ``"pair"`` two one-way thrusters at the torso mass, their
    directions 30 degrees either side of the paper's (thruster 0 turned backwards, towards the
    torso's back, thruster 1 forwards), so that together they push along the torso and in unequal
    shares tilt the net force (each net force in their cone has one split); ``"trio"`` is the
    paper's thruster and the pair's, so a net force in that cone can be made in many ways (a force
    along the torso by the middle thruster alone or by the outer two). Each preset thruster has
    the range ``[0, max_thrust]``. A list of dicts gives thrusters one by one, each with the keys
    ``mount_axial`` (along the torso from the hip [m]), ``mount_normal`` (along its forward
    normal [m]), ``direction`` (of positive thrust, from the torso axis, clockwise [rad]; pi
    points at the hip), ``max_thrust`` [N], ``bidirectional`` (range ``[-max, max]`` instead of
    ``[0, max]``), ``disk_area`` [m^2] and ``figure_of_merit`` (the fan's energy model); a missing
    ``max_thrust`` takes the env's ``max_thrust``, any other missing key the paper thruster's
    value; at most 8 thrusters.

    ## Observation Space

    ``Box(low, high, (15 + n_thrusters,), float32)`` with finite bounds; every entry is clipped
    into its bounds (NaN is reported as 0). With ``observation_noise_scale`` > 0 the entries are
    measurements: see Arguments. Angles are measured from the vertical, clockwise
    positive (``q1 > 0``: hip ahead of the stance foot); ``q2`` and ``q3`` are relative angles.

    | Num | Observation                                                         | Min     | Max    | Unit  |
    |-----|---------------------------------------------------------------------|---------|--------|-------|
    | 0   | ``q1`` stance-leg angle                                             | -pi     | pi     | rad   |
    | 1   | ``q2`` swing leg relative to the stance leg                         | -pi     | pi     | rad   |
    | 2   | ``q3`` torso relative to the swing leg                              | -pi     | pi     | rad   |
    | 3   | ``q1'``                                                             | -50     | 50     | rad/s |
    | 4   | ``q2'``                                                             | -50     | 50     | rad/s |
    | 5   | ``q3'``                                                             | -50     | 50     | rad/s |
    | 6   | time left in the DS window (0 in single support)                    | 0       | 0.02   | s     |
    | 7   | stance-foot contact flag (always 1: a stance lift-off ends the episode) | 0   | 1      | -     |
    | 8   | rear-foot contact flag                                              | 0       | 1      | -     |
    | 9   | rear (swing) foot height                                            | -1.265  | 1.265  | m     |
    | 10  | ``y1 = q2 - h_d,2(theta)`` virtual-constraint error                  | -pi     | pi     | rad   |
    | 11  | ``y2 = q3 - h_d,3(theta)``                                           | -pi     | pi     | rad   |
    | 12  | ``y1'``                                                             | -50     | 50     | rad/s |
    | 13  | ``y2'``                                                             | -50     | 50     | rad/s |
    | 14  | phase-velocity error ``q1' - q1'_nominal(theta)``                    | -50     | 50     | rad/s |
    | 15 ... 14 + n | last (clipped) action of each thruster (0 after reset)        | -1      | 1      | -     |
    | 15 + n, 16 + n | last (clipped) torque actions (``"full"`` mode only)     | -1      | 1      | -     |

    ``theta = (q1 - q1_start) / (q1_end - q1_start)`` is the gait phase; ``q1'_nominal`` is the
    stance velocity of the nominal orbit (the zero dynamics), looked up at ``theta`` clamped to
    [0, 1]. ``obs_names`` holds the names of the entries.

    ## Rewards

    ``reward = reward_invariance + reward_friction + reward_thrust + reward_step + reward_speed +
    reward_termination``; each term is in ``info`` (already weighted). The choices behind the
    speed and termination terms are in docs/MODEL.md §15.

    - ``reward_invariance = -invariance_weight * e_inv``, only in the step that ends a window
      (else 0), with ``e_inv = min(e^2, 1)`` [rad^2] and ``e = sqrt(|y|^2 + (0.1 s)^2 (|y'|^2 +
      e_v^2))`` the core's invariance error at the window's last state (docs/MODEL.md §9), ``y``,
      ``y'`` and ``e_v`` as in observation entries 10-14. It is zero exactly when the window hands
      single support a state on the zero-dynamics manifold at the nominal phase velocity.
      ``info["invariance_error"]`` is ``e_inv`` (0 outside window ends); its two parts are
      ``info["invariance_output_error"]`` = ``sqrt(|y|^2 + (0.1 s |y'|)^2)`` [rad] and
      ``info["phase_velocity_error"]`` = ``e_v`` [rad/s] (both 0 outside window ends).
    - ``reward_friction = -friction_weight * (p(m_f) + p(N_min))`` every step, with
      ``p(m) = clip(1 - m / (c W), 0, 2)^2``, ``W = M g`` the robot's weight, ``c =
      friction_margin_threshold``, ``m_f`` the smallest friction margin ``mu N - |T|`` over the feet
      in contact during the step (the DS interval and, at a window end, the single support; with
      ``thrust_phases="gait"`` the step's interval) and ``N_min`` the smallest stance normal force
      during the step's interval (the DS interval; in gait mode also a single-support one). Each part is 0 while its
      margin exceeds ``c W``, 1 on the friction-cone boundary / at zero normal force, and saturates
      at 4 beyond. With ``friction_reward_backoff=b > 0``, ``m_f`` is the smaller of that and
      ``(1 - b) mu_model N - |T|`` of each foot in contact at the step's end (``mu_model`` the
      nominal model's): the friction a ground ``b`` below the model's lacks is charged on every plant.
    - ``reward_thrust = -thrust_weight * sum_i (F_i / F_max,i)^2`` every step (effort; ``F_i`` the
      applied thrust).
    - ``reward_step = step_bonus`` in each step that completes a gait step (a swing-foot impact).
    - ``reward_speed = -speed_weight * clip((v - v_nom) / v_nom, -1, 1)^2`` in each step that
      completes a gait step, ``v`` = ``info["gait_step_speed"]`` the gait step's mean hip speed
      (hip displacement since the previous impact or the reset, over its duration) and ``v_nom``
      = ``env.unwrapped.nominal_speed``, the speed of the gait whose windows end on the nominal
      orbit. It keeps a policy from lowering the invariance error by walking slower.
    - ``reward_termination = -termination_penalty`` in the step that terminates the episode (not
      at a truncation), so that ending an episode early never pays: every other term but the
      step bonus is a cost.

    ## Starting State

    ``Biped::nominal_start()``: the nominal orbit at ``theta = 1`` through the impact map and the
    relabelling, at the first interval of the DS window, stance foot at ``x = 0``. Then each joint
    velocity is multiplied by ``1 + s u_j`` with ``u_j ~ U(-1, 1)`` and ``s = reset_noise_scale``;
    if the rear foot is on the ground the perturbed velocity is projected (least squares) onto the
    velocities that keep it at rest, and the hip velocity follows from the pinned stance foot, so
    the state is consistent with its contacts. Positions are not perturbed. With any
    ``randomize_*`` keyword above 0, each reset first draws the episode's model (seven uniform
    numbers, before the velocity noise), rebuilds the nominal orbit for it and starts from its
    nominal start; the gait (virtual constraints) stays the designed one; ``env.unwrapped.plant()``
    (``plants()`` of the vector env) returns the drawn model. The random numbers come
    from a generator in Rust seeded by ``reset(seed=s)`` (``s`` a non-negative int); ``reset()``
    without a seed continues the generator (the first one draws a seed from ``self.np_random``).

    ## Episode End

    - *Termination* (``terminated=True``, ``info["termination_reason"]``): ``"fall"`` (hip below
      0.4 m), ``"stance_liftoff"`` (stance normal force reached zero, or the stance foot separates
      through the impact of the rear foot coming down in the window), ``"slip"`` (a foot in
      contact left the friction cone, or a foot slides through an impact: docs/MODEL.md §5),
      ``"stalled"`` (phase stopped advancing, or a step took over 3 s), ``"numerical"`` (singular
      dynamics, or a non-finite state or hip work).
    - *Truncation* (``truncated=True``): after ``max_gait_steps`` completed gait steps.

    ``step()`` after the episode ended raises ``SimulationStateError``: call ``reset()``.

    ## Info

    ``reward_*`` (the six terms), ``stance_force`` and ``rear_force`` (``[tangential, normal]`` at
    the end of the DS interval [N]; the rear force is zero when that foot is up), ``rear_contact``,
    ``min_friction_margin`` [N] and ``min_stance_normal`` [N] (as above; bounded by ``-W`` after a
    termination), ``push`` (horizontal impulse of the push drawn for the single support that
    starts in this step, the window-end step [N s], 0 without),
    ``window_end``, ``invariance_error``, ``invariance_output_error`` [rad] and
    ``phase_velocity_error`` [rad/s] (as above), ``gait_steps`` (completed in the episode),
    ``step_completed``, ``gait_step_speed`` [m/s] (0 unless a gait step was completed),
    ``hip_advance`` (forward hip displacement in the step [m]), ``hip_work`` (hip motors'
    mechanical work ``integral |u2 q2'| + |u3 q3'| dt`` in the step [J]), ``thrust_energy`` (the
    thrusters' energy in the step by the fan model ``|F|^1.5 / (FM sqrt(2 rho A))``, docs/MODEL.md
    §4 [J]), ``time`` [s], ``thrust`` (applied [N]), ``shielded`` (``residual.shield``: the reference's
    input, the guard's thrust or the NMPC's inputs, replaced the corrected one in this step) and, when terminated, ``termination_reason``.
    The keys are the Rust core's list, ``env.info_keys`` (``termination_reason`` besides).

    ## Arguments

    ``gymnasium.make("ThrusterBiped-v0", **kwargs)``; unknown keywords raise ``TypeError`` listing
    the valid ones, out-of-range values ``InvalidParameterError`` (a ``ValueError``).

    | Parameter                   | Default   | Description                                             |
    |-----------------------------|-----------|---------------------------------------------------------|
    | ``max_gait_steps``          | 20        | gait steps before truncation                            |
    | ``reset_noise_scale``       | 0.01      | relative noise on the initial joint velocities, [0, 1)   |
    | ``invariance_weight``       | 100.0     | weight of the invariance penalty, [0, 1e6]              |
    | ``friction_weight``         | 0.1       | weight of the friction penalty, [0, 1e6]                |
    | ``friction_margin_threshold`` | 0.1     | ``c``: margin / weight under which the penalty starts    |
    | ``friction_reward_backoff`` | 0.0       | ``b``, the friction penalty's friction reserve: it also charges the margin on the cone ``(1 - b) mu`` of the nominal model at each step's end; 0 off; in [0, 1) |
    | ``thrust_weight``           | 0.05      | weight of the thrust effort, [0, 1e6]                   |
    | ``step_bonus``              | 1.0       | reward per completed gait step, [0, 1e6]                |
    | ``speed_weight``            | 50.0      | weight of the speed-tracking penalty per gait step, [0, 1e6] |
    | ``termination_penalty``     | 10.0      | penalty in the step that terminates the episode, [0, 1e6] |
    | ``residual``                | None      | residual actions: ``None`` (absolute actions) or ``thruster_biped.Residual(window, single_support, thrust_scale, torque_scale, shield)`` or a dict of its fields (see Action Space) |
    | ``observation_noise_scale`` | 0.0       | Gaussian sensor noise: std on the observed joint angles [rad], ten times it on the joint velocities [rad/s]; outputs, phase-velocity error and foot height follow from the noisy values; in [0, 0.1] |
    | ``action_delay``            | 0         | control intervals between an action and its application, 0 or 1 (with 1 the first step after a reset applies its own action; an action held back from single support holds its ignored torque entries at 0) |
    | ``friction``                | 0.3       | ground friction coefficient ``mu``                       |
    | ``max_thrust``              | 60.0      | thrust limit of each preset thruster, and of each listed one without its own [N] (``+1`` of the action), [0, 1000] |
    | ``thrusters``               | "paper"   | ``"paper"``, ``"pair"``, ``"trio"`` or a list of thruster dicts (see Action Space) |
    | ``thrust_phases``           | "window"  | ``"window"``: thrust in the DS window only, one step per window interval; ``"gait"``: thrust in single support too, one step per 2 ms control interval everywhere |
    | ``torque_limit``            | 5.0       | actuator hip-torque limit, both phases [N m] (``+1`` in ``"full"`` mode) |
    | ``single_support_torque_limit`` | inf | hip-torque limit of the single-support controller and its ERG only [N m] (the paper's Fig. 9 presets 5.0 / 0.85 / 0.75); ``inf`` or ``None``: ``torque_limit`` alone |
    | ``randomize_masses``        | 0.0       | domain randomisation per reset: each point mass x ``1 + r U(-1, 1)``, ``r`` in [0, 0.5) |
    | ``randomize_lengths``       | 0.0       | leg and torso lengths x ``1 + r U(-1, 1)``              |
    | ``randomize_friction``      | 0.0       | ``mu`` x ``1 + r U(-1, 1)``                              |
    | ``randomize_thrust_limit``  | 0.0       | thrust limit x ``1 + r U(-1, 1)``                        |
    | ``push_probability``        | 0.0       | chance of a push on the hip in each single support      |
    | ``push_impulse``            | 0.01      | largest horizontal push impulse [N s] (drawn ``U(-1, 1)`` times it, at a phase in [0.2, 0.8]), in [0, 10] |
    | ``action_mode``             | "thrust"  | ``"thrust"`` or ``"full"`` (thrust and hip torques)      |
    | ``render_mode``             | None      | ``"rgb_array"``: stick figure, thrust and ground forces; ``"rgb_array_list"``: the frames at ``render_fps`` of simulated time since the last render, for videos; ``"human"``: the same in a window, in real time (see Rendering) |
    | ``record_trajectory``       | False     | record every integration step of each episode for ``env.unwrapped.trajectory()`` |

    ``gymnasium.make_vec("ThrusterBiped-v0", num_envs=N, **kwargs)`` returns the native Rust vector
    env :class:`thruster_biped.ThrusterBipedVectorEnv` (sub-env ``i`` of a vector reset with seed
    ``s`` reproduces this env reset with seed ``s + i`` exactly).

    ## Rendering

    ``metadata["render_fps"]`` is 50. ``"rgb_array"``: ``render()`` returns a ``(360, 480, 3)`` uint8
    frame of the current state (the camera follows the hip). ``"rgb_array_list"`` (the mode for
    videos): ``render()`` returns the list of frames since the last ``render()`` or the reset (the
    reset's frame first, then one per ``1 / render_fps`` of simulated time; a reset drops the frames
    not rendered yet), gymnasium's ``RenderCollection`` convention, but with the motion inside each
    step: a step owns ``simulated time x render_fps`` frames, give or take one, so none for most
    2 ms DS intervals and about a dozen for a window-end step, whose single support (about 230 ms,
    the swing) happens inside it. ``env.unwrapped.step_frames()`` gives the last step's frames in
    either mode. Recorders that take one frame per step (gymnasium's ``RecordVideo``, which keeps
    only the last frame of each list, SB3's ``VecVideoRecorder``, RL Zoo's ``record_video``) show
    each single support as a jump; :class:`thruster_biped.video.RecordVideo` and
    :class:`thruster_biped.sb3.VecVideoRecorder` (same arguments) record every frame, so a second
    of video is a second of simulated walking. The vector envs render sub-env 0.

    ## State, copies and pickling

    ``env.unwrapped.get_state()`` returns the env's whole mutable state as bytes (simulator state,
    generator position, the episode's domain randomisation, last and delayed action, current
    observation with its sensor noise); ``set_state(b)`` on this env, or on another of the same
    keywords, continues bit for bit, which is what planners that branch need (as MuJoCo envs'
    ``set_state``). ``pickle`` and ``copy.deepcopy`` work on the env, the vector env (whose
    ``get_state()`` is a dict of the sub-envs' bytes, the pending autoresets and the episodes' step
    counts) and the SB3 adapter. Not saved: the NMPC's plan (after ``set_state`` it plans afresh)
    and a recording (it restarts empty).

    ## Errors and limits

    Every error derives from ``thruster_biped.ThrusterBipedError``. Keywords out of their ranges
    (table above), actions that are not real numbers of the right shape (strings, ``None``,
    complex, datetimes, masked entries, numbers beyond float64, NaN, infinity), seeds outside
    ``[0, 2**64)`` and reset ``options`` other than ``None`` or ``{}`` raise
    ``InvalidParameterError`` (a ``ValueError``); a Rust panic raises ``InternalError`` (a
    ``RuntimeError``), never pyo3's ``PanicException``. Every accepted configuration yields finite
    observations, rewards and info values.

    ## Version History

    - v0: initial version (thrust or thrust-and-torque actions, DS-interval steps). Before the
      first release the v0 reward gained ``reward_speed`` and ``reward_termination`` (defaults
      ``speed_weight=50``, ``termination_penalty=10``) and ``invariance_weight`` went from 20 to
      100 (``invariance_weight=20, speed_weight=0, termination_penalty=0`` give the earlier
      reward), docs/MODEL.md §15; and the
      keywords ``residual_actions``, ``residual_thrust_scale``, ``residual_torque_scale``,
      ``observation_noise_scale`` and ``action_delay`` (off by default: the dynamics, the
      observations and the default action map are unchanged). Observation entry 14
      (``phase_velocity_error``) then took the definition of ``info["phase_velocity_error"]`` and
      of the reward's invariance error: the phase is no longer clamped to [0, 1] before the
      nominal orbit is read, and where the orbit is undefined the entry is +50 rad/s instead of 0
      (the two used to differ right after some impacts); every other entry, reward and info value
      is bit for bit the same (tests/python/test_behaviour_hash.py). Then the keywords
      ``thrusters`` (presets ``"paper"``, the default, ``"pair"`` and ``"trio"``, or a list) and
      ``thrust_phases`` (``"window"``, the default, or ``"gait"``): with the defaults every
      episode is bit for bit what it was (the same test). With them a fix of the clock after a
      push: the integration step after a push ended ``ss_step - tau`` too late on the clock (``tau``
      the push's time in its step), which inflated the step's duration, the hip work and the
      gait step's time by up to 2 ms per push; the motion itself is unchanged. Then the keyword
      ``residual_single_support`` (``"off"`` by default, the earlier behaviour), then
      ``residual_shield`` (off by default) and the info key ``shielded``. Then, with
      ``action_delay=1`` only: an action held back from a single-support step holds its hip-torque
      entries (ignored in single support) at 0, so the first window interval after an impact no
      longer applies them. Then the keyword ``residual_window`` (``"default"`` by default, the
      earlier behaviour) and, with ``"nmpc"``, the shield in the window; ``push_impulse`` above
      10 N s is refused. Then the keywords ``residual_shield_friction_backoff`` and
      ``friction_reward_backoff`` (0 by default, the earlier behaviour). Then an impact that
      neither sticking law resolves is solved as the contacts' Coulomb complementarity problem
      (docs/MODEL.md §5): the episodes that ended there as ``"numerical"`` end as ``"slip"`` (a
      foot sliding through the impact) or ``"stance_liftoff"``, and every episode the two laws
      resolved is bit for bit the same (tests/python/test_behaviour_hash.py); ``trajectory()``
      gained ``thrusts``, ``pushes``, ``window_ends`` and ``plant``. Then the seven flat residual
      keywords (``residual_actions``, ``residual_thrust_scale``, ``residual_torque_scale``,
      ``residual_single_support``, ``residual_window``, ``residual_shield``,
      ``residual_shield_friction_backoff``) became the one option ``residual`` (``None`` or
      :class:`thruster_biped.Residual` with a :class:`thruster_biped.Shield`, or their dicts), whose
      every combination is valid: ``single_support="guard"`` with ``thrust_phases="window"`` and a
      shield around references without margins, refused before, are accepted and change nothing,
      and the check of the default law's corrections, switched on before by a shield backoff above
      0, is ``Shield(check_default_law=True)``. Every configuration valid before behaves bit for bit
      as it did (tests/python/test_behaviour_hash.py). The old keywords raise a ``TypeError`` naming
      the option; ``thruster_biped.upgrade_env_kwargs`` converts them, and the benchmark loads old
      ``run.json`` files through it. ``env.config["residual"]`` is the option's dict (or None).
      ``NmpcPolicy`` takes ``options=thruster_biped.NmpcOptions(...)`` (its keywords stay, as a
      shorthand). ``max_thrust`` with a list of ``thrusters``, refused before, is the range of each
      listed thruster that gives no ``max_thrust`` of its own (a list that gives them all is
      unchanged).
      Then the default thrust law's root finding stops once its estimate settles (docs/MODEL.md
      §10) rather than once its bracket is 1e-4 wide, and its Illinois step halves an end's
      error only when the other end was replaced twice in a row: four trial windows a window
      instead of about nine. The level it finds moves by less than 1e-4 of the maximum thrust,
      so residual actions, whose reference it is, and the NMPCs, which start from its level at
      the nominal start, change in the last digits; every episode without residual actions is
      bit for bit the same (tests/python/test_behaviour_hash.py).
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array", "rgb_array_list", "human"], "render_fps": 50}

    def __init__(
        self,
        render_mode: str | None = None,
        action_mode: str = "thrust",
        record_trajectory: bool = False,
        **kwargs: Any,
    ) -> None:
        check_keywords(action_mode, render_mode, kwargs, extra=("record_trajectory",))
        if not isinstance(record_trajectory, (bool, np.bool_)):
            raise InvalidParameterError(f"record_trajectory must be True or False, got {record_trajectory!r}")
        self._sim = _core.Simulator(action_mode=action_mode, **core_keywords(kwargs))
        # Human rendering plays the recorded integration steps back in real time; the rgb_array
        # modes sample them at render_fps (the frames of a step, for videos).
        self._sim.set_recording(bool(record_trajectory) or render_mode is not None)
        self._frames = self._frame_sampler(render_mode)
        self._spec = self._sim.spec()
        self.observation_space, self.action_space = spaces_from_spec(self._spec)
        self.render_mode = render_mode
        self.action_mode = action_mode
        #: The validated keyword parameters.
        self.config: dict[str, Any] = dict(self._spec["config"])
        #: Names of the observation entries.
        self.obs_names: list[str] = list(self._spec["obs_names"])
        #: Keys of the step info (the Rust core's list; ``termination_reason`` besides, when one is).
        self.info_keys: list[str] = list(self._spec["info_keys"])
        #: Mean hip speed of the nominal gait [m/s], the reference of ``reward_speed`` (docs/MODEL.md §9).
        self.nominal_speed: float = float(self._spec["nominal_speed"])
        #: Weight of the robot ``M g`` [N], the scale of the friction penalty and the cost of transport.
        self.robot_weight: float = float(self._spec["total_mass"] * self._spec["gravity"])
        self._seeded = False
        self._last_info: dict[str, Any] | None = None
        # The "human" window opens at the first render (reset's), not here: constructing the env
        # (gymnasium's check_env does, in every render mode) needs no display.
        self._viewer: Any = None
        self._no_display = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        check_reset_options(options)
        check_seed(seed)
        super().reset(seed=seed)
        if seed is None and not self._seeded:
            seed = int(self.np_random.integers(0, 2**63))
        self._seeded = True
        obs = self._sim.reset(seed)
        self._last_info = None
        if self._frames is not None:
            self._frames.reset(self._sim.state())
        if self.render_mode == "human":
            if self._viewer is not None:
                self._viewer.reset()
            self.render()
        return obs, {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        # Shapes and real-number types are checked here; values (NaN, infinity) by the core.
        a = as_real_array(action, self.action_space.shape)
        obs, reward, terminated, truncated, info = self._sim.step(a)
        self._last_info = info
        if self._frames is not None:
            self._frames.advance(self._sim)
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, info

    def render(self) -> np.ndarray | list[np.ndarray] | None:
        """``rgb_array``: a ``(360, 480, 3)`` uint8 stick figure of the current state with the last
        step's thrust as an exhaust plume (orange) and its ground forces (green).
        ``rgb_array_list``: the list of such frames at ``render_fps`` of simulated time since the
        last ``render()`` or the reset (the reset's frame first; gymnasium's ``RenderCollection``
        convention): all the motion, a window-end step's single support included; see
        :meth:`step_frames`. ``human``: the
        same frames in a window, called by ``reset`` and ``step``; a step's integration steps
        (the whole single support after a window) are played back in real time at
        ``render_fps``; returns ``None``. The window opens at the first call; without a display
        that call warns (gymnasium's logger) and human rendering stays off. ``None`` when
        ``render_mode`` is None."""
        if self.render_mode == "human":
            if self._viewer is None and not self._no_display:
                from thruster_biped.render import HumanViewer

                try:
                    self._viewer = HumanViewer("ThrusterBiped-v0", self.metadata["render_fps"])
                except InvalidParameterError as e:
                    self._no_display = True
                    gym.logger.warn(f"{e}; human rendering is off")
            if self._viewer is not None:
                self._viewer.play(self._sim.trajectory(self._viewer.shown), self._spec)
            return None
        if self.render_mode == "rgb_array_list":
            return self._frames.pop(self._spec)
        if self.render_mode != "rgb_array":
            return None
        from thruster_biped.render import draw_frame

        return draw_frame(self._sim.state(), self._spec, self._last_info)

    @staticmethod
    def _frame_sampler(render_mode: str | None) -> Any:
        """The sampler of the frames at ``render_fps`` in the rgb_array modes, else None."""
        if render_mode not in ("rgb_array", "rgb_array_list"):
            return None
        from thruster_biped.render import FrameSampler

        return FrameSampler(ThrusterBipedEnv.metadata["render_fps"], accumulate=render_mode == "rgb_array_list")

    def step_frames(self) -> list[np.ndarray]:
        """The frames of the last step at ``render_fps`` of simulated time (after ``reset``: its
        frame), in the ``rgb_array`` and ``rgb_array_list`` modes; reading them changes nothing.

        Frame ``k`` of an episode shows simulated time ``k / render_fps`` after the reset (the first
        integration step at or after it); a step owns the frames whose times fall in the time it
        simulated, so it has ``simulated time x render_fps`` frames, give or take one: none for most
        2 ms DS intervals, about a dozen for a window-end step (its whole single support). This is
        what video recorders that take one frame per step need to show the swing:
        :class:`thruster_biped.video.RecordVideo` and :class:`thruster_biped.sb3.VecVideoRecorder`
        call it. ``InvalidParameterError`` in the other render modes.
        """
        if self._frames is None:
            raise InvalidParameterError(
                f"step_frames() needs render_mode='rgb_array' or 'rgb_array_list', not {self.render_mode!r}"
            )
        return self._frames.last_step(self._spec)

    def close(self) -> None:
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    def trajectory(self) -> dict[str, Any]:
        """Every integration step of the episode so far (``record_trajectory=True``), as numpy
        arrays: ``time`` [s], ``in_window``, ``gait_step``, ``qe`` and ``qde`` (floating coordinates
        and velocities, ``(n, 5)``), ``torque`` [N m], ``thrust_force`` [N] and ``thrust`` [N],
        ``thrusts`` (each thruster's thrust [N], ``(n, n_thrusters)``, 0 while they are off),
        ``stance_force`` and ``rear_force`` (``[tangential, normal]`` [N], NaN off contact),
        ``stance_anchor`` [m]; ``events`` as ``(time, gait_step, name)``; ``pushes`` (``(k, 3)``:
        time, horizontal and vertical impulse [N s]); ``window_ends`` (``(k, 2)``: time and the
        invariance error [rad], whose square is ``info["invariance_error"]``); ``plant`` (the
        episode's :meth:`plant`); ``completed_steps`` and ``termination_reason``. The layout of :func:`thruster_biped.model.simulate_walk`, so the
        figure scripts draw a learned policy's walk and the baselines' the same way.
        """
        t = self._sim.trajectory()
        if t is None:
            raise InvalidParameterError("trajectory() needs gymnasium.make(..., record_trajectory=True)")
        return t

    def state(self) -> dict[str, Any]:
        """The simulator state (floating coordinates, velocities, anchors, phase, time)."""
        return self._sim.state()

    def plant(self) -> dict[str, Any]:
        """The episode's plant, drawn at the last reset under domain randomisation (``randomize_*``),
        else the nominal model: ``torso_mass``, ``hip_mass``, ``leg_mass`` [kg], ``leg_length``,
        ``leg_com``, ``torso_com`` [m], ``friction`` [-], ``torque_limit``,
        ``single_support_torque_limit`` [N m], and per thruster ``max_thrust`` [N],
        ``thruster_mount``, ``thruster_mount_normal`` [m] and ``thruster_direction`` [rad]. The
        controllers of the benchmark plan on the nominal model; this is what they do not see."""
        return self._sim.plant()

    def get_state(self) -> bytes:
        """The env's whole mutable state as bytes: the simulator state, the generator's position,
        the episode's domain randomisation, the last and the delayed action and the current
        observation (its sensor noise included). :meth:`set_state` on this env, or on another of the
        same keywords, then continues bit for bit. The NMPC's plan is not saved (a restored env's
        NMPC plans afresh) and a recording restarts empty. Pickling and ``copy.deepcopy`` use it."""
        return self._sim.get_state()

    def set_state(self, state: bytes) -> None:
        """Restores :meth:`get_state`'s bytes; anything else raises ``InvalidParameterError`` and
        changes nothing."""
        if not isinstance(state, (bytes, bytearray, memoryview)):
            raise InvalidParameterError(f"state must be the bytes of get_state(), got {type(state).__name__}")
        self._sim.set_state(bytes(state))
        self._last_info = None
        self._seeded = True  # the restored generator goes on: a reset without a seed continues it

    def __getstate__(self) -> dict[str, Any]:
        # The human window belongs to this process; a copy opens its own at its first render.
        state = self.__dict__.copy()
        state["_viewer"] = None
        return state

    def nmpc_action(self, horizon: str = "window", model: str = "nominal",
                    single_support: str = "guard", design_push: float | None = None,
                    friction_backoff: float | None = None, *,
                    options: NmpcOptions | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """The reference NMPC's action for the current state and its solver report.

        The NMPC (Rust, Clarabel) reads the full simulator state, not the observation; its plan
        persists across the episode's steps. ``options`` (:class:`thruster_biped.NmpcOptions`), or
        its fields ``horizon``, ``model``, ``single_support``, ``design_push`` and
        ``friction_backoff`` as keywords, as in :class:`thruster_biped.NmpcPolicy`, which gives the
        Stable-Baselines3 ``predict`` interface.
        """
        options = NmpcOptions.resolve(options, horizon=horizon, model=model, single_support=single_support,
                                      design_push=design_push, friction_backoff=friction_backoff)
        action, info = self._sim.nmpc_action(options.as_dict())
        return action.astype(np.float32), info
