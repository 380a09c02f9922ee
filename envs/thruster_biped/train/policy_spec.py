"""Policies named by a typed spec: what to build (its kind and options) and the env it drives
(its env keywords), with the name results record and the labels tables and figures show.

A :class:`PolicySpec` comes from the command line's shorthand (:func:`parse_policy`), from a
YAML or JSON file (:func:`load_policy_file`, ``--policy-file``), or from the registry of named
baselines (:data:`BASELINES`), the one list of them that the benchmark, the sweep, the policy
selection, the figures, the report and the main job read::

    nmpc-full                                   # a registered baseline
    nmpc-full:thrusters=pair,thrust_phases=gait # a base name with options after a colon
    runs/ppo/final_model.zip                    # a learned policy (an SB3 checkpoint)

Base names: ``nmpc`` (thrust channels), ``nmpc-full`` (thrust and hip torques), their
across-impact variants ``nmpc-impact`` and ``nmpc-full-impact`` (``NmpcPolicy(env,
horizon="impact")``; every NMPC plans on the nominal model), ``default`` (the default thrust law),
``zero`` (thrusters off). Options after the colon, ``key=value`` separated by commas: the robot's
``thrusters`` and ``thrust_phases`` (env keywords, any base); for the NMPCs their thrust in single
support, ``single_support`` (``"guard"`` by default, ``"off"``), the guard's design impulse
``design_push`` [N s] and its friction reserve ``friction_backoff`` [-] (its cone and the window
NMPC's at ``(1 - friction_backoff) mu``); for ``default``, ``single_support=guard`` runs the
default law with the NMPC's stance guard (on ``thrust_phases=gait``): the reference of the
residual policies around the guard, as a zero correction in their env
(``residual=Residual(single_support="guard")``); ``single_support=off`` (its default) keeps the
thrusters off in single support.

A spec file holds one spec or a list of them, as mappings or shorthand strings, at its top level or
under ``policies:``::

    policies:
      - nmpc-full:thrusters=pair,thrust_phases=gait
      - kind: nmpc
        options: {horizon: impact, single_support: "off"}
        env_kwargs: {action_mode: full, thrusters: pair}
        label: across-impact NMPC without its guard

A spec that the shorthand can express is named by it (results record that name); another needs a
``name``. This module imports neither Stable-Baselines3 nor the simulator's policies: building a
policy is :func:`thruster_biped.train.benchmark.make_policy`'s.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

from thruster_biped import InvalidParameterError, NmpcOptions, Residual

#: What a spec builds: an NMPC (``thruster_biped.NmpcPolicy``), the default thrust law (or a zero
#: correction in a residual env), zero thrust, or a learned SB3 checkpoint.
KINDS = ("nmpc", "default", "zero", "learned")

#: The options an ``nmpc`` spec takes: the fields of :class:`thruster_biped.NmpcOptions`
#: (``horizon``, ``model``, ``single_support``, ``design_push`` [N s], ``friction_backoff`` [1]).
NMPC_OPTIONS = tuple(f.name for f in dataclasses.fields(NmpcOptions))
#: The env's residual option of the default law with the stance guard (``default:...,single_support=guard``).
GUARD_REFERENCE = Residual(single_support="guard").as_dict()
#: The options of each kind (a learned spec's ``path`` is its checkpoint).
KIND_OPTIONS: dict[str, tuple[str, ...]] = {"nmpc": NMPC_OPTIONS, "default": (), "zero": (), "learned": ("path",)}

#: The shorthand's base names: (kind, NMPC horizon, action mode).
BASE_NAMES: dict[str, tuple[str, str | None, str]] = {
    "nmpc": ("nmpc", "window", "thrust"),
    "nmpc-full": ("nmpc", "window", "full"),
    "nmpc-impact": ("nmpc", "impact", "thrust"),
    "nmpc-full-impact": ("nmpc", "impact", "full"),
    "default": ("default", None, "thrust"),
    "zero": ("zero", None, "thrust"),
}

#: Options the shorthand takes after a colon and where each goes: the env's keywords or the NMPC's.
SHORTHAND_OPTIONS = {"thrusters": "env", "thrust_phases": "env", "single_support": "nmpc", "design_push": "nmpc",
                     "friction_backoff": "nmpc"}

#: The pair robot (two thrusters, 30 degrees either side, acting through the whole gait), as options.
PAIR_ROBOT = "thrusters=pair,thrust_phases=gait"


class PolicySpecError(InvalidParameterError):
    """A policy name, spec or spec file that names no policy: an unknown kind, base name, option
    or key, or a value of the wrong form (an :class:`thruster_biped.InvalidParameterError`, so
    also a ``ValueError``)."""


def _frozen(mapping: Mapping[str, Any] | None) -> Mapping[str, Any]:
    return MappingProxyType(dict(mapping or {}))


@dataclass(frozen=True)
class PolicySpec:
    """One policy: what to build and the env it drives.

    Construct it through :func:`parse_policy`, :meth:`from_dict` or the registry; the constructor
    checks the kind and the option keys (:class:`PolicySpecError`)."""

    #: One of :data:`KINDS`.
    kind: str
    #: The kind's options: an NMPC's :class:`thruster_biped.NmpcOptions` fields (unset ones take
    #: its defaults), a learned policy's checkpoint ``path``; none for the others.
    options: Mapping[str, Any] = field(default_factory=dict)
    #: The env keywords of the channels the policy drives (``action_mode``, ``thrusters``,
    #: ``thrust_phases``, the ``residual`` option of a reference); the benchmark's conditions come on
    #: top. A learned policy's are read from its run when it is deployed, not kept here.
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    #: The name results record (the shorthand by default; a checkpoint's path for a learned one).
    name: str = ""
    #: A readable name for tables (the name by default).
    label: str = ""
    #: A name short enough for a legend or a panel's title (the label by default).
    short_label: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise PolicySpecError(f"unknown policy kind {self.kind!r}: valid {list(KINDS)}")
        if not isinstance(self.options, Mapping) or not isinstance(self.env_kwargs, Mapping):
            raise PolicySpecError(f"a policy spec's options and env_kwargs are mappings, got {self.options!r} and "
                                  f"{self.env_kwargs!r}")
        unknown = sorted(set(self.options) - set(KIND_OPTIONS[self.kind]))
        if unknown:
            raise PolicySpecError(f"unknown option(s) {unknown} of a {self.kind!r} policy: valid "
                                  f"{list(KIND_OPTIONS[self.kind])}")
        if self.kind == "nmpc":
            try:
                NmpcOptions(**self.options)
            except InvalidParameterError as e:
                raise PolicySpecError(f"bad options {dict(self.options)} of a 'nmpc' policy: {e}") from None
        if self.kind == "learned" and not isinstance(self.options.get("path"), str):
            raise PolicySpecError(f"a learned policy's options name its checkpoint: {{path: model.zip}}, got "
                                  f"{dict(self.options)!r}")
        object.__setattr__(self, "options", _frozen(self.options))
        object.__setattr__(self, "env_kwargs", _frozen(self.env_kwargs))
        if not self.name:
            name = self.options["path"] if self.kind == "learned" else shorthand(self)
            if name is None:
                raise PolicySpecError(f"a {self.kind!r} policy with options {dict(self.options)} and env keywords "
                                      f"{dict(self.env_kwargs)} has no shorthand name: give it a name")
            object.__setattr__(self, "name", name)
        if not self.label:
            object.__setattr__(self, "label", self.name)
        if not self.short_label:
            object.__setattr__(self, "short_label", "learned (PPO)" if self.kind == "learned" else self.label)

    @property
    def short_name(self) -> str:
        """The name in the benchmark's tables and plots: a checkpoint's run folder (and the folder
        above it, if any: ``gait/seed3``), a baseline's name with its options' values
        (``nmpc-full:pair,gait``)."""
        return short_name(self.name)

    @property
    def channels(self) -> str | None:
        """The action channels an NMPC drives (``"full"`` or ``"thrust"``), ``"any"`` for the
        default law and zero thrust (compared with every learned configuration), None for a learned
        policy (its run's)."""
        if self.kind == "learned":
            return None
        return self.env_kwargs.get("action_mode", "thrust") if self.kind == "nmpc" else "any"

    @property
    def path(self) -> Path | None:
        """A learned policy's checkpoint (None for the others)."""
        return Path(self.options["path"]) if self.kind == "learned" else None

    def to_dict(self) -> dict[str, Any]:
        """The spec as plain data (YAML/JSON), read back by :meth:`from_dict`."""
        return dict(kind=self.kind, options=dict(self.options), env_kwargs=dict(self.env_kwargs), name=self.name,
                    label=self.label, short_label=self.short_label)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | str) -> PolicySpec:
        """A spec from plain data: a mapping with ``kind`` and optionally ``options``,
        ``env_kwargs``, ``name``, ``label``, ``short_label``, or a shorthand string."""
        if isinstance(data, str):
            return parse_policy(data)
        if not isinstance(data, Mapping):
            raise PolicySpecError(f"a policy spec is a mapping or a shorthand string, got {data!r}")
        keys = ("kind", "options", "env_kwargs", "name", "label", "short_label")
        unknown = sorted(set(data) - set(keys))
        if unknown or "kind" not in data:
            raise PolicySpecError(f"a policy spec has the keys {list(keys)} ('kind' required), got {sorted(data)}")
        for key in ("name", "label", "short_label"):
            if not isinstance(data.get(key, ""), str):
                raise PolicySpecError(f"a policy spec's {key} is a string, got {data[key]!r}")
        return cls(kind=data["kind"], options=data.get("options") or {}, env_kwargs=data.get("env_kwargs") or {},
                   name=data.get("name", ""), label=data.get("label", ""), short_label=data.get("short_label", ""))


