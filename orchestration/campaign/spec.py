"""Scripted test campaigns: a TOML file expands into resolved runs, an executor runs them in
isolated processes (locally or on a Dask cluster), criteria judge each run, and the reports
are made from the results alone (campaign/report.py).

The file format is documented with examples in campaigns/README.md. In short:

    [campaign]   name, system, out, repeats, seed, timeout, criteria = ["metric OP literal", ...]
    [defaults]   settings of every run (stop_time, tracker, path, payload, slope|grade, x0, y0,
                 yaw0, speed, rates = {component = Hz}, set = {"inst.var" = value}, [[events]])
    [[scenarios]] name, the same settings, criteria (added), repeats, seed, and sweeps:
                 grid (cartesian product), zip (parallel lists), list (explicit cases)

Every run is one process of its own (`python -c ...worker_main()`), so a crash in native FMU
code only loses that run. A run's directory runs/<id>/ holds trace.mcap, worker.log and
metrics.json; metrics.json is written atomically and records the run's hash, which is what
`--resume` compares. A campaign's runs reach the FMUs only through FMI (forklift/app.run_system).
"""

from __future__ import annotations

import atexit
import dataclasses
import hashlib
import itertools
import json
import math
import os
import pickle
import re
import signal
import subprocess
import sys
import threading
import time
import tomllib
from dataclasses import dataclass
from importlib import metadata as package_metadata
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

from forklift_cosim.orchestration.cli.exit_codes import ExitCode
from forklift_cosim.orchestration.engine.execution import coerce, locate_fmu
from forklift_cosim.orchestration.engine.values import INT32_MAX
from forklift_cosim.orchestration.forklift.roles import PLANT, TRACKER, TRACKER_MODELS, resolve_roles, tracker_names_text
from forklift_cosim.orchestration.engine.system import (BUILTIN_SYSTEMS, NS_PER_S, BadInput, ComponentSpec, EventSpec,
                                                 SystemSpec, parse_event, load_system, period_from_rate,
                                                 seconds_to_ns, suggest)

COMPLETED_STATUSES = ("ok", "failed", "crashed")  # recorded in metrics.json; "interrupted" is not
# (--resume runs crashed and timed-out runs again, see run_campaign)
RATES_PREFIX = "rates."
MAX_ID_LENGTH = 100

# Metric names a criterion may use (orchestration/forklift/metrics.py); saturation_time_<component> too.
KNOWN_METRICS = (
    "status", "rms_lateral_error", "max_lateral_error", "settling_time", "rms_heading_error",
    "max_heading_error", "steer_effort_rms", "steer_ref_jitter", "steer_rate_rms", "min_tip_margin",
    "max_load_transfer_ratio", "drive_energy", "fork_tip_lateral_error", "fork_tip_vertical_error",
    "fork_tip_insertion", "fork_tip_in_pocket", "final_progress", "path_done",
)
PER_COMPONENT_METRIC_PREFIX = "saturation_time_"


# --- values and their origins ---------------------------------------------------------------------

@dataclass(frozen=True)
class Value:
    """A setting's value and where it was written (file: key), for messages."""

    value: Any
    where: str


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _number(where: str, value, *, positive=False, non_negative=False):
    if not _is_number(value) or not math.isfinite(value):
        raise BadInput(f"{where}: expected a number, got {value!r}")
    if positive and not value > 0:
        raise BadInput(f"{where}: must be > 0, got {value!r}")
    if non_negative and value < 0:
        raise BadInput(f"{where}: must be >= 0, got {value!r}")
    return value


def _string(where: str, value):
    if not isinstance(value, str) or not value:
        raise BadInput(f"{where}: expected a non-empty string, got {value!r}")
    return value


def _tracker(where: str, value):
    if value not in TRACKER_MODELS:
        raise BadInput(f"{where}: {value!r} is not one of {', '.join(TRACKER_MODELS)}"
                       f"{suggest(str(value), TRACKER_MODELS)}")
    return value


def _scalar(where: str, value):
    if isinstance(value, bool) or isinstance(value, str) or (_is_number(value) and not
                                                              (isinstance(value, float) and math.isnan(value))):
        return value
    raise BadInput(f"{where}: expected a number, boolean or string, got {value!r}")


# Named settings: key -> (checker, what it sets). Each goes to one variable of the system.
SCALAR_SETTINGS: dict[str, tuple[Callable, str]] = {
    "stop_time": (lambda w, v: _number(w, v, positive=True), "simulated time [s]"),
    "tracker": (_tracker, "path tracker: lqr or mppi"),
    "path": (_string, "tracker.path: a built-in path name or a waypoint file"),
    "payload": (lambda w, v: _number(w, v, non_negative=True), "plant.payload_mass input [kg]"),
    "slope": (_number, "plant.slope input [rad], positive uphill"),
    "grade": (_number, "road grade [%]: plant.slope = atan(grade / 100)"),
    "x0": (_number, "plant.x0 [m]"),
    "y0": (_number, "plant.y0 [m], initial lateral offset"),
    "yaw0": (_number, "plant.yaw0 [rad], initial heading offset"),
    "speed": (lambda w, v: _number(w, v, positive=True), "tracker.cruise_speed [m/s]"),
}
# The component (by role) and variable each named setting sets; grade [%] becomes a slope [rad].
NAMED_TARGETS = {
    "path": ("tracker", "path"), "speed": ("tracker", "cruise_speed"), "payload": ("plant", "payload_mass"),
    "slope": ("plant", "slope"), "grade": ("plant", "slope"), "x0": ("plant", "x0"), "y0": ("plant", "y0"),
    "yaw0": ("plant", "yaw0"),
}
TABLE_SETTINGS = ("rates", "set", "events")
SETTING_KEYS = tuple(SCALAR_SETTINGS) + TABLE_SETTINGS
MAX_RUNS = 100_000  # the most runs one campaign may expand to (README, campaigns/README.md)
CAMPAIGN_KEYS = ("name", "description", "system", "out", "repeats", "seed", "timeout", "criteria")
SCENARIO_KEYS = ("name", "description", "grid", "zip", "list", "criteria", "repeats", "seed")
TOP_KEYS = ("campaign", "defaults", "scenarios")


def _unknown_key(where: str, key: str, allowed: Iterable[str]) -> BadInput:
    allowed = list(allowed)
    return BadInput(f"{where}.{key}: unknown key{suggest(key, allowed)}; allowed: {', '.join(allowed)}")


def _flatten(table: dict, prefix: str = "") -> dict[str, Any]:
    """{"plant": {"mass_empty": 1}} -> {"plant.mass_empty": 1}: TOML's dotted keys, undone."""
    flat = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(_flatten(value, name + "."))
        else:
            flat[name] = value
    return flat


