"""System descriptions: which FMUs, at what rates, wired how. Pure data, checked on load.

A system is a TOML file (format in docs/system-files.md). Loading checks the file's
own consistency; `Execution` (engine/execution.py) then checks it against the
FMUs' model descriptions. Every problem raises BadInput naming the file and the key.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

from forklift_cosim.orchestration.engine.errors import BadInput


NS_PER_S = 1_000_000_000
# Longest time a run may name (stop time, period, event time): 10^9 s, 31.7 years, far inside the
# int64 nanosecond clock (9.2e9 s) and the doubles that carry t and h to the FMUs.
MAX_SECONDS = 1e9
# Instance names become file names (trace export, SSP resources) and MCAP topics: identifier-like.
NAME_PATTERN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,63}$")
SYSTEM_NAME_PATTERN = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,99}$")
RECORDING_KEYS = {"record_period", "scene_rate_hz"}

ALGORITHMS = ("gauss-seidel", "jacobi")
EVENT_ACTIONS = ("override", "bias", "reset", "ramp")




def suggest(name: str, candidates: Iterable[str]) -> str:
    """' (did you mean ...?)' for the closest candidates, or ''."""
    close = difflib.get_close_matches(name, list(candidates), n=3, cutoff=0.5)
    return f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""


@dataclass(frozen=True)
class ComponentSpec:
    name: str
    fmu: str  # a built-in model name (e.g. "PID") or a path to an .fmu file
    period_ns: int
    parameters: dict[str, Any] = field(default_factory=dict)
    inputs: dict[str, Any] = field(default_factory=dict)  # start values of inputs
    delay: bool = False  # one-sample computational delay
    role: str | None = None  # the application's name for what the component is; ComponentRoles gives it meaning
    record_every: int | None = None  # record every n-th step (None: recorder default)


@dataclass(frozen=True)
class ComponentRoles:
    """What an application's roles mean to the engine, which names none itself: the application
    declares it and gives it to the systems it prepares as SystemSpec.roles (the forklift's:
    forklift/roles.py ENGINE_ROLES, given by resolve_roles). A system without it has no roles that
    mean anything here: its cascade order comes from the connections alone, and it has no body frame.
    """

    # Components of these roles step after all others in a Gauss-Seidel tick: the physical models,
    # whose outputs at t every controller samples before they step [t, t+h] on the new commands.
    steps_last: frozenset[str] = frozenset()
    # The role of the component whose outputs x, y, yaw [m, m, rad] pose the body frame in the trace's
    # 3D view (RunInfo.pose_component); None: no body frame.
    pose: str | None = None


@dataclass(frozen=True)
class Connection:
    source: str
    source_var: str
    target: str
    target_var: str
    key: str  # where it was written, for messages

    def __str__(self) -> str:
        return f"{self.source}.{self.source_var} -> {self.target}.{self.target_var}"


@dataclass(frozen=True)
class EventSpec:
    time_ns: int
    action: str  # override, bias, reset, ramp
    instance: str
    variable: str
    value: float | int | bool | str | None = None  # as the file gives it; coerced to the target's type
    duration_ns: int = 0  # ramp duration
    key: str = ""

    @property
    def target(self) -> str:
        return f"{self.instance}.{self.variable}"


@dataclass(frozen=True)
class SystemSpec:
    name: str
    components: tuple[ComponentSpec, ...]
    connections: tuple[Connection, ...]
    events: tuple[EventSpec, ...] = ()
    stop_time_ns: int = 60 * NS_PER_S
    algorithm: str = "gauss-seidel"
    order: tuple[str, ...] | None = None
    recording: dict[str, Any] = field(default_factory=dict)
    source: str = "<built-in>"  # the file it came from
    base_dir: Path = Path(".")  # FMU paths are relative to this
    text: str = ""  # the file's text, attached to traces
    overridden: frozenset = frozenset()  # (instance, variable) set on the command line, for messages
    set_texts: tuple = ()  # ((instance, variable), text as given to --set): a String variable takes the text
    roles: ComponentRoles = ComponentRoles()  # what the application's roles mean here (not in the file)

    def component(self, name: str) -> ComponentSpec:
        for component in self.components:
            if component.name == name:
                return component
        raise BadInput(f"{self.source}: no component '{name}'{suggest(name, self.names)}")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.components)

    def with_component(self, name: str, **changes: Any) -> "SystemSpec":
        components = tuple(replace(c, **changes) if c.name == name else c for c in self.components)
        return replace(self, components=components)


# --- parsing --------------------------------------------------------------------------------

_CONNECTION = re.compile(r"^\s*([A-Za-z_]\w*)\.([\w.\[\]]+)\s*->\s*([A-Za-z_]\w*)\.([\w.\[\]]+)\s*$")
_COMPONENT_KEYS = {"fmu", "rate_hz", "period", "parameters", "inputs", "delay", "role", "record_every"}
_TOP_KEYS = {"name", "stop_time", "algorithm", "order", "components", "connections", "events", "recording",
             "description"}


def check_name(name: Any, where: str, what: str = "an instance name") -> str:
    """An instance name: a letter or _, then letters, digits or _, at most 64 characters."""
    if not isinstance(name, str) or not NAME_PATTERN.match(name):
        raise BadInput(f"{where}: {name!r} is not valid as {what}: use a letter or '_' followed by letters, "
                       f"digits or '_' (at most 64 characters)")
    return name


def check_system_name(name: Any, where: str) -> str:
    if not isinstance(name, str) or not SYSTEM_NAME_PATTERN.match(name) or ".." in name:
        raise BadInput(f"{where}: {name!r} is not valid as a system name (it names the default trace folder): "
                       f"use letters, digits, '_', '-' and '.', at most 100 characters, no '..'")
    return name


def seconds_to_ns(value: float, where: str) -> int:
    """Seconds to whole nanoseconds; a value that is not a whole number of ns is an error."""
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value) or value < 0:
        raise BadInput(f"{where}: expected a time in seconds >= 0, got {value!r}")
    if value > MAX_SECONDS:
        raise BadInput(f"{where}: {value!r} s is longer than the longest time a run can name, {MAX_SECONDS:g} s")
    ns = round(value * NS_PER_S)
    if abs(ns - value * NS_PER_S) > 1e-3:
        raise BadInput(f"{where}: {value!r} s is not a whole number of nanoseconds")
    return ns


def stop_time_to_ns(value: float, where: str) -> int:
    """A run's stop time in whole nanoseconds: a time in seconds > 0, with one message for 0 and
    below wherever it is given (a system file, --stop-time, a campaign)."""
    if isinstance(value, (int, float)) and not isinstance(value, bool) and value <= 0:
        raise BadInput(f"{where}: must be > 0 s, got {value:g}")
    stop = seconds_to_ns(value, where)
    if stop == 0:  # below half a nanosecond
        raise BadInput(f"{where}: must be > 0 s, got {value!r}")
    return stop


def period_from_rate(rate_hz: float, where: str) -> int:
    if not isinstance(rate_hz, (int, float)) or isinstance(rate_hz, bool) or not rate_hz > 0 \
            or not math.isfinite(rate_hz):
        raise BadInput(f"{where}: rate_hz must be a number > 0, got {rate_hz!r}")
    if NS_PER_S / rate_hz > MAX_SECONDS * NS_PER_S:
        raise BadInput(f"{where}: {rate_hz!r} Hz gives a period longer than {MAX_SECONDS:g} s")
    exact = NS_PER_S / rate_hz
    period = round(exact)
    if period == 0 or abs(period - exact) > 1e-3:
        raise BadInput(f"{where}: {rate_hz} Hz gives a period of {exact:.4f} ns, not a whole number of "
                       f"nanoseconds; choose a rate that divides 1e9, or give 'period' in seconds")
    return period


def _expect(value: Any, types: type | tuple[type, ...], where: str, what: str) -> Any:
    if not isinstance(value, types) or (isinstance(value, bool) and bool not in _as_tuple(types)):
        raise BadInput(f"{where}: expected {what}, got {value!r}")
    return value


def _as_tuple(types: type | tuple[type, ...]) -> tuple[type, ...]:
    return types if isinstance(types, tuple) else (types,)


def _value(value: Any, where: str) -> Any:
    """A start value as a TOML file gives it: a finite number, a boolean or a string (its FMI type is
    checked against the FMU later, in values.coerce)."""
    _expect(value, (int, float, bool, str), where, "a number, boolean or string")
    if isinstance(value, float) and not math.isfinite(value):
        raise BadInput(f"{where}: expected a finite number, got {value!r}")
    return value


def _parse_component(name: str, table: Any, where: str) -> ComponentSpec:
    _expect(table, dict, where, "a table")
    check_name(name, where)
    unknown = set(table) - _COMPONENT_KEYS
    if unknown:
        key = sorted(unknown)[0]
        raise BadInput(f"{where}.{key}: unknown key{suggest(key, _COMPONENT_KEYS)}; "
                       f"allowed: {', '.join(sorted(_COMPONENT_KEYS))}")
    if "fmu" not in table:
        raise BadInput(f"{where}: missing 'fmu' (a built-in model name such as 'PID', or a path to an .fmu)")
    fmu = _expect(table["fmu"], str, f"{where}.fmu", "a string")
    if ("rate_hz" in table) == ("period" in table):
        raise BadInput(f"{where}: give exactly one of 'rate_hz' or 'period' (seconds)")
    if "rate_hz" in table:
        period = period_from_rate(table["rate_hz"], f"{where}.rate_hz")
    else:
        period = seconds_to_ns(table["period"], f"{where}.period")
        if period == 0:
            raise BadInput(f"{where}.period: must be > 0")
    parameters = dict(_expect(table.get("parameters", {}), dict, f"{where}.parameters", "a table"))
    for key, value in parameters.items():
        _value(value, f"{where}.parameters.{key}")
    inputs = dict(_expect(table.get("inputs", {}), dict, f"{where}.inputs", "a table"))
    for key, value in inputs.items():
        _value(value, f"{where}.inputs.{key}")
    record_every = table.get("record_every")
    if record_every is not None and (not isinstance(record_every, int) or isinstance(record_every, bool)
                                     or record_every < 0):
        raise BadInput(f"{where}.record_every: expected a whole number >= 0 (0 = not recorded), got {record_every!r}")
    role = table.get("role")
    if role is not None:
        check_name(role, f"{where}.role", "a role")  # which roles exist is the application's (ComponentRoles)
    return ComponentSpec(
        name=name, fmu=fmu, period_ns=period, parameters=parameters, inputs=inputs,
        delay=_expect(table.get("delay", False), bool, f"{where}.delay", "true or false"),
        role=role, record_every=record_every,
    )


def parse_connection(text: Any, where: str) -> Connection:
    _expect(text, str, where, "a string 'instance.output -> instance.input'")
    match = _CONNECTION.match(text)
    if not match:
        raise BadInput(f"{where}: '{text}' is not of the form 'instance.output -> instance.input'")
    source, source_var, target, target_var = match.groups()
    return Connection(source, source_var, target, target_var, key=where)


def parse_event(table: Any, where: str) -> EventSpec:
    _expect(table, dict, where, "a table")
    allowed = {"time", "action", "target", "value", "duration", "description"}
    unknown = set(table) - allowed
    if unknown:
        key = sorted(unknown)[0]
        raise BadInput(f"{where}.{key}: unknown key{suggest(key, allowed)}")
    for key in ("time", "action", "target"):
        if key not in table:
            raise BadInput(f"{where}: missing '{key}'")
    action = table["action"]
    if action not in EVENT_ACTIONS:
        raise BadInput(f"{where}.action: {action!r} is not one of {', '.join(EVENT_ACTIONS)}"
                       f"{suggest(str(action), EVENT_ACTIONS)}")
    target = _expect(table["target"], str, f"{where}.target", "'instance.variable'")
    if target.count(".") < 1:
        raise BadInput(f"{where}.target: '{target}' is not of the form 'instance.variable'")
    instance, variable = target.split(".", 1)
    value = table.get("value")
    if action in ("override", "bias", "ramp"):
        if value is None:
            raise BadInput(f"{where}: action '{action}' needs a 'value'")
        if action == "override":
            _value(value, f"{where}.value")  # any type: checked against the target's type on resolution
        else:
            _expect(value, (int, float), f"{where}.value", "a number")
            _value(value, f"{where}.value")
    duration = seconds_to_ns(table.get("duration", 0.0), f"{where}.duration")
    if action == "ramp" and duration <= 0:
        raise BadInput(f"{where}: action 'ramp' needs a 'duration' > 0 (seconds)")
    if isinstance(value, int) and not isinstance(value, bool) and action != "override":
        value = float(value)
    return EventSpec(seconds_to_ns(table["time"], f"{where}.time"), action, instance, variable,
                     value, duration, where)


def _parse_recording(table: Any, where: str) -> dict:
    _expect(table, dict, where, "a table")
    unknown = set(table) - RECORDING_KEYS
    if unknown:
        key = sorted(unknown)[0]
        raise BadInput(f"{where}.{key}: unknown key{suggest(key, RECORDING_KEYS)}; allowed: "
                       f"{', '.join(sorted(RECORDING_KEYS))}")
    recording = dict(table)
    if "record_period" in recording:
        value = recording["record_period"]
        if seconds_to_ns(value, f"{where}.record_period") <= 0:
            raise BadInput(f"{where}.record_period: must be > 0 s, got {value!r}")
    if "scene_rate_hz" in recording:
        value = recording["scene_rate_hz"]
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value) \
                or not 0 < value <= 1e6:
            raise BadInput(f"{where}.scene_rate_hz: expected a rate in Hz, 0 < rate <= 1e6, got {value!r}")
    return recording


def parse_system(data: dict, source: str = "<string>", base_dir: Path = Path("."), text: str = "") -> SystemSpec:
    """Build a SystemSpec from parsed TOML, checking everything that needs no FMU."""
    unknown = set(data) - _TOP_KEYS
    if unknown:
        key = sorted(unknown)[0]
        raise BadInput(f"{source}: unknown top-level key '{key}'{suggest(key, _TOP_KEYS)}")
    components_table = data.get("components")
    if not isinstance(components_table, dict) or not components_table:
        raise BadInput(f"{source}: needs a [components.<name>] table for each component")
    components = tuple(_parse_component(name, table, f"{source}: components.{name}")
                       for name, table in components_table.items())
    names = {c.name for c in components}
    connections = tuple(parse_connection(text_, f"{source}: connections[{i}]")
                        for i, text_ in enumerate(_expect(data.get("connections", []), list,
                                                          f"{source}: connections", "a list of strings")))
    writers: dict[tuple[str, str], Connection] = {}
    for connection in connections:
        for instance in (connection.source, connection.target):
            if instance not in names:
                raise BadInput(f"{connection.key} '{connection}': unknown instance '{instance}'"
                               f"{suggest(instance, names)}")
        previous = writers.get((connection.target, connection.target_var))
        if previous is not None:
            raise BadInput(f"{connection.key} '{connection}': input {connection.target}.{connection.target_var} "
                           f"already has a writer ({previous.key} '{previous}'); an input takes one writer")
        writers[(connection.target, connection.target_var)] = connection
    events = tuple(parse_event(table, f"{source}: events[{i}]")
                   for i, table in enumerate(_expect(data.get("events", []), list, f"{source}: events",
                                                     "an array of tables [[events]]")))
    for event in events:
        if event.instance not in names:
            raise BadInput(f"{event.key}.target: unknown instance '{event.instance}'{suggest(event.instance, names)}")
    algorithm = data.get("algorithm", "gauss-seidel")
    if algorithm not in ALGORITHMS:
        raise BadInput(f"{source}: algorithm {algorithm!r} is not one of {', '.join(ALGORITHMS)}")
    order = data.get("order")
    if order is not None:
        _expect(order, list, f"{source}: order", "a list of component names")
        for name in order:
            if name not in names:
                raise BadInput(f"{source}: order: unknown component '{name}'{suggest(str(name), names)}")
        twice = sorted({name for name in order if order.count(name) > 1})
        if twice:
            raise BadInput(f"{source}: order lists {', '.join(repr(n) for n in twice)} more than once; "
                           f"it must list every component once")
        if sorted(order) != sorted(names):
            missing = sorted(names - set(order))
            raise BadInput(f"{source}: order must list every component once; missing {missing}")
        order = tuple(order)
    recording = _parse_recording(data.get("recording", {}), f"{source}: recording")
    stop = stop_time_to_ns(data.get("stop_time", 60.0), f"{source}: stop_time")
    name = check_system_name(_expect(data.get("name", Path(source).stem), str, f"{source}: name", "a string"),
                             f"{source}: name")
    return SystemSpec(
        name=name,
        components=components, connections=connections, events=events, stop_time_ns=stop,
        algorithm=algorithm, order=order, recording=recording, source=source, base_dir=base_dir, text=text,
    )


def load_toml_system(path: str | Path, builtins: Mapping[str, Callable[[], str]] | None = None) -> SystemSpec:
    """Load a system from a TOML file, or the name of one of an application's `builtins` (name -> its
    TOML text). Other formats are an application's to load (SSP: interop/ssp.py's load_ssp)."""
    builtins = builtins or {}
    if str(path) in builtins:
        text = builtins[str(path)]()
        return parse_system(tomllib.loads(text), f"<built-in system '{path}'>", Path("."), text)
    path = Path(path)
    if not path.exists():
        also = f", or one of {', '.join(builtins)}" if builtins else ""
        raise BadInput(f"{path}: no such file (a system is a TOML file{also})")
    try:
        text = path.read_text()
        data = tomllib.loads(text)
    except (OSError, UnicodeDecodeError) as error:
        raise BadInput(f"{path}: cannot read: {error}") from None
    except tomllib.TOMLDecodeError as error:
        raise BadInput(f"{path}: not valid TOML: {error}") from None
    return parse_system(data, str(path), path.parent, text)