def split_shorthand(name: str) -> tuple[str, list[tuple[str, str]]]:
    """A shorthand name's base and its options as ``(key, value)`` pairs in their order
    (``PolicySpecError`` for an option without ``=``)."""
    base, _, options = name.partition(":")
    pairs = []
    for option in filter(None, options.split(",")):
        key, eq, value = option.partition("=")
        if not eq:
            raise PolicySpecError(f"bad option {option!r} of baseline {name!r}: valid key=value with key in "
                                  f"{_valid_keys(base)}")
        pairs.append((key, value))
    return base, pairs


def _valid_keys(base: str) -> list[str]:
    nmpc = base in BASE_NAMES and BASE_NAMES[base][0] == "nmpc"
    return [k for k, v in SHORTHAND_OPTIONS.items() if v == "env" or nmpc] + (["single_support"] if base == "default" else [])


def short_name(policy: str) -> str:
    """:attr:`PolicySpec.short_name` of a recorded policy name."""
    if policy.endswith(".zip"):
        path = Path(policy)
        if path.stem.endswith("final_model") or path.stem.endswith("best_model"):
            return "/".join(path.parent.parts[-2:]) or path.stem
        return "/".join([*path.parent.parts[-1:], path.stem])
    try:
        base, pairs = split_shorthand(policy)
    except PolicySpecError:
        return policy  # a spec file's own name
    return f"{base}:{','.join(v for _, v in pairs)}" if pairs else base