def _check_flat_setting(key: str, value, where: str):
    """One flat setting: a named scalar, 'rates.<component>' or '<instance>.<variable>'."""
    if key in SCALAR_SETTINGS:
        return SCALAR_SETTINGS[key][0](where, value)
    if key.startswith(RATES_PREFIX):
        if not key[len(RATES_PREFIX):] or "." in key[len(RATES_PREFIX):]:
            raise BadInput(f"{where}: expected 'rates.<component>'")
        return _number(where, value, positive=True)
    if "." in key:
        instance, variable = key.split(".", 1)
        if not instance or not variable:
            raise BadInput(f"{where}: expected 'instance.variable'")
        return _scalar(where, value)
    raise BadInput(f"{where}: unknown setting '{key}'{suggest(key, SETTING_KEYS)}; settings are "
                   f"{', '.join(SCALAR_SETTINGS)}, rates.<component> or <instance>.<variable>")


def _parse_settings(table: dict, where: str, extra_keys: Sequence[str]
                    ) -> tuple[dict[str, Value], tuple[EventSpec, ...]]:
    """The settings of a [defaults] table, a scenario or a list case, as flat keys."""
    settings: dict[str, Value] = {}
    events: tuple[EventSpec, ...] = ()
    for key, value in table.items():
        key_where = f"{where}.{key}"
        if key in extra_keys:
            continue
        if key in SCALAR_SETTINGS:
            settings[key] = Value(_check_flat_setting(key, value, key_where), key_where)
        elif key == "rates":
            if not isinstance(value, dict):
                raise BadInput(f"{key_where}: expected a table {{component = rate_hz, ...}}, got {value!r}")
            for component, rate in _flatten(value).items():
                if "." in component:
                    raise BadInput(f"{key_where}.{component}: expected a component name")
                settings[RATES_PREFIX + component] = Value(
                    _number(f"{key_where}.{component}", rate, positive=True), f"{key_where}.{component}")
        elif key == "set":
            if not isinstance(value, dict):
                raise BadInput(f'{key_where}: expected a table {{"instance.variable" = value, ...}}, got {value!r}')
            for target, item in _flatten(value).items():
                if "." not in target:
                    raise BadInput(f"{key_where}.{target}: expected 'instance.variable'")
                settings[target] = Value(_scalar(f"{key_where}.{target}", item), f"{key_where}.{target}")
        elif key == "events":
            if not isinstance(value, list):
                raise BadInput(f"{key_where}: expected an array of tables [[...events]], got {value!r}")
            events = tuple(parse_event(item, f"{key_where}[{i}]") for i, item in enumerate(value))
        else:
            raise _unknown_key(where, key, list(SETTING_KEYS) + list(extra_keys))
    if "slope" in settings and "grade" in settings:
        raise BadInput(f"{where}: give 'slope' [rad] or 'grade' [%], not both")
    return settings, events


ALTERNATIVES = {"slope": "grade", "grade": "slope"}  # two ways to give one input: the later one wins


def merge(settings: dict[str, Value], more: dict[str, Value]) -> dict[str, Value]:
    """Settings overridden by more settings (defaults < scenario < sweep point)."""
    merged = dict(settings)
    for key, value in more.items():
        merged.pop(ALTERNATIVES.get(key, ""), None)
        merged[key] = value
    return merged


# --- criteria -----------------------------------------------------------------------------------

_CRITERION = re.compile(r"^\s*([A-Za-z_]\w*)\s*(<=|>=|==|!=|<|>)\s*(\S.*?)\s*$")
_NUMBER = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$|^[+-]?inf$")
OPERATORS = ("<", "<=", ">", ">=", "==", "!=")


@dataclass(frozen=True)
class Verdict:
    passed: bool
    reason: str  # why it failed, or the value that passed


@dataclass(frozen=True)
class Criterion:
    """`metric OP literal`: OP in < <= > >= == !=; literal a number, true/false or a quoted string."""

    text: str
    metric: str
    op: str
    literal: float | bool | str
    where: str = ""

    @classmethod
    def parse(cls, text: Any, where: str, warn: Callable[[str], None] | None = None) -> "Criterion":
        if not isinstance(text, str):
            raise BadInput(f"{where}: a criterion is a string 'metric OP value', got {text!r}")
        match = _CRITERION.match(text)
        if not match:
            operator = re.search(r"[<>=!]+|\b(is|in|and|or|not)\b", text)
            hint = (f"; '{operator.group(0)}' is not an operator" if operator and operator.group(0) not in OPERATORS
                    else "")
            raise BadInput(f"{where}: '{text}' is not 'metric OP value' with OP one of {' '.join(OPERATORS)}{hint}")
        metric, op, raw = match.groups()
        literal = cls._literal(raw, f"{where} '{text}'")
        if not _is_number(literal) and op not in ("==", "!="):
            raise BadInput(f"{where} '{text}': '{op}' compares numbers; {literal!r} is not a number (use == or !=)")
        if warn is not None and metric not in KNOWN_METRICS and not metric.startswith(PER_COMPONENT_METRIC_PREFIX):
            warn(f"{where} '{text}': '{metric}' is not a known metric{suggest(metric, KNOWN_METRICS)}; "
                 f"a run without it fails this criterion")
        return cls(text.strip(), metric, op, literal, where)

    @staticmethod
    def _literal(raw: str, where: str) -> float | bool | str:
        if raw in ("true", "false"):
            return raw == "true"
        if len(raw) >= 2 and raw[0] == raw[-1] and raw[0] in "\"'":
            return raw[1:-1]
        if _NUMBER.match(raw):
            return float(raw)
        raise BadInput(f"{where}: '{raw}' is not a number, true, false or a quoted string")

    def judge(self, metrics: dict[str, Any]) -> Verdict:
        if self.metric not in metrics:
            status = metrics.get("status", "unknown")
            why = " (the run did not finish)" if status != "ok" else ""
            return Verdict(False, f"{self.text}: metric '{self.metric}' is missing (status {status}){why}")
        value = metrics[self.metric]
        if _is_number(self.literal):
            if not _is_number(value):
                return Verdict(False, f"{self.text}: {self.metric} = {value!r} is not a number")
            value = float(value)
        elif type(value) is not type(self.literal):
            return Verdict(False, f"{self.text}: {self.metric} = {value!r} is not a {type(self.literal).__name__}")
        passed = {"<": lambda a, b: a < b, "<=": lambda a, b: a <= b, ">": lambda a, b: a > b,
                  ">=": lambda a, b: a >= b, "==": lambda a, b: a == b, "!=": lambda a, b: a != b}[self.op](
            value, self.literal)
        shown = f"{value:.6g}" if isinstance(value, float) else repr(value)
        return Verdict(passed, f"{self.metric} = {shown}" if passed else f"{self.text}: {self.metric} = {shown}")


# --- the campaign file ----------------------------------------------------------------------------

@dataclass(frozen=True)
class Case:
    """One entry of a scenario's `list` sweep."""

    name: str | None
    settings: dict[str, Value]
    events: tuple[EventSpec, ...]


