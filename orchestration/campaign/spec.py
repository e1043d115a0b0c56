"""The campaign file: its format, validation, criteria (and judging a run by them) and the data of
runs (Campaign, RunPoint, Run).

The first stage of the campaign's pipeline (docs/campaigns.md, "The pipeline"); the later ones:
expand.py (sweeps, filters, resolution, hashing), execution (supervisor.py and executors.py on the
campaign's side, worker.py and launcher.py in the worker processes), results.py and judged.py (the
records and their verdicts), report.py and the studies (made from the results alone), runner.py.

The file format is documented with examples in campaigns/README.md. In short:

    [campaign]   name, system, out, repeats, seed, timeout, criteria = ["metric OP literal", ...]
    [defaults]   settings of every run (stop_time, tracker, path, payload, slope|grade, x0, y0,
                 yaw0, speed, rates = {component = Hz}, set = {"inst.var" = value}, [[events]])
    [[scenarios]] name, the same settings, criteria (added), repeats, seed, and sweeps:
                 grid (cartesian product), zip (parallel lists), list (explicit cases)

Every run is one process of its own (forked by the launcher, or `python -c ...worker_main()`),
so a crash in native FMU code only loses that run. A run's directory runs/<id>/ holds trace.mcap, worker.log and
metrics.json; metrics.json is written atomically and records the run's hash, which is what
`--resume` compares. A campaign's runs reach the FMUs only through FMI (forklift/app.run_system).
"""

from __future__ import annotations

import math
import operator
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

from forklift_cosim.orchestration.engine.values import INT32_MAX
from forklift_cosim.orchestration.engine.system import (NS_PER_S, BadInput, EventSpec, SystemSpec,
                                                       parse_event, stop_time_to_ns, suggest)
from forklift_cosim.orchestration.forklift.app import BUILTIN_SYSTEMS
from forklift_cosim.orchestration.forklift.metrics import METRICS, metric_of
from forklift_cosim.orchestration.forklift.roles import TRACKER_MODELS

MAX_RUNS = 100_000  # the most runs one campaign may expand to (campaigns/README.md, "Limits")
RATES_PREFIX = "rates."
MAX_ID_LENGTH = 100



# --- values and their origins ---------------------------------------------------------------------

@dataclass(frozen=True)
class Value:
    """A setting's value and where it was written (file: key), for messages."""

    value: Any
    where: str


def is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _number(where: str, value: Any, *, positive: bool = False, non_negative: bool = False) -> float:
    if not is_number(value) or not math.isfinite(value):
        raise BadInput(f"{where}: expected a number, got {value!r}")
    if positive and not value > 0:
        raise BadInput(f"{where}: must be > 0, got {value!r}")
    if non_negative and value < 0:
        raise BadInput(f"{where}: must be >= 0, got {value!r}")
    return value


def _stop_time(where: str, value: Any) -> float:
    stop_time_to_ns(_number(where, value), where)  # > 0, a whole number of ns: as a system file's
    return value