def parse_policy(name: str | PolicySpec) -> PolicySpec:
    """The spec a command-line name stands for: a registered baseline (with its labels), a base
    name with options after a colon, or an SB3 checkpoint's path (``.zip``); a spec is returned as
    it is. ``PolicySpecError`` for anything else."""
    if isinstance(name, PolicySpec):
        return name
    if not isinstance(name, str) or not name:
        raise PolicySpecError(f"a policy is a baseline name or an SB3 .zip, got {name!r}")
    if name in BASELINES:
        return BASELINES[name]
    if name.endswith(".zip"):
        return PolicySpec("learned", {"path": name}, name=name)
    return _parse_shorthand(name)


def _parse_shorthand(name: str) -> PolicySpec:
    base, pairs = split_shorthand(name)
    kind = BASE_NAMES[base][0] if base in BASE_NAMES else None
    env_kwargs: dict[str, Any] = {}
    nmpc_kwargs: dict[str, Any] = {}
    for key, value in pairs:
        option = f"{key}={value}"
        guard_option = base == "default" and key == "single_support"
        if key not in SHORTHAND_OPTIONS or (SHORTHAND_OPTIONS[key] == "nmpc" and kind != "nmpc" and not guard_option):
            raise PolicySpecError(f"bad option {option!r} of baseline {name!r}: valid key=value with key in "
                                  f"{_valid_keys(base)}")
        if guard_option:
            if value not in ("off", "guard"):
                raise PolicySpecError(f"bad option {option!r} of baseline {name!r}: single_support is 'off' or 'guard'")
            if value == "guard":
                env_kwargs["residual"] = dict(GUARD_REFERENCE)
            continue
        if key in ("design_push", "friction_backoff"):
            try:
                nmpc_kwargs[key] = float(value)
            except ValueError:
                unit = "[N s]" if key == "design_push" else "in [0, 1)"
                raise PolicySpecError(f"bad option {option!r} of baseline {name!r}: {key} is a number {unit}") from None
            continue
        (env_kwargs if SHORTHAND_OPTIONS[key] == "env" else nmpc_kwargs)[key] = value
    if kind is None:
        raise PolicySpecError(f"unknown baseline {base!r} in {name!r}: valid {[*BASE_NAMES]} or an SB3 .zip")
    _, horizon, action_mode = BASE_NAMES[base]
    options = {"horizon": horizon, **nmpc_kwargs} if kind == "nmpc" else {}
    return PolicySpec(kind, options, {"action_mode": action_mode, **env_kwargs}, name=name)