@dataclass(frozen=True)
class Scenario:
    name: str
    where: str
    settings: dict[str, Value]  # fixed settings (defaults merged in)
    events: tuple[EventSpec, ...]  # the defaults' events, then the scenario's
    grid: tuple[tuple[str, tuple[Value, ...]], ...] = ()
    zipped: tuple[tuple[str, tuple[Value, ...]], ...] = ()
    cases: tuple[Case, ...] = ()
    criteria: tuple[Criterion, ...] = ()
    repeats: int = 1
    seed: int = 0


@dataclass(frozen=True)
class Campaign:
    name: str
    source: str  # the file
    description: str
    system: str  # "forklift" or a path (made absolute)
    out: Path | None
    timeout: float | None  # s of wall time per run
    scenarios: tuple[Scenario, ...]


@dataclass(frozen=True)
class RunPoint:
    """A run before it meets the system: its settings, events and criteria."""

    id: str
    scenario: str
    repeat: int
    seed: int
    settings: dict[str, Value]
    events: tuple[EventSpec, ...]
    criteria: tuple[Criterion, ...]

    @property
    def labels(self) -> dict[str, Any]:
        """Flat key -> value of the run, for --filter, the summary and the report."""
        labels = {"scenario": self.scenario, "seed": self.seed, "repeat": self.repeat}
        labels.update({key: v.value for key, v in self.settings.items()})
        if self.events:
            labels["events"] = "; ".join(f"{e.time_ns / NS_PER_S:g}s {e.action} {e.target}"
                                         + (f"={e.value:g}" if e.value is not None else "") for e in self.events)
        return labels


@dataclass(frozen=True)
class Run:
    """A resolved run: the system it simulates, its hash, its criteria."""

    point: RunPoint
    system: SystemSpec
    hash: str

    @property
    def id(self) -> str:
        return self.point.id


def _int(where: str, value, minimum: int) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
        raise BadInput(f"{where}: expected a whole number >= {minimum}, got {value!r}")
    return value


def _criteria(value, where: str, warn) -> tuple[Criterion, ...]:
    if not isinstance(value, list):
        raise BadInput(f"{where}: expected a list of strings 'metric OP value', got {value!r}")
    return tuple(Criterion.parse(text, f"{where}[{i}]", warn) for i, text in enumerate(value))


def _sweep_values(key: str, values, where: str) -> tuple[Value, ...]:
    if not isinstance(values, list) or not values:
        raise BadInput(f"{where}: a sweep takes a non-empty list of values, got {values!r}")
    checked = tuple(Value(_check_flat_setting(key, v, f"{where}[{i}]"), f"{where}[{i}]") for i, v in enumerate(values))
    seen = [v.value for v in checked]
    for i, value in enumerate(seen):
        if value in seen[:i]:
            raise BadInput(f"{where}: {value!r} is listed twice")
    return checked


def _parse_sweep(table, where: str) -> tuple[tuple[str, tuple[Value, ...]], ...]:
    if not isinstance(table, dict) or not table:
        raise BadInput(f"{where}: expected a table of lists {{setting = [values, ...]}}, got {table!r}")
    flat = {}
    for key, values in table.items():
        if key in ("rates", "set") or (isinstance(values, dict) and key not in SCALAR_SETTINGS):
            # rates.x = [...] and plant.kp = [...] written as TOML dotted keys arrive as tables
            if not isinstance(values, dict):
                raise BadInput(f"{where}.{key}: expected a table of lists, got {values!r}")
            prefix = RATES_PREFIX if key == "rates" else ("" if key == "set" else f"{key}.")
            flat.update({prefix + k: v for k, v in _flatten(values).items()})
        elif key == "events":
            raise BadInput(f"{where}.events: events are not swept in a grid or zip; give each case its events "
                           f"in a 'list' sweep")
        else:
            flat[key] = values
    return tuple((key, _sweep_values(key, values, f"{where}.{key}")) for key, values in flat.items())


def _parse_scenario(table, index: int, where: str, defaults: tuple[dict[str, Value], tuple[EventSpec, ...]],
                    campaign_table: dict, campaign_where: str, warn) -> Scenario:
    if not isinstance(table, dict):
        raise BadInput(f"{where}: expected a table [[scenarios]], got {table!r}")
    own, events = _parse_settings(table, where, SCENARIO_KEYS)
    name = _string(f"{where}.name", table.get("name", f"scenario{index}"))
    if not re.fullmatch(r"[A-Za-z0-9_.+-]+", name):
        raise BadInput(f"{where}.name: {name!r} may only hold letters, digits and _ . + - (it names directories)")
    grid = _parse_sweep(table["grid"], f"{where}.grid") if "grid" in table else ()
    zipped = _parse_sweep(table["zip"], f"{where}.zip") if "zip" in table else ()
    if zipped:
        lengths = {key: len(values) for key, values in zipped}
        if len(set(lengths.values())) > 1:
            shown = ", ".join(f"{key} has {n}" for key, n in lengths.items())
            raise BadInput(f"{where}.zip: the lists of a zip must have equal lengths ({shown})")
    cases = ()
    if "list" in table:
        entries = table["list"]
        if not isinstance(entries, list) or not entries or not all(isinstance(e, dict) for e in entries):
            raise BadInput(f"{where}.list: expected a non-empty array of tables (one per case), got {entries!r}")
        parsed = []
        for i, entry in enumerate(entries):
            case_where = f"{where}.list[{i}]"
            settings, case_events = _parse_settings(entry, case_where, ("name",))
            case_name = entry.get("name")
            if case_name is not None and not re.fullmatch(r"[A-Za-z0-9_.+=-]+",
                                                          _string(f"{case_where}.name", case_name)):
                raise BadInput(f"{case_where}.name: {case_name!r} may only hold letters, digits and _ . + = -")
            parsed.append(Case(case_name, settings, case_events))
        cases = tuple(parsed)
    # A key is fixed by the scenario or swept by one sweep, never both: which would win is a guess.
    owners: dict[str, str] = {key: value.where for key, value in own.items()}
    for sweep_name, sweep in (("grid", grid), ("zip", zipped)):
        for key, _ in sweep:
            if key in owners:
                raise BadInput(f"{where}.{sweep_name}.{key}: also set at {owners[key]}; a setting is fixed or swept, "
                               f"not both")
            owners[key] = f"{where}.{sweep_name}.{key}"
    case_keys = {key for case in cases for key in case.settings}
    for key in sorted(case_keys):
        if key in owners:
            raise BadInput(f"{where}.list: '{key}' is also set at {owners[key]}; a setting is fixed or swept, not both")
    if {"slope", "grade"} <= set(owners) | case_keys:
        raise BadInput(f"{where}: sets both 'slope' [rad] and 'grade' [%]; give one of them")
    default_settings, default_events = defaults
    repeats = _int(f"{where}.repeats", table.get("repeats", campaign_table.get("repeats", 1)), 1)
    if repeats > MAX_RUNS:
        raise BadInput(f"{where}.repeats: {repeats} is more than a campaign may run ({MAX_RUNS})")
    seed = _int(f"{where}.seed", table.get("seed", campaign_table.get("seed", 0)), 0)
    if seed + repeats - 1 > INT32_MAX:  # seeds are FMU Integers: 32 bits, no wrap-around
        raise BadInput(f"{where}.seed: seeds {seed} .. {seed + repeats - 1} do not fit a 32-bit Integer "
                       f"(at most {INT32_MAX})")
    criteria = _criteria(campaign_table.get("criteria", []), f"{campaign_where}.criteria", None) + \
        _criteria(table.get("criteria", []), f"{where}.criteria", warn)
    return Scenario(name, where, merge(default_settings, own), default_events + events, grid, zipped, cases, criteria,
                    repeats, seed)


