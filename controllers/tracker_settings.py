"""What every path tracker shares: the one declaration of its settings, and the tracker protocol.

Each tracker setting is declared once, as a dataclass field made by ``setting()``: its default and
its metadata (unit, description, range, the FMU variable name when it differs, whether None is
written 0 in the FMU). fmus/tracker.py derives the FMU parameter table and the settings from the
parameter values from that metadata, so PathLQR, PathMPPI, PathPID (and PathMPC, which uses the
same helpers) never write a setting twice. A field declared with plain ``field()`` or a default
is internal: not an FMU parameter (grids, derived constants); ``setting_fields`` lists the others.

A nested settings dataclass (the speed profile, the MPPI critic weights) is declared with
``nested()``; its own setting fields become FMU parameters too, named by its ``fmu_name`` pattern.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Iterable, Iterator, NamedTuple, Protocol, TypeVar, runtime_checkable

from forklift_cosim.plant.params import ParameterError

SettingsT = TypeVar("SettingsT")  # a settings dataclass

SETTING = "tracker_setting"  # key of the metadata of a setting field
NESTED = "tracker_settings_nested"  # key of a nested settings dataclass field


class Setting(NamedTuple):
    """Metadata of one setting: what its FMU variable says about it."""

    unit: str  # "" for strings and flags (the FMU writes no unit), "1" for dimensionless numbers
    description: str
    min: float | None = None
    max: float | None = None
    fmu_name: str | None = None  # the FMU variable's name when it is not the field's (contract names win)
    none_is_zero: bool = False  # the field may be None ("the plant's"), written 0 in the FMU
    choices: tuple[str, ...] = ()  # a string's fixed set of values: the FMU declares an Enumeration


def setting(default: Any, unit: str, description: str, *, min: float | None = None, max: float | None = None,
            fmu_name: str | None = None, none_is_zero: bool = False, choices: tuple[str, ...] = ()) -> Any:
    """A dataclass field that is a tracker setting exposed as an FMU parameter."""
    meta = {SETTING: Setting(unit, description, min, max, fmu_name, none_is_zero, tuple(choices))}
    return dataclasses.field(default=default, metadata=meta)


def nested(factory: Callable[[], Any], fmu_name: str = "{}") -> Any:
    """A field holding a settings dataclass whose settings are exposed as well, each as fmu_name.format(name)."""
    return dataclasses.field(default_factory=factory, metadata={NESTED: fmu_name})


class SettingField(NamedTuple):
    """One FMU-exposed setting, flattened: where it lives in the settings and what its FMU variable is."""

    path: tuple[str, ...]  # field names from the top-level settings down to this field
    name: str  # the FMU variable name
    default: Any  # the FMU start value (None written as 0.0)
    meta: Setting


def setting_fields(cls: type[Any], defaults: Any = None, pattern: str = "{}",
                   prefix: tuple[str, ...] = ()) -> Iterator[SettingField]:
    """Every exposed setting of a settings dataclass (nested ones included), in declaration order."""
    defaults = defaults if defaults is not None else cls()
    for f in dataclasses.fields(cls):
        value = getattr(defaults, f.name)
        if NESTED in f.metadata:
            yield from setting_fields(type(value), value, pattern.format(f.metadata[NESTED]), (*prefix, f.name))
        elif SETTING in f.metadata:
            meta: Setting = f.metadata[SETTING]
            start = 0.0 if (value is None and meta.none_is_zero) else value
            yield SettingField((*prefix, f.name), pattern.format(meta.fmu_name or f.name), start, meta)


def check_finite(settings: Any, names: Iterable[str], *, positive: bool, what: str | None = None) -> None:
    """Each named field of `settings` a finite number, > 0 (positive) or >= 0; else a ParameterError
    naming the first that is not (`what` says what it must be, default "a finite value > 0" or ">= 0")."""
    for name in names:
        value = getattr(settings, name)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and (value > 0.0 if positive else value >= 0.0)):
            raise ParameterError(name, value, what or ("a finite value > 0" if positive else "a finite value >= 0"))


def check_positive_or_none(settings: Any, names: Iterable[str]) -> None:
    """Each named field None (the plant's value) or a finite number > 0."""
    for name in names:
        value = getattr(settings, name)
        if value is not None and not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ParameterError(name, value, "None (the plant's) or a finite value > 0")


def internal_fields(cls: type[Any]) -> list[str]:
    """Fields of a settings dataclass that are not FMU parameters (neither setting() nor nested())."""
    return [f.name for f in dataclasses.fields(cls) if SETTING not in f.metadata and NESTED not in f.metadata]


def settings_from_values(cls: type[SettingsT], values: dict[str, Any], defaults: SettingsT | None = None) -> SettingsT:
    """The settings dataclass from FMU parameter values by FMU name (missing names keep the defaults).

    The inverse of setting_fields: 0 becomes None where the setting says so, flags become bool."""
    defaults = defaults if defaults is not None else cls()
    return _rebuild(defaults, "{}", values)


def _rebuild(obj: Any, pattern: str, values: dict[str, Any]) -> Any:
    changes = {}
    for f in dataclasses.fields(obj):
        current = getattr(obj, f.name)
        if NESTED in f.metadata:
            changes[f.name] = _rebuild(current, pattern.format(f.metadata[NESTED]), values)
        elif SETTING in f.metadata:
            meta: Setting = f.metadata[SETTING]
            name = pattern.format(meta.fmu_name or f.name)
            if name not in values:
                continue
            value = values[name]
            if meta.none_is_zero and value == 0:
                value = None
            elif isinstance(current, bool):
                value = bool(value)
            changes[f.name] = value
    return dataclasses.replace(obj, **changes)


@runtime_checkable
class PathTracker(Protocol):
    """What a path tracker offers its FMU (fmus/tracker.py) and the tests.

    step() takes the tracker inputs of the FMU contract (fmus/tracker.py TRACKER_INPUTS): the
    front-axle pose [m, rad], signed speed [m/s], measured steer angle [rad], payload [kg], the
    time since the last step dt [s] and the fork height [m] (the tip-over limit of the speed
    profile, controllers/path.py). It returns a NamedTuple with at least steer_ref [rad],
    speed_ref [m/s], lateral_error [m], heading_error [rad], progress [1], done (bool) and
    curvature [1/m]. get_state()/set_state() carry the mutable state as picklable plain values.
    """

    settings: Any
    path: Any

    def reset(self) -> None: ...

    def step(self, x: float, y: float, yaw: float, v: float, steer_angle: float, payload_mass: float,
             dt: float, fork_height: float = 0.0) -> Any: ...

    def get_state(self) -> Any: ...

    def set_state(self, state: Any) -> None: ...