def shorthand(spec: PolicySpec) -> str | None:
    """The shorthand name of a spec's kind, options and env keywords (options in the order
    ``thrusters, thrust_phases, single_support, design_push, friction_backoff``), or None where the
    shorthand cannot say it (another option or env keyword)."""
    if spec.kind == "learned":
        return None
    env = dict(spec.env_kwargs)
    options = dict(spec.options)
    horizon = options.pop("horizon", "window") if spec.kind == "nmpc" else None
    action_mode = env.pop("action_mode", "thrust")
    base = next((b for b, v in BASE_NAMES.items() if v == (spec.kind, horizon, action_mode)), None)
    if base is None:
        return None
    pairs = [(k, env.pop(k)) for k in ("thrusters", "thrust_phases") if k in env]
    if spec.kind == "default" and _residual_option(env.get("residual")) == GUARD_REFERENCE:
        del env["residual"]
        pairs.append(("single_support", "guard"))
    pairs += [(k, options.pop(k)) for k in ("single_support", "design_push", "friction_backoff") if k in options]
    if env or options or not all(isinstance(v, (str, int, float)) and not isinstance(v, bool) for _, v in pairs):
        return None
    name = base + (":" + ",".join(f"{k}={v}" for k, v in pairs) if pairs else "")
    try:
        same = _parse_shorthand(name)
    except PolicySpecError:
        return None
    return name if (same.options, same.env_kwargs) == (spec.options, spec.env_kwargs) else None


def _residual_option(value: Any) -> dict[str, Any] | None:
    """A residual option given as a (possibly partial) mapping, with its defaults filled in."""
    if not isinstance(value, Mapping):
        return None
    try:
        return Residual(**value).as_dict()
    except (InvalidParameterError, TypeError):
        return None


def policy_specs(names: Iterable[str | PolicySpec] = (), files: Iterable[str | Path] = ()) -> list[PolicySpec]:
    """The specs of command-line names, then those of spec files, in order."""
    specs = [parse_policy(n) for n in names]
    for path in files:
        specs.extend(load_policy_file(path))
    return specs