def parse_campaign(data: dict, source: str = "<string>", base_dir: Path = Path("."),
                   warn: Callable[[str], None] | None = None) -> Campaign:
    """A Campaign from parsed TOML; every problem is a BadInput naming the file and the key."""
    for key in data:
        if key not in TOP_KEYS:
            raise BadInput(f"{source}: unknown top-level key '{key}'{suggest(key, TOP_KEYS)}; "
                           f"allowed: {', '.join(TOP_KEYS)}")
    table = data.get("campaign", {})
    where = f"{source}: campaign"
    if not isinstance(table, dict):
        raise BadInput(f"{where}: expected a table [campaign]")
    for key in table:
        if key not in CAMPAIGN_KEYS:
            raise _unknown_key(where, key, CAMPAIGN_KEYS)
    name = _string(f"{where}.name", table.get("name", Path(source).stem))
    if not re.fullmatch(r"[A-Za-z0-9_.+-]+", name):
        raise BadInput(f"{where}.name: {name!r} may only hold letters, digits and _ . + -")
    system = _string(f"{where}.system", table.get("system", "forklift"))
    if system not in BUILTIN_SYSTEMS:
        system = str((base_dir / system).resolve())
    out = table.get("out")
    out = Path(_string(f"{where}.out", out)) if out is not None else None
    timeout = table.get("timeout")
    if timeout is not None:
        timeout = float(_number(f"{where}.timeout", timeout, positive=True))
    _int(f"{where}.repeats", table.get("repeats", 1), 1)
    _int(f"{where}.seed", table.get("seed", 0), 0)
    _criteria(table.get("criteria", []), f"{where}.criteria", warn)  # warned once, here
    defaults_table = data.get("defaults", {})
    if not isinstance(defaults_table, dict):
        raise BadInput(f"{source}: defaults: expected a table [defaults]")
    defaults = _parse_settings(defaults_table, f"{source}: defaults", ())
    scenarios_table = data.get("scenarios", [{"name": name}])
    if not isinstance(scenarios_table, list) or not scenarios_table:
        raise BadInput(f"{source}: scenarios: expected an array of tables [[scenarios]]")
    scenarios = tuple(_parse_scenario(item, i, f"{source}: scenarios[{i}]", defaults, table, where, warn)
                      for i, item in enumerate(scenarios_table))
    names = [s.name for s in scenarios]
    for i, scenario in enumerate(scenarios):
        if scenario.name in names[:i]:
            raise BadInput(f"{scenario.where}.name: scenario '{scenario.name}' is defined twice")
    return Campaign(name, source, str(table.get("description", "")), system, out, timeout, scenarios)


def campaign_file(path: str | Path) -> Path:
    """A campaign file: a path, or the name of a shipped campaign (e.g. 'smoke', 'studies/all')."""
    from forklift_cosim import campaigns

    if Path(path).is_file():
        return Path(path)
    found = campaigns.shipped(str(path))
    if found is None:
        raise BadInput(f"{path}: no such campaign file (nor a shipped campaign: {', '.join(campaigns.names())})")
    return found


