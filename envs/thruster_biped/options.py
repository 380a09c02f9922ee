"""The env's and the NMPC baseline's nested options as frozen dataclasses: :class:`Residual` and
:class:`Shield` (the env's ``residual`` keyword), :class:`NmpcOptions` (``NmpcPolicy``'s options),
and :func:`upgrade_env_kwargs`, which turns the flat ``residual_*`` keywords of earlier versions
(old ``run.json`` files) into the ``residual`` option.

Each checks itself with the Rust core's own parser, so that a dataclass, a dict and the core accept
and refuse the same values (``InvalidParameterError``, a ``ValueError``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Mapping

from thruster_biped import _core
from thruster_biped._core import InvalidParameterError


@dataclass(frozen=True)
class Shield:
    """The shield of residual actions: a correction applies only where it keeps the margins of the
    phase's reference, the reference's input otherwise (``info["shielded"]``), docs/MODEL.md §18.

    What it checks, all on the nominal model: around the stance guard (``single_support="guard"``)
    the guard's worst margin over its cases (at least 0, or at least the guard's own where that is
    negative); around the NMPC (``window="nmpc"``) the NMPC's force margins at the interval's start
    and end; around the default window law, which keeps no margins, nothing unless
    ``check_default_law``; around the thrusters off in single support nothing (no effect there).
    """

    #: The shield's friction reserve ``b`` in [0, 1): the margins are checked on the cone
    #: ``(1 - b) mu`` of the nominal model, combined with the reference's own reserve (the larger
    #: backoff), so that a ground up to a fraction ``b`` less grippy keeps them too. Default 0.
    friction_backoff: float = 0.0
    #: Also check the default window law's corrections: they stand only where the worst of the
    #: NMPC's force margins of the interval (on the cone of ``friction_backoff``) stays at least 0,
    #: or at least the law's own input's where that is negative; an overridden step applies the
    #: law's thrust and the built-in torques. No effect with ``window="nmpc"``. Default False.
    check_default_law: bool = False

    def __post_init__(self) -> None:
        _core.residual_option({"shield": dataclasses.asdict(self)})


@dataclass(frozen=True)
class Residual:
    """Residual actions (the env's ``residual`` keyword): each action entry is a bounded correction
    around a reference input instead of an absolute input, so that a zero action is the reference.
    Every combination of the fields is valid with every other keyword (docs/MODEL.md §15, §18).

    ``gymnasium.make("ThrusterBiped-v0", residual=Residual(...))``; a dict of the same fields (a
    missing one at its default, ``shield`` a dict or :class:`Shield`) works too, and
    ``env.unwrapped.config["residual"]`` is that dict.
    """

    #: The reference in the DS window: ``"default"``, the default thrust law (the level that returns
    #: the nominal stance velocity at the window's end) and the built-in torques, or ``"nmpc"``, the
    #: NMPC baseline's inputs (window-only, nominal model; in ``"full"`` mode its hip torques too).
    window: str = "default"
    #: The reference in single support: ``"off"``, the thrusters off, or ``"guard"``, the NMPC
    #: baseline's stance guard (default parameters, nominal model). It acts only with
    #: ``thrust_phases="gait"``; with ``"window"`` the thrusters are off in single support anyway.
    single_support: str = "off"
    #: Largest thrust correction, ``+1`` of a thruster entry [N], > 0.
    thrust_scale: float = 20.0
    #: Largest hip-torque correction, ``+1`` of a torque entry in ``"full"`` mode [N m], > 0 (no
    #: effect in ``"thrust"`` mode).
    torque_scale: float = 1.0
    #: The shield around the corrections (None: every correction applies).
    shield: Shield | None = None

    def __post_init__(self) -> None:
        if isinstance(self.shield, Mapping):
            object.__setattr__(self, "shield", _from_mapping(Shield, self.shield, "residual.shield"))
        elif self.shield is not None and not isinstance(self.shield, Shield):
            raise InvalidParameterError(f"residual.shield must be None, a Shield or a dict, got {self.shield!r}")
        _core.residual_option(self.as_dict())

    def as_dict(self) -> dict[str, Any]:
        """The option as the env's config holds it (``shield`` a dict or None)."""
        return dataclasses.asdict(self)


def _from_mapping(cls: type, mapping: Mapping[str, Any], name: str) -> Any:
    """``cls(**mapping)``, an unknown key an ``InvalidParameterError`` that lists the valid ones."""
    fields = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(map(str, mapping)) - set(fields))
    if unknown:
        raise InvalidParameterError(f"{name}: unknown key(s) {unknown}; valid: {fields}")
    return cls(**mapping)