def load_policy_file(path: str | Path) -> list[PolicySpec]:
    """The specs of a YAML (``.yaml``, ``.yml``) or JSON file: one spec, or a list of them, at the
    top level or under ``policies:`` (see the module's docstring)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise PolicySpecError(f"cannot read the policy file {str(path)!r}: {e}") from None
    try:
        if path.suffix in (".yaml", ".yml"):
            import yaml

            data = yaml.safe_load(text)
        else:
            data = json.loads(text)
    except ValueError as e:  # json.JSONDecodeError and yaml.YAMLError are ValueErrors
        raise PolicySpecError(f"{path}: not valid {'YAML' if path.suffix != '.json' else 'JSON'}: {e}") from None
    except Exception as e:
        if type(e).__module__.startswith("yaml"):
            raise PolicySpecError(f"{path}: not valid YAML: {e}") from None
        raise
    if isinstance(data, Mapping) and "policies" in data:
        if set(data) != {"policies"}:
            raise PolicySpecError(f"{path}: a policy file with 'policies' has no other keys, got {sorted(data)}")
        data = data["policies"]
    items = data if isinstance(data, list) else [data]
    if not items:
        raise PolicySpecError(f"{path}: no policies")
    try:
        return [PolicySpec.from_dict(item) for item in items]
    except PolicySpecError as e:
        raise PolicySpecError(f"{path}: {e}") from None


def dump_policy_file(specs: Iterable[PolicySpec], path: str | Path) -> Path:
    """Writes ``specs`` under ``policies:`` as YAML or JSON (by the suffix), read back by
    :func:`load_policy_file`."""
    path = Path(path)
    data = {"policies": [s.to_dict() for s in specs]}
    if path.suffix in (".yaml", ".yml"):
        import yaml

        path.write_text(yaml.safe_dump(data, sort_keys=False))
    else:
        path.write_text(json.dumps(data, indent=2) + "\n")
    return path


def _baseline(name: str, label: str, short_label: str) -> PolicySpec:
    return replace(_parse_shorthand(name), label=label, short_label=short_label)


#: The named baselines, each with its readable names: the paper's robot's NMPCs, the default law
#: and zero thrust, and the pair robot's NMPCs with their stance guard and the residual policies'
#: reference (the main job's and scripts/reproduce.sh's).
BASELINES: dict[str, PolicySpec] = {s.name: s for s in (
    _baseline("nmpc-full", "NMPC, window only (the paper's baseline)", "NMPC (window)"),
    _baseline("nmpc-full-impact", "NMPC planning across the impact", "NMPC (across impact)"),
    _baseline("nmpc", "NMPC, thrust only, window only", "NMPC, thrust (window)"),
    _baseline("nmpc-impact", "NMPC, thrust only, across the impact", "NMPC, thrust (across impact)"),
    _baseline("default", "default thrust law", "default law"),
    _baseline("zero", "zero thrust", "zero thrust"),
    _baseline(f"nmpc-full:{PAIR_ROBOT}", "full NMPC with its stance guard", "full NMPC + guard (pair)"),
    _baseline(f"nmpc:{PAIR_ROBOT}", "thrust-only NMPC with its stance guard", "NMPC, thrust + guard (pair)"),
    _baseline(f"default:{PAIR_ROBOT},single_support=guard", "the policy's reference alone (default law + stance guard)",
              "reference alone (pair)"),
)}

#: The baselines without options: the paper's robot's (the sweep's ``--baselines``).
PLAIN_BASELINES = tuple(n for n in BASELINES if ":" not in n)
#: The window-only (the paper's) NMPC of each channel set.
PAPER_NMPC = {"full": BASELINES["nmpc-full"], "thrust": BASELINES["nmpc"]}
#: The pair robot's full NMPC with its stance guard.
PAIR_NMPC = BASELINES[f"nmpc-full:{PAIR_ROBOT}"]
#: The pair robot's residual policies' reference alone: the default law with the stance guard.
PAIR_REFERENCE = BASELINES[f"default:{PAIR_ROBOT},single_support=guard"]