def load_campaign(path: str | Path, warn: Callable[[str], None] | None = None) -> Campaign:
    path = campaign_file(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as error:
        raise BadInput(f"{path}: cannot read: {error}") from None
    except tomllib.TOMLDecodeError as error:
        raise BadInput(f"{path}: not valid TOML: {error}") from None
    return parse_campaign(data, str(path), path.parent, warn)


# --- expansion ------------------------------------------------------------------------------------

def _label(value) -> str:
    text = f"{value:g}" if isinstance(value, float) else str(value)
    return re.sub(r"[^A-Za-z0-9_.+=-]", "_", text)


def _run_id(scenario: str, parts: Sequence[str]) -> str:
    text = "-".join([scenario, *parts])
    if len(text) > MAX_ID_LENGTH:
        digest = hashlib.sha256(text.encode()).hexdigest()[:8]
        text = f"{text[:MAX_ID_LENGTH - 9]}~{digest}"
    return text


def expand(campaign: Campaign) -> list[RunPoint]:
    """Every run of the campaign, in order: scenarios, list cases, zip, grid (last key fastest), repeats."""
    total = sum(max(1, len(s.cases)) * (len(s.zipped[0][1]) if s.zipped else 1)
                * math.prod(len(values) for _, values in s.grid) * s.repeats for s in campaign.scenarios)
    if total > MAX_RUNS:  # checked before anything is built: a typo must not fill the memory
        raise BadInput(f"{campaign.source}: the campaign expands to {total} runs, more than {MAX_RUNS}; "
                       f"split it or narrow its sweeps")
    points = []
    for scenario in campaign.scenarios:
        cases = scenario.cases or (None,)
        zip_rows = (list(zip(*[values for _, values in scenario.zipped])) if scenario.zipped else [()])
        grid_rows = list(itertools.product(*[values for _, values in scenario.grid]))
        zip_keys = [key for key, _ in scenario.zipped]
        grid_keys = [key for key, _ in scenario.grid]
        case_varying = sorted({k for c in scenario.cases for k in c.settings
                               if len({repr(cc.settings.get(k)) for cc in scenario.cases}) > 1})
        for case_index, case in enumerate(cases):
            for zip_row in zip_rows:
                for grid_row in grid_rows:
                    settings = scenario.settings
                    parts = []
                    events = scenario.events
                    if case is not None:
                        settings = merge(settings, case.settings)
                        events = events + case.events
                        parts.append(case.name if case.name else
                                     ("-".join(f"{_label(k)}={_label(case.settings[k].value)}"
                                               for k in case_varying if k in case.settings) or f"case{case_index}"))
                    for key, value in zip(zip_keys + grid_keys, list(zip_row) + list(grid_row)):
                        settings = merge(settings, {key: value})
                        if key not in zip_keys[1:]:  # a zip's lists move together: its first key labels it
                            parts.append(f"{_label(key)}={_label(value.value)}")
                    for repeat in range(scenario.repeats):
                        seed = scenario.seed + repeat
                        run_parts = parts + ([f"seed={seed}"] if scenario.repeats > 1 else [])
                        points.append(RunPoint(_run_id(scenario.name, run_parts), scenario.name, repeat, seed,
                                               settings, events, scenario.criteria))
    seen: dict[str, int] = {}
    unique = []
    for point in points:  # two cases may label alike; ids name directories, so they must differ
        count = seen.get(point.id, 0)
        seen[point.id] = count + 1
        unique.append(point if count == 0 else dataclasses.replace(point, id=f"{point.id}~{count + 1}"))
    return unique


# --- filters --------------------------------------------------------------------------------------

def _filter_value(text: str):
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    try:
        return float(text)
    except ValueError:
        return text.strip("'\"")


def select(points: Sequence[RunPoint], filters: Sequence[str]) -> list[RunPoint]:
    """Runs matching every filter: 'key=value' (a setting, scenario, seed, repeat) or an id substring."""
    selected = list(points)
    known = {k for p in points for k in p.labels}
    for text in filters:
        key, _, raw = (part.strip() for part in text.partition("="))
        if raw and key in known:
            wanted = _filter_value(raw)
            selected = [p for p in selected if _matches(p.labels.get(key), wanted)]
            continue
        if raw and not any(text in p.id for p in points):  # ids hold '=' too, so this may be either
            raise BadInput(f"--filter {text}: no run id contains '{text}', and no run has the key '{key}'"
                           f"{suggest(key, known)}; keys: {', '.join(sorted(known))}")
        selected = [p for p in selected if text in p.id]
    return selected


def _matches(value, wanted) -> bool:
    if isinstance(wanted, bool) or isinstance(value, bool):
        return value is wanted
    if isinstance(wanted, float) and _is_number(value):
        return float(value) == wanted
    return str(value) == str(wanted)


# --- resolution against the system ----------------------------------------------------------------

VariableLookup = Callable[[ComponentSpec, SystemSpec], dict]  # -> {name: VariableInfo}


def fmu_variables(fmu_dir: Path) -> VariableLookup:
    """Variables of a component's FMU, from its modelDescription (read once per FMU)."""
    from forklift_cosim.orchestration.engine.simulators import FmuArchive

    def lookup(component: ComponentSpec, system: SystemSpec) -> dict:
        return FmuArchive.open(locate_fmu(component, system, fmu_dir)).variables

    return lookup


def _components_of(system: SystemSpec, role: str, what: str, where: str) -> list[str]:
    """The components with `role` (resolved once by forklift.roles.resolve_roles)."""
    names = [c.name for c in system.components if c.role == role]
    if not names:
        raise BadInput(f"{where}: {system.source} has no {what} component ({_WHAT_MODELS[role]()})")
    return names


_WHAT_MODELS = {PLANT: lambda: "ForkliftPlant or role = 'plant'", TRACKER: tracker_names_text}


def _plant_name(system: SystemSpec, where: str) -> str:
    return _components_of(system, PLANT, "plant", where)[0]


def resolve(point: RunPoint, base: SystemSpec, variables: VariableLookup) -> SystemSpec:
    """The system of one run: tracker swapped, settings assigned to parameters or input start
    values (by the FMU's causality), rates, seeds and events applied."""
    from forklift_cosim.orchestration.forklift.app import with_tracker

    settings = point.settings
    system = resolve_roles(base)

    def fmu_vars(component: ComponentSpec) -> dict:
        try:
            return variables(component, system)
        except BadInput as error:
            chosen = (f"; {settings['tracker'].where} chose it" if "tracker" in settings
                      and component.role == TRACKER else "")
            raise BadInput(f"run {point.id}: component {component.name} ({component.fmu}): {error}{chosen}") from None

    if "tracker" in settings:
        try:
            system = with_tracker(system, settings["tracker"].value)
        except BadInput as error:
            raise BadInput(f"{settings['tracker'].where}: {error}") from None
    if "stop_time" in settings:
        system = dataclasses.replace(system, stop_time_ns=seconds_to_ns(settings["stop_time"].value,
                                                                         settings["stop_time"].where))
    def components(role: str, where: str) -> list[str]:
        if role == "plant":
            return [_plant_name(system, where)]
        return _components_of(system, TRACKER, "path tracker", where)

    assignments: dict[tuple[str, str], Value] = {}
    for key, setting in settings.items():
        if key in NAMED_TARGETS:
            role, variable = NAMED_TARGETS[key]
            value = Value(math.atan(setting.value / 100.0), setting.where) if key == "grade" else setting
            assignments.update({(name, variable): value for name in components(role, setting.where)})
    for key, setting in settings.items():  # explicit `set` entries win over the named settings
        if "." in key and not key.startswith(RATES_PREFIX):
            instance, variable = key.split(".", 1)
            assignments[(instance, variable)] = setting
    for key, setting in settings.items():
        if key.startswith(RATES_PREFIX):
            name = key[len(RATES_PREFIX):]
            if name not in system.names:
                raise BadInput(f"{setting.where}: {system.source} has no component '{name}'"
                               f"{suggest(name, system.names)}")
            period = period_from_rate(setting.value, setting.where)
            system = system.with_component(name, period_ns=period)
            if system.component(name).role == TRACKER and (name, "sample_time") not in assignments:
                # the tracker's discrete design must use the period it is stepped at
                assignments[(name, "sample_time")] = Value(period / NS_PER_S, setting.where)
    for component in system.components:  # the run's seed goes into every seed parameter
        for variable, info in fmu_vars(component).items():
            if info.causality == "parameter" and (variable == "seed" or variable.endswith("_seed")) \
                    and (component.name, variable) not in assignments:
                assignments[(component.name, variable)] = Value(point.seed, "the run's seed")
    for (instance, variable), setting in assignments.items():
        if instance not in system.names:
            raise BadInput(f"{setting.where}: {system.source} has no component '{instance}'"
                           f"{suggest(instance, system.names)}")
        component = system.component(instance)
        known = fmu_vars(component)
        info = known.get(variable)
        if info is None:
            raise BadInput(f"{setting.where}: {instance} ({component.fmu}) has no variable '{variable}'"
                           f"{suggest(variable, known)}")
        value = coerce(setting.value, info.type, f"{setting.where} ({instance}.{variable})")
        if info.causality == "input":
            system = system.with_component(instance, inputs={**component.inputs, variable: value})
        elif info.causality == "parameter":
            system = system.with_component(instance, parameters={**component.parameters, variable: value})
        else:
            raise BadInput(f"{setting.where}: {instance}.{variable} is an {info.causality}, not a parameter or input")
    for event in point.events:
        if event.instance not in system.names:
            raise BadInput(f"{event.key}.target: {system.source} has no component '{event.instance}'"
                           f"{suggest(event.instance, system.names)}")
    return dataclasses.replace(system, events=system.events + point.events)


# --- hashing --------------------------------------------------------------------------------------

def package_version() -> str:
    try:
        return package_metadata.version("forklift-cosim")
    except package_metadata.PackageNotFoundError:
        return "unknown"


def describe(system: SystemSpec, seed: int, sources: str = "") -> dict:
    """Everything that decides a run's outcome, as plain JSON data.

    `sources` is the digest of the code the FMUs were built from (their directory's
    SOURCE_DIGEST), so an edited law re-runs on --resume even without a version bump."""
    def fmu(component: ComponentSpec) -> str:
        is_path = component.fmu.endswith(".fmu") or "/" in component.fmu
        return str((system.base_dir / component.fmu).resolve()) if is_path else component.fmu

    return {
        "version": package_version(),
        "sources": sources,
        "seed": seed,
        "stop_time_ns": system.stop_time_ns,
        "algorithm": system.algorithm,
        "order": list(system.order) if system.order else None,
        "recording": system.recording,
        "components": [{"name": c.name, "fmu": fmu(c), "period_ns": c.period_ns, "parameters": c.parameters,
                        "inputs": c.inputs, "delay": c.delay, "role": c.role, "record_every": c.record_every}
                       for c in system.components],
        "connections": [str(c) for c in system.connections],
        "events": [{"time_ns": e.time_ns, "action": e.action, "target": e.target, "value": e.value,
                    "duration_ns": e.duration_ns} for e in system.events],
    }


def canonical_json(data) -> str:
    return json.dumps(data, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=True)


def run_hash(description: dict) -> str:
    return hashlib.sha256(canonical_json(description).encode()).hexdigest()


def resolve_all(campaign: Campaign, points: Sequence[RunPoint], variables: VariableLookup,
                base: SystemSpec | None = None, sources: str = "") -> list[Run]:
    base = resolve_roles(base or load_system(campaign.system))
    runs = []
    for point in points:
        system = resolve(point, base, variables)
        runs.append(Run(point, system, run_hash(describe(system, point.seed, sources))))
    return runs


def check_runs(runs: Sequence[Run], fmu_dir: Path, warn: Callable[[str], None]) -> None:
    """Resolve every run against its FMUs (names, causalities, types, events) before any runs."""
    from forklift_cosim.orchestration.engine.execution import Execution

    warned = set()
    for run in runs:
        try:
            execution = Execution(run.system, fmu_dir=fmu_dir)
        except BadInput as error:
            raise BadInput(f"run {run.id}: {error}") from None
        for message in execution.warnings:
            if message not in warned:
                warned.add(message)
                warn(message)


# --- records (metrics.json) -----------------------------------------------------------------------

def write_json_atomic(path: Path, data) -> None:
    """Write JSON so a reader sees the old file or the new one, never half of one."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=False, default=str))
    os.replace(tmp, path)


def read_record(path: Path) -> dict | None:
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) else None


def _record(task: "RunTask", status: str, error: str | None, **fields) -> dict:
    return {"id": task.run_id, "hash": task.hash, "campaign": task.campaign, "scenario": task.scenario,
            "seed": task.seed, "settings": task.labels, "status": status, "error": error,
            "version": package_version(), **fields}


# --- running one run in its own process -----------------------------------------------------------

@dataclass(frozen=True)
class RunTask:
    """What a worker process needs: plain, picklable data."""

    run_id: str
    hash: str
    campaign: str
    scenario: str
    seed: int
    labels: dict
    system: SystemSpec
    run_dir: str
    fmu_dir: str
    timeout: float | None = None


WORKER_COMMAND = "from forklift_cosim.orchestration.campaign.spec import worker_main; worker_main()"
# One BLAS thread per run: runs are parallel across processes, and a fixed thread count keeps
# results bit-identical whichever executor (local or Dask worker, with its own environment) ran them.
WORKER_ENVIRONMENT = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}

_live: dict[int, subprocess.Popen] = {}  # worker processes this process started, by pid
_live_lock = threading.Lock()
_stopping = threading.Event()


def _die_with_parent() -> None:
    """Linux: the worker gets SIGTERM when the process that started it dies (prctl PR_SET_PDEATHSIG)."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)
    except OSError:
        pass


def worker_main() -> None:
    """Entry of a worker process: one run from the pickled RunTask on stdin, its record to metrics.json."""
    import faulthandler

    faulthandler.enable()  # a crash in native code leaves a Python traceback in worker.log
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the campaign's to handle; it stops us by SIGTERM
    parent = int(os.environ.get("FORKLIFT_COSIM_CAMPAIGN_PARENT", "0"))
    _die_with_parent()
    if parent and os.getppid() != parent:
        sys.exit(ExitCode.INTERRUPTED)  # the parent died before we could follow it
    task: RunTask = pickle.load(sys.stdin.buffer)
    from forklift_cosim.orchestration.forklift.app import run_system
    from forklift_cosim.orchestration.engine.simulators import FmuArchive

    run_dir = Path(task.run_dir)
    metadata = {"campaign": task.campaign, "run_id": task.run_id, "run_hash": task.hash,
                "scenario": task.scenario, "seed": str(task.seed), "settings": json.dumps(task.labels, default=str)}
    started = time.perf_counter()
    from forklift_cosim.orchestration.engine import signals

    try:
        with signals.installed((signal.SIGTERM,)):  # the campaign stops us by SIGTERM: finish the trace first
            result = run_system(task.system, trace_path=run_dir / "trace.mcap", fmu_dir=Path(task.fmu_dir),
                                progress=False, build=False, metadata=metadata,
                                warn=lambda message: print(f"warning: {message}", file=sys.stderr))
        metrics = dict(result.metrics)
        metrics.setdefault("status", result.status)
        record = _record(task, result.status, result.error, wall_time=time.perf_counter() - started,
                         sim_time=result.sim_time, metrics=metrics, warnings=result.warnings)
    except BadInput as error:  # a value the FMU rejects at initialization fails this run only
        record = _record(task, "failed", str(error), wall_time=time.perf_counter() - started, sim_time=0.0,
                         metrics={"status": "failed"}, warnings=[])
    finally:
        FmuArchive.clear_cache()
    if record["status"] == "interrupted":
        sys.exit(ExitCode.INTERRUPTED)
    write_json_atomic(run_dir / "metrics.json", record)


def _log_tail(path: Path, lines: int = 15) -> str:
    """The end of a worker's log: from faulthandler's 'Fatal Python error' line if there is one
    (without its long list of extension modules), else the last lines."""
    try:
        text = path.read_text(errors="replace")
    except OSError:
        return ""
    kept = [line for line in text.strip().splitlines() if not line.startswith("Extension modules:")]
    fatal = [i for i, line in enumerate(kept) if line.startswith("Fatal Python error")]
    return "\n".join(kept[fatal[-1]:fatal[-1] + 3 * lines] if fatal else kept[-lines:])


def execute_run(task: RunTask) -> dict | None:
    """Run one task in a fresh worker process; its record, or None when the campaign stopped it.

    A worker that crashes, exits badly or overruns its timeout is recorded as "crashed" or "failed"
    with what its log says; the campaign goes on. Called locally from a thread, or inside a Dask task.
    """
    run_dir = Path(task.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    metrics_path = run_dir / "metrics.json"
    metrics_path.unlink(missing_ok=True)
    log_path = run_dir / "worker.log"
    environment = {**os.environ, **WORKER_ENVIRONMENT, "FORKLIFT_COSIM_CAMPAIGN_PARENT": str(os.getpid())}
    started = time.perf_counter()
    with open(log_path, "wb") as log:
        process = subprocess.Popen([sys.executable, "-c", WORKER_COMMAND], stdin=subprocess.PIPE, stdout=log,
                                   stderr=subprocess.STDOUT, env=environment, start_new_session=True)
        with _live_lock:
            _live[process.pid] = process
        try:
            try:
                process.stdin.write(pickle.dumps(task))
                process.stdin.close()
            except BrokenPipeError:
                pass
            try:
                code = process.wait(timeout=task.timeout)
                timed_out = False
            except subprocess.TimeoutExpired:
                process.kill()
                code = process.wait()
                timed_out = True
        finally:
            with _live_lock:
                _live.pop(process.pid, None)
    wall = time.perf_counter() - started
    if log_path.stat().st_size == 0:
        log_path.unlink()
    if _stopping.is_set() and code != 0:
        return None
    if timed_out:
        record = _record(task, "failed", f"timed out after {task.timeout:g} s of wall time (killed)",
                         wall_time=wall, sim_time=0.0, metrics={"status": "failed"}, warnings=[])
    elif code == 0 and (record := read_record(metrics_path)) is not None:
        return record
    elif code == ExitCode.INTERRUPTED:
        return None
    else:
        how = (f"killed by {signal.Signals(-code).name}" if code < 0 and -code in signal.valid_signals()
               else f"exited with code {code}")
        tail = _log_tail(log_path)
        error = f"worker process {how}" + (f" (worker.log ends:\n{tail})" if tail else "")
        record = _record(task, "crashed", error, wall_time=wall, sim_time=0.0, metrics={"status": "crashed"},
                         warnings=[])
    write_json_atomic(metrics_path, record)
    return record


def stop_workers() -> None:
    """Terminate the worker processes this process started (by their pids)."""
    _stopping.set()
    with _live_lock:
        processes = list(_live.values())
    for process in processes:
        try:
            process.terminate()
        except ProcessLookupError:
            pass


# --- executors ------------------------------------------------------------------------------------

def run_local(tasks: Sequence[RunTask], workers: int, on_done: Callable[[RunTask, dict], None]) -> None:
    """Run the tasks over `workers` concurrent worker processes."""
    from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait

    _stopping.clear()
    pool = ThreadPoolExecutor(max_workers=max(1, workers), thread_name_prefix="campaign")
    futures: dict = {}
    try:
        futures.update({pool.submit(execute_run, task): task for task in tasks})
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            for future in done:
                record = future.result()
                if record is not None:
                    on_done(futures[future], record)
    except BaseException:
        stop_workers()
        for future in futures:
            future.cancel()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def run_dask(tasks: Sequence[RunTask], address: str, workers: int,
             on_done: Callable[[RunTask, dict], None]) -> None:
    """Run the tasks on a Dask cluster: `local` starts a LocalCluster, else the scheduler's address.

    Each task still runs its run in a worker process of its own, so a crash costs one run and not
    the Dask worker. A remote cluster must see the same paths (the output and FMU directories)."""
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise BadInput("--dask needs dask[distributed]: pip install 'forklift-cosim[dask]'") from None
    import logging

    cluster = None
    try:
        if address == "local":
            cluster = LocalCluster(n_workers=max(1, workers), threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.ERROR)
            client = Client(cluster)
        else:
            try:
                client = Client(address, timeout=10)
            except (OSError, TimeoutError, ValueError) as error:
                raise BadInput(f"--dask {address}: cannot reach the scheduler: {error}") from None
        with client:
            futures = [client.submit(execute_run, task, key=f"run-{task.run_id}-{task.hash[:12]}", pure=False)
                       for task in tasks]
            by_key = {future.key: task for future, task in zip(futures, tasks)}
            try:
                for future in as_completed(futures):
                    task = by_key[future.key]
                    try:
                        record = future.result()
                    except Exception as error:  # the Dask worker itself died or the task could not run
                        record = _record(task, "crashed", f"Dask task failed: {type(error).__name__}: {error}",
                                         wall_time=0.0, sim_time=0.0, metrics={"status": "crashed"}, warnings=[])
                        Path(task.run_dir).mkdir(parents=True, exist_ok=True)
                        write_json_atomic(Path(task.run_dir) / "metrics.json", record)
                    if record is not None:
                        on_done(task, record)
            except BaseException:
                client.cancel(futures)
                raise
    finally:
        if cluster is not None:
            cluster.close()


# --- progress -------------------------------------------------------------------------------------

class CampaignProgress:
    """done/total, failures and the ETA on stderr: one line per run, or a live line on a terminal."""

    def __init__(self, total: int, stream=None, width: int = 28):
        self.total = total
        self.done = 0
        self.failed = 0
        self.stream = stream or sys.stderr
        self.width = width
        self.started = time.perf_counter()

    def update(self, run_id: str, record: dict, passed: bool) -> None:
        self.done += 1
        self.failed += 0 if passed else 1
        elapsed = time.perf_counter() - self.started
        eta = elapsed / self.done * (self.total - self.done)
        filled = int(self.width * self.done / max(1, self.total))
        verdict = "pass" if passed else ("FAIL" if record["status"] == "ok" else record["status"].upper())
        line = (f"[{'#' * filled}{'.' * (self.width - filled)}] {self.done}/{self.total}  "
                f"{self.failed} failed  elapsed {elapsed:5.1f} s  ETA {eta:5.1f} s")
        if self.stream.isatty():
            self.stream.write(f"\r\x1b[K{verdict:5s} {run_id}\n{line}")
        else:
            self.stream.write(f"{line}  {verdict} {run_id}\n")
        self.stream.flush()

    def close(self) -> None:
        if self.stream.isatty() and self.done:
            self.stream.write("\n")
            self.stream.flush()


# --- the command ----------------------------------------------------------------------------------

def judge(run: Run, record: dict | None) -> tuple[bool, list[Verdict]]:
    """(passed, verdicts of the criteria): a run passes when it finished ok and met every criterion."""
    if record is None:
        return False, []
    verdicts = [criterion.judge(record.get("metrics", {})) for criterion in run.point.criteria]
    return record.get("status") == "ok" and all(v.passed for v in verdicts), verdicts


def _warn(message: str) -> None:
    print(f"warning: {message}", file=sys.stderr)


def prepare(path: str | Path, *, fmu_dir: Path, filters: Sequence[str] = (), warn=_warn,
            build: bool = True) -> tuple[Campaign, list[Run]]:
    """Load, expand, select and resolve a campaign's runs, checked against the FMUs."""
    from forklift_cosim.orchestration.forklift.app import ensure_builtin_fmus

    campaign = load_campaign(path, warn)
    points = select(expand(campaign), filters)
    if not points:
        raise BadInput(f"{path}: --filter {' '.join(filters)} selects no run")
    base = resolve_roles(load_system(campaign.system))
    if build:
        trackers = {p.settings["tracker"].value if "tracker" in p.settings else None: p for p in points}
        for point in trackers.values():
            ensure_builtin_fmus(with_tracker_of(base, point), fmu_dir, log=lambda text: print(text, file=sys.stderr))
    digest = Path(fmu_dir) / "SOURCE_DIGEST"
    sources = digest.read_text().strip() if digest.exists() else ""
    runs = resolve_all(campaign, points, fmu_variables(fmu_dir), base, sources)
    check_runs(runs, fmu_dir, warn)
    return campaign, runs


def with_tracker_of(base: SystemSpec, point: RunPoint) -> SystemSpec:
    from forklift_cosim.orchestration.forklift.app import with_tracker

    tracker = point.settings.get("tracker")
    try:
        return with_tracker(base, tracker.value if tracker else None)
    except BadInput as error:
        raise BadInput(f"{tracker.where}: {error}") from None


def cpu_count() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def default_out(campaign: Campaign) -> Path:
    return campaign.out if campaign.out is not None else Path("runs") / "campaigns" / campaign.name


def run_campaign(path: str | Path, *, out: Path | None = None, workers: int | None = None, dask: str | None = None,
                 filters: Sequence[str] = (), resume: bool = False, fmu_dir: Path | None = None,
                 warn=_warn, progress_stream=None, report: bool = True) -> int:
    """Run a campaign and write its reports; the exit code (0 all passed, 1 a run or criterion failed)."""
    from forklift_cosim.orchestration.campaign import report as campaign_report
    from forklift_cosim.orchestration.campaign import studies
    from forklift_cosim.orchestration.engine.execution import fmu_dir_default
    from forklift_cosim.orchestration.engine.simulators import FmuArchive

    fmu_dir = Path(fmu_dir if fmu_dir is not None else fmu_dir_default()).resolve()
    path = campaign_file(path)
    try:
        campaign, runs = prepare(path, fmu_dir=fmu_dir, filters=filters, warn=warn)
    finally:
        FmuArchive.clear_cache()
    from forklift_cosim.orchestration.engine.files import OutputLock, output_dir

    out_dir = output_dir(Path(out if out is not None else default_out(campaign)), "--out").resolve()
    lock = OutputLock(out_dir, "--out").acquire()  # a second campaign into this folder: "in use by process N"
    atexit.register(lock.release)
    runs_dir = out_dir / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    for stale in ("summary.csv", "summary.json", "junit.xml", "report.html"):  # rewritten at the end; a
        (out_dir / stale).unlink(missing_ok=True)  # killed campaign must not leave an old one looking current
    records: dict[str, dict] = {}
    if resume:
        for run in runs:
            record = read_record(runs_dir / run.id / "metrics.json")
            # --resume keeps a run that ended (ok with its trace still there, or failed in the simulation);
            # crashed and timed-out runs, and ok runs whose trace was deleted, run again
            timed_out = "timed out" in str(record.get("error") or "") if record else False
            trace_kept = record is not None and (record.get("status") != "ok"
                                                 or (runs_dir / run.id / "trace.mcap").exists())
            if record and record.get("hash") == run.hash and record.get("status") in ("ok", "failed") \
                    and not timed_out and trace_kept:
                records[run.id] = record
    todo = [run for run in runs if run.id not in records]
    workers = workers or cpu_count()
    print(f"campaign {campaign.name}: {len(runs)} runs, {len(records)} already done, {len(todo)} to run "
          f"on {'Dask ' + dask if dask else f'{workers} local worker(s)'}; output in {out_dir}", file=sys.stderr)
    by_id = {run.id: run for run in runs}
    progress = CampaignProgress(len(todo), progress_stream)

    def on_done(task: RunTask, record: dict) -> None:
        records[task.run_id] = record
        progress.update(task.run_id, record, judge(by_id[task.run_id], record)[0])

    tasks = make_tasks(campaign, todo, runs_dir, fmu_dir)
    interrupted = False
    previous = _sigterm_as_interrupt()
    try:
        if tasks and dask:
            run_dask(tasks, dask, workers, on_done)
        elif tasks:
            run_local(tasks, workers, on_done)
    except KeyboardInterrupt:
        interrupted = True
        print("\ninterrupted: completed runs are kept; --resume runs the rest", file=sys.stderr)
    finally:
        progress.close()
        _restore_sigterm(previous)
    if report:
        paths = campaign_report.write_reports(campaign, runs, records, out_dir)
        paths += studies.write_if_study(path, out_dir)  # the article's claims: one page per study campaign
        print(f"reports: {', '.join(str(p) for p in paths)}", file=sys.stderr)
    results = [judge(run, records.get(run.id)) for run in runs]
    passed = sum(1 for ok, _ in results if ok)
    missing = sum(1 for run in runs if run.id not in records)
    print(f"campaign {campaign.name}: {passed}/{len(runs)} passed"
          + (f", {missing} not run" if missing else ""), file=sys.stdout)
    for run, (ok, verdicts) in zip(runs, results):
        record = records.get(run.id)
        if record is not None and not ok:
            if record["status"] != "ok":
                reasons = [f"{record['status']}: {(record.get('error') or 'no error message').splitlines()[0]}"]
            else:
                reasons = [v.reason for v in verdicts if not v.passed]
            print(f"  FAIL {run.id}: {'; '.join(reasons)}", file=sys.stdout)
    lock.release()
    if interrupted:
        return ExitCode.INTERRUPTED
    return ExitCode.OK if passed == len(runs) else ExitCode.FAILED


def make_tasks(campaign: Campaign, runs: Sequence[Run], runs_dir: Path, fmu_dir: Path) -> list[RunTask]:
    return [RunTask(run.id, run.hash, campaign.name, run.point.scenario, run.point.seed, run.point.labels,
                    run.system, str(runs_dir / run.id), str(fmu_dir), campaign.timeout) for run in runs]


def _sigterm_as_interrupt():
    """A kill (SIGTERM) stops the campaign like Ctrl-C: workers stopped, completed runs kept."""
    if threading.current_thread() is not threading.main_thread():
        return None

    def handler(signum, frame):
        raise KeyboardInterrupt

    return signal.signal(signal.SIGTERM, handler)


def _restore_sigterm(previous) -> None:
    if previous is not None:
        signal.signal(signal.SIGTERM, previous)


def list_runs(path: str | Path, filters: Sequence[str], fmu_dir: Path | None, warn=_warn) -> int:
    from forklift_cosim.orchestration.engine.execution import fmu_dir_default
    from forklift_cosim.orchestration.engine.simulators import FmuArchive

    try:
        _, runs = prepare(path, fmu_dir=Path(fmu_dir or fmu_dir_default()).resolve(), filters=filters, warn=warn)
    finally:
        FmuArchive.clear_cache()
    for run in runs:
        shown = {k: v for k, v in run.point.labels.items() if k not in ("scenario", "repeat")}
        print(f"{run.id}  {run.hash[:12]}  {json.dumps(shown, default=str)}")
    print(f"{len(runs)} runs", file=sys.stderr)
    return ExitCode.OK