def residual_keyword(value: Any) -> dict[str, Any] | None:
    """The ``residual`` keyword's value as the core takes it: None, or the dict of a
    :class:`Residual` (given as one or as a dict of its fields)."""
    if value is None:
        return None
    if isinstance(value, Mapping):
        value = _from_mapping(Residual, value, "residual")
    if not isinstance(value, Residual):
        raise InvalidParameterError(f"residual must be None, a thruster_biped.Residual or a dict of its fields, got {value!r}")
    return value.as_dict()


#: The flat keywords of earlier versions that the ``residual`` option replaced.
LEGACY_RESIDUAL_KEYS: tuple[str, ...] = (
    "residual_actions", "residual_thrust_scale", "residual_torque_scale", "residual_single_support",
    "residual_window", "residual_shield", "residual_shield_friction_backoff",
)

#: The legacy keys' defaults (with which they did nothing).
_LEGACY_DEFAULTS = {"residual_actions": False, "residual_thrust_scale": 20.0, "residual_torque_scale": 1.0,
                    "residual_single_support": "off", "residual_window": "default", "residual_shield": False,
                    "residual_shield_friction_backoff": 0.0}


def upgrade_env_kwargs(kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """``kwargs`` with the flat ``residual_*`` keywords of earlier versions (an old ``run.json``'s
    ``env_kwargs``, RL Zoo's ``config.yml``) replaced by the ``residual`` option, which behaves bit
    for bit as they did; keywords without them come back unchanged (a copy).

    ``residual_actions=True`` becomes ``residual={window, single_support, thrust_scale,
    torque_scale, shield}`` from ``residual_window``, ``residual_single_support``,
    ``residual_thrust_scale`` and ``residual_torque_scale``; ``residual_shield=True`` becomes
    ``shield={"friction_backoff": b, "check_default_law": b > 0}`` with ``b =
    residual_shield_friction_backoff`` (a backoff above 0 used to switch the default law's check on).
    Without ``residual_actions`` the scales did nothing and are dropped (``residual=None``). Old
    keywords that were refused then (a reference or shield without ``residual_actions``) and a
    ``residual`` beside old keywords raise ``InvalidParameterError``.
    """
    old = {k: kwargs[k] for k in LEGACY_RESIDUAL_KEYS if k in kwargs}
    upgraded = {k: v for k, v in kwargs.items() if k not in LEGACY_RESIDUAL_KEYS}
    if not old:
        return upgraded
    if "residual" in kwargs:
        raise InvalidParameterError(f"the keyword residual and the old flat keys {sorted(old)} cannot be upgraded together")
    get = lambda key: old.get(key, _LEGACY_DEFAULTS[key])  # noqa: E731
    if not get("residual_actions"):
        refused = [k for k in ("residual_single_support", "residual_window", "residual_shield", "residual_shield_friction_backoff")
                   if get(k) != _LEGACY_DEFAULTS[k]]
        if refused:
            raise InvalidParameterError(f"the old keys {refused} needed residual_actions=True; they were never valid without it")
        upgraded["residual"] = None
        return upgraded
    backoff = get("residual_shield_friction_backoff")
    if not get("residual_shield") and backoff != 0.0:
        raise InvalidParameterError("the old key residual_shield_friction_backoff needed residual_shield=True")
    shield = {"friction_backoff": backoff, "check_default_law": bool(backoff > 0)} if get("residual_shield") else None
    upgraded["residual"] = Residual(
        window=get("residual_window"), single_support=get("residual_single_support"),
        thrust_scale=get("residual_thrust_scale"), torque_scale=get("residual_torque_scale"),
        shield=None if shield is None else Shield(**shield),
    ).as_dict()
    return upgraded


def legacy_keyword_error(kwargs: Mapping[str, Any]) -> TypeError | None:
    """The error for old flat ``residual_*`` keywords passed to the env (None without any): it
    names the ``residual`` option and, where they upgrade, their equivalent."""
    old = sorted(k for k in kwargs if k in LEGACY_RESIDUAL_KEYS)
    if not old:
        return None
    try:
        equivalent = f"; here residual={upgrade_env_kwargs({k: kwargs[k] for k in old})['residual']!r}"
    except InvalidParameterError as e:
        equivalent = f" ({e})"
    return TypeError(
        f"the keyword(s) {', '.join(old)} were replaced by the option residual=thruster_biped.Residual(window=..., "
        f"single_support=..., thrust_scale=..., torque_scale=..., shield=thruster_biped.Shield(...)) or None "
        f"(thruster_biped.upgrade_env_kwargs converts old flat keywords){equivalent}"
    )


@dataclass(frozen=True)
class NmpcOptions:
    """The options of the NMPC baseline (:class:`thruster_biped.NmpcPolicy`, the env's
    ``nmpc_action``), one value shared with the Rust core's ``NmpcOptions``.

    ``design_push`` and ``friction_backoff`` are the stance guard's, so they need
    ``single_support="guard"``; ``None`` takes the default. Any other value raises
    :class:`InvalidParameterError`.
    """

    #: What the NMPC's cost sees: ``"window"`` (the paper's baseline, the DS window only) or
    #: ``"impact"`` (plans across the impact, docs/MODEL.md §12).
    horizon: str = "window"
    #: The system it plans on: ``"nominal"`` (the env's nominal model) or ``"true"`` (the episode's
    #: plant, an oracle under domain randomisation), docs/MODEL.md §14.
    model: str = "nominal"
    #: Its thrust in single support (``thrust_phases="gait"``): ``"guard"``, the stance guard on the
    #: model it plans on, or ``"off"``, the thrusters off (docs/MODEL.md §18).
    single_support: str = "guard"
    #: The stance guard's design impulse [N s], >= 0 (None: its default, 0.04 N s).
    design_push: float | None = None
    #: The stance guard's friction reserve ``b`` in [0, 1): its margins on the cone ``(1 - b) mu``
    #: of the model it plans on; the window NMPC plans on the reserve combined with its own (the
    #: larger backoff). None: the guard's 0 and the NMPC's own 0.05.
    friction_backoff: float | None = None

    def __post_init__(self) -> None:
        for name in ("design_push", "friction_backoff"):
            value = getattr(self, name)
            if isinstance(value, bool) or (value is not None and not isinstance(value, (int, float))):
                raise InvalidParameterError(f"NmpcOptions {name} must be a number or None, got {value!r}")
        _core.nmpc_options(self.as_dict())

    def as_dict(self) -> dict[str, Any]:
        """The options as the core takes them."""
        return dataclasses.asdict(self)

    @classmethod
    def resolve(cls, options: NmpcOptions | None, **shorthand: Any) -> NmpcOptions:
        """``options``, or with None the options made of the keyword shorthand (``horizon``,
        ``model``, ``single_support``, ``design_push``, ``friction_backoff``); both at once raise
        :class:`InvalidParameterError`."""
        given = {k: v for k, v in shorthand.items() if v != getattr(cls, k)}
        if options is None:
            return cls(**shorthand)
        if not isinstance(options, NmpcOptions):
            raise InvalidParameterError(f"options must be a thruster_biped.NmpcOptions, got {options!r}")
        if given:
            raise InvalidParameterError(f"give either options or the keywords {sorted(given)}, not both")
        return options