def _string(where: str, value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise BadInput(f"{where}: expected a non-empty string, got {value!r}")
    return value


def _tracker(where: str, value: Any) -> str:
    if value not in TRACKER_MODELS:
        raise BadInput(f"{where}: {value!r} is not one of {', '.join(TRACKER_MODELS)}"
                       f"{suggest(str(value), TRACKER_MODELS)}")
    return value


def _scalar(where: str, value: Any) -> float | bool | str:
    if isinstance(value, bool) or isinstance(value, str) or (is_number(value) and not
                                                              (isinstance(value, float) and math.isnan(value))):
        return value
    raise BadInput(f"{where}: expected a number, boolean or string, got {value!r}")


# Named settings: key -> (checker, what it sets). Each goes to one variable of the system.
SCALAR_SETTINGS: dict[str, tuple[Callable, str]] = {
    "stop_time": (lambda w, v: _stop_time(w, v), "simulated time [s]"),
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


def _check_flat_setting(key: str, value: Any, where: str) -> Any:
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

# The operators a criterion may use, and what each compares: the one table of them.
OPERATORS: dict[str, Callable[[Any, Any], bool]] = {"<": operator.lt, "<=": operator.le, ">": operator.gt,
                                                    ">=": operator.ge, "==": operator.eq, "!=": operator.ne}
EQUALITY = ("==", "!=")  # the operators that also compare booleans and strings
_CRITERION = re.compile(r"^\s*([A-Za-z_]\w*)\s*("
                        + "|".join(re.escape(op) for op in sorted(OPERATORS, key=len, reverse=True))
                        + r")\s*(\S.*?)\s*$")
_NUMBER = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$|^[+-]?inf$")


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
            written = re.search(r"[<>=!]+|\b(is|in|and|or|not)\b", text)
            hint = (f"; '{written.group(0)}' is not an operator" if written and written.group(0) not in OPERATORS
                    else "")
            raise BadInput(f"{where}: '{text}' is not 'metric OP value' with OP one of {' '.join(OPERATORS)}{hint}")
        metric, op, raw = match.groups()
        literal = cls._literal(raw, f"{where} '{text}'")
        if not is_number(literal) and op not in EQUALITY:
            raise BadInput(f"{where} '{text}': '{op}' compares numbers; {literal!r} is not a number (use == or !=)")
        if warn is not None and metric_of(metric) is None:  # the metrics' one table (forklift/metrics.py)
            warn(f"{where} '{text}': '{metric}' is not a known metric{suggest(metric, [m.name for m in METRICS])}; "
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
        if is_number(self.literal):
            if not is_number(value):
                return Verdict(False, f"{self.text}: {self.metric} = {value!r} is not a number")
            value = float(value)
        elif type(value) is not type(self.literal):
            return Verdict(False, f"{self.text}: {self.metric} = {value!r} is not a {type(self.literal).__name__}")
        passed = OPERATORS[self.op](value, self.literal)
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


# Every tracking run (its metrics have longest_stall) is judged on progress too, so that no stalled run
# passes: 2 s without progress (metrics.STALL_PROGRESS) while not done, far beyond the 0.3 s from rest.
# A campaign's own criterion on longest_stall replaces it.
STALL_CRITERION = "longest_stall <= 2.0"


def run_criteria(run: Run, metrics: dict[str, Any]) -> tuple[Criterion, ...]:
    """The run's criteria, with the stall criterion for a tracking run that names none of its own."""
    criteria = run.point.criteria
    if "longest_stall" in metrics and not any(c.metric == "longest_stall" for c in criteria):
        criteria = criteria + (Criterion.parse(STALL_CRITERION, "the default progress criterion"),)
    return criteria


def judge(run: Run, record: dict | None) -> tuple[bool, list[Verdict]]:
    """(passed, verdicts of the criteria): a run passes when it finished ok and met every criterion."""
    if record is None:
        return False, []
    metrics = record.get("metrics", {})
    verdicts = [criterion.judge(metrics) for criterion in run_criteria(run, metrics)]
    return record.get("status") == "ok" and all(v.passed for v in verdicts), verdicts


def _int(where: str, value: Any, minimum: int) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
        raise BadInput(f"{where}: expected a whole number >= {minimum}, got {value!r}")
    return value


def _criteria(value: Any, where: str, warn: Callable[[str], None] | None) -> tuple[Criterion, ...]:
    if not isinstance(value, list):
        raise BadInput(f"{where}: expected a list of strings 'metric OP value', got {value!r}")
    return tuple(Criterion.parse(text, f"{where}[{i}]", warn) for i, text in enumerate(value))


def _sweep_values(key: str, values: Any, where: str) -> tuple[Value, ...]:
    if not isinstance(values, list) or not values:
        raise BadInput(f"{where}: a sweep takes a non-empty list of values, got {values!r}")
    checked = tuple(Value(_check_flat_setting(key, v, f"{where}[{i}]"), f"{where}[{i}]") for i, v in enumerate(values))
    seen = [v.value for v in checked]
    for i, value in enumerate(seen):
        if value in seen[:i]:
            raise BadInput(f"{where}: {value!r} is listed twice")
    return checked


def _parse_sweep(table: Any, where: str) -> tuple[tuple[str, tuple[Value, ...]], ...]:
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


def _parse_scenario(table: Any, index: int, where: str, defaults: tuple[dict[str, Value], tuple[EventSpec, ...]],
                    campaign_table: dict[str, Any], campaign_where: str, warn: Callable[[str], None] | None) -> Scenario:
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
    cases: tuple[Case, ...] = ()
    if "list" in table:
        entries = table["list"]
        if not isinstance(entries, list) or not entries or not all(isinstance(e, dict) for e in entries):
            raise BadInput(f"{where}.list: expected a non-empty array of tables (one per case), got {entries!r}")
        parsed: list[Case] = []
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


def default_out(campaign: Campaign) -> Path:
    """Where a campaign writes when no --out is given: its file's `out`, else runs/campaigns/<name>."""
    return campaign.out if campaign.out is not None else Path("runs") / "campaigns" / campaign.name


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
