"""Campaign expansion: sweeps into run points, --filter selection, resolution of each point against
the system and its FMUs, and the run hash --resume compares."""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import itertools
import json
import math
import re
from importlib import metadata as package_metadata
from pathlib import Path
from typing import Any, Callable, Sequence

from forklift_cosim.orchestration.engine.execution import coerce, locate_fmu
from forklift_cosim.orchestration.forklift.roles import PLANT, TRACKER, resolve_roles, tracker_names_text
from forklift_cosim.orchestration.engine.values import VariableInfo
from forklift_cosim.orchestration.engine.system import (NS_PER_S, BadInput, ComponentSpec, EventSpec, SystemSpec,
                                                        period_from_rate, stop_time_to_ns, suggest)
from forklift_cosim.orchestration.forklift.app import load_system

from forklift_cosim.orchestration.campaign.spec import (RATES_PREFIX, MAX_ID_LENGTH, MAX_RUNS, Value, is_number,
                                                        NAMED_TARGETS, merge, Campaign, RunPoint, Run)

PROGRESS_EVERY = 1000  # runs between progress reports while resolving and checking

# --- expansion ------------------------------------------------------------------------------------

def _label(value: Any) -> str:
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

def _filter_value(text: str) -> bool | float | str:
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


def _matches(value: Any, wanted: Any) -> bool:
    if isinstance(wanted, bool) or isinstance(value, bool):
        return value is wanted
    if isinstance(wanted, float) and is_number(value):
        return float(value) == wanted
    return str(value) == str(wanted)


# --- resolution against the system ----------------------------------------------------------------

VariableLookup = Callable[[ComponentSpec, SystemSpec], dict]  # -> {name: VariableInfo}


def fmu_variables(fmu_dir: Path) -> VariableLookup:
    """Variables of a component's FMU, from its modelDescription (read once per FMU, and looked up
    once per FMU name and folder: a campaign asks for them some ten times a run)."""
    from forklift_cosim.orchestration.engine.simulators import FmuArchive

    found: dict[tuple[str, Path], dict] = {}

    def lookup(component: ComponentSpec, system: SystemSpec) -> dict:
        key = (component.fmu, system.base_dir)
        if key not in found:
            found[key] = FmuArchive.open(locate_fmu(component, system, fmu_dir)).variables
        return found[key]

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
    return Resolver(base, variables).system(point)


@dataclasses.dataclass
class _TrackerChoice:
    """What every run with one tracker choice shares: the system after the swap, its components'
    variables and seed parameters, and the components each role names (found once, not per run)."""

    system: SystemSpec
    variables: dict[str, dict]  # component -> {name: VariableInfo}
    seeds: list[tuple[str, str]]  # (component, parameter) that take the run's seed
    by_role: dict[str, list[str]] = dataclasses.field(default_factory=dict)
    fragments: dict[str, tuple[ComponentSpec, str]] = dataclasses.field(default_factory=dict)  # name -> it, encoded
    shared_members: dict[str, str] = dataclasses.field(default_factory=dict)  # what no run changes, encoded


class Resolver:
    """Resolves the points of one campaign against its system, fast enough for 100,000 runs: what
    depends only on a run's tracker is worked out once per tracker, a value once per variable, and
    a run copies only the components it changes, once (benchmarks/campaign_expand.py)."""

    def __init__(self, base: SystemSpec, variables: VariableLookup, sources: str = ""):
        self.base = resolve_roles(base)
        self.variables = variables
        self.sources = sources
        self._choices: dict[object, _TrackerChoice] = {}
        self._coerced: dict[tuple, object] = {}
        self._identity = functools.cache(_fmu_identity)  # a path is resolved once, not once per run

    def _choice(self, point: RunPoint) -> _TrackerChoice:
        tracker = point.settings.get("tracker")
        key = None if tracker is None else tracker.value
        if key not in self._choices:
            system = self.base
            if tracker is not None:
                from forklift_cosim.orchestration.forklift.app import with_tracker

                try:
                    system = with_tracker(system, tracker.value)
                except BadInput as error:
                    raise BadInput(f"{tracker.where}: {error}") from None
            found = {}
            for component in system.components:
                try:
                    found[component.name] = self.variables(component, system)
                except BadInput as error:
                    chosen = f"; {tracker.where} chose it" if tracker is not None and component.role == TRACKER else ""
                    raise BadInput(f"run {point.id}: {system.source}: components.{component.name}.fmu: "
                                   f"{error}{chosen}") from None
            seeds = [(name, variable) for name, known in found.items() for variable, info in known.items()
                     if info.causality == "parameter" and (variable == "seed" or variable.endswith("_seed"))]
            self._choices[key] = _TrackerChoice(system, found, seeds)
        return self._choices[key]

    def _components(self, choice: _TrackerChoice, role: str, where: str) -> list[str]:
        if role not in choice.by_role:
            names = _components_of(choice.system, role, "plant" if role == PLANT else "path tracker", where)
            choice.by_role[role] = names[:1] if role == PLANT else names
        return choice.by_role[role]

    def _coerce(self, value: Any, info: VariableInfo, where: str) -> Any:
        key = (info, type(value), repr(value))  # repr: -0.0 is not 0.0 (its JSON, so its hash, differs)
        if key not in self._coerced:
            self._coerced[key] = coerce(value, info, where)  # items, min, max too
        return self._coerced[key]

    def _assignments(self, point: RunPoint, choice: _TrackerChoice) -> tuple[dict, dict[str, int]]:
        """(instance, variable) -> Value, in the order the settings win, and the periods rates set."""
        settings = point.settings
        system = choice.system
        assignments: dict[tuple[str, str], Value] = {}
        for key, setting in settings.items():
            if key in NAMED_TARGETS:
                role, variable = NAMED_TARGETS[key]
                value = Value(math.atan(setting.value / 100.0), setting.where) if key == "grade" else setting
                assignments.update({(name, variable): value for name in self._components(choice, role, setting.where)})
        for key, setting in settings.items():  # explicit `set` entries win over the named settings
            if "." in key and not key.startswith(RATES_PREFIX):
                instance, variable = key.split(".", 1)
                assignments[(instance, variable)] = setting
        periods = {}
        for key, setting in settings.items():
            if key.startswith(RATES_PREFIX):
                name = key[len(RATES_PREFIX):]
                if name not in system.names:
                    raise BadInput(f"{setting.where}: {system.source} has no component '{name}'"
                                   f"{suggest(name, system.names)}")
                periods[name] = period = period_from_rate(setting.value, setting.where)
                if system.component(name).role == TRACKER and (name, "sample_time") not in assignments:
                    # the tracker's discrete design must use the period it is stepped at
                    assignments[(name, "sample_time")] = Value(period / NS_PER_S, setting.where)
        for name, variable in choice.seeds:  # the run's seed goes into every seed parameter
            if (name, variable) not in assignments:
                assignments[(name, variable)] = Value(point.seed, "the run's seed")
        return assignments, periods

    def system(self, point: RunPoint) -> SystemSpec:
        """The run's system (as `resolve` describes it)."""
        return self._resolve(point, self._choice(point))

    def _resolve(self, point: RunPoint, choice: _TrackerChoice) -> SystemSpec:
        system = choice.system
        stop = point.settings.get("stop_time")
        stop_ns = system.stop_time_ns if stop is None else stop_time_to_ns(stop.value, stop.where)
        assignments, periods = self._assignments(point, choice)
        changes: dict[str, dict[str, dict]] = {}
        for (instance, variable), setting in assignments.items():
            if instance not in choice.variables:
                raise BadInput(f"{setting.where}: {system.source} has no component '{instance}'"
                               f"{suggest(instance, system.names)}")
            known = choice.variables[instance]
            info = known.get(variable)
            if info is None:
                raise BadInput(f"{setting.where}: {instance} ({system.component(instance).fmu}) has no variable "
                               f"'{variable}'{suggest(variable, known)}")
            value = self._coerce(setting.value, info, f"{setting.where} ({instance}.{variable})")
            if info.causality not in ("input", "parameter"):
                raise BadInput(f"{setting.where}: {instance}.{variable} is an {info.causality}, "
                               f"not a parameter or input")
            kind = "inputs" if info.causality == "input" else "parameters"
            changes.setdefault(instance, {"inputs": {}, "parameters": {}})[kind][variable] = value
        for event in point.events:
            if event.instance not in choice.variables:
                raise BadInput(f"{event.key}.target: {system.source} has no component '{event.instance}'"
                               f"{suggest(event.instance, system.names)}")
        components = []
        for component in system.components:
            change = changes.get(component.name)
            period = periods.get(component.name, component.period_ns)
            if change is not None or period != component.period_ns:
                change = change or {"inputs": {}, "parameters": {}}
                component = dataclasses.replace(component, period_ns=period,
                                                inputs={**component.inputs, **change["inputs"]},
                                                parameters={**component.parameters, **change["parameters"]})
            components.append(component)
        return dataclasses.replace(system, components=tuple(components), stop_time_ns=stop_ns,
                                   events=system.events + point.events)

    def run(self, point: RunPoint) -> Run:
        """The resolved run with its hash."""
        choice = self._choice(point)
        system = self._resolve(point, choice)
        return Run(point, system, run_hash_text(self._description_text(system, point.seed, choice)))

    def _description_text(self, system: SystemSpec, seed: int, choice: _TrackerChoice) -> str:
        """canonical_json(describe(system, seed, sources)), with what the run did not change encoded once
        per tracker choice: a JSON object is its sorted members joined, so the text is the same."""
        def encoded(component: ComponentSpec) -> str:
            return canonical_json(_component_description(component, system.base_dir, self._identity))

        if not choice.fragments:
            choice.fragments.update({c.name: (c, encoded(c)) for c in choice.system.components})
            choice.shared_members.update({key: canonical_json(value) for key, value in
                                          describe(choice.system, seed, self.sources, components=False).items()
                                          if key not in _RUN_MEMBERS})
        parts = []
        for component in system.components:
            own, text = choice.fragments[component.name]
            parts.append(text if component is own else encoded(component))
        members = {**choice.shared_members, "seed": _encoded(seed), "stop_time_ns": _encoded(system.stop_time_ns),
                   "events": canonical_json(_events_description(system.events)) if system.events else "[]",
                   "components": "[" + ",".join(parts) + "]"}
        return "{" + ",".join(f'"{key}":{members[key]}' for key in sorted(members)) + "}"  # keys: plain ASCII


# --- hashing --------------------------------------------------------------------------------------

@functools.cache
def package_version() -> str:
    try:
        return package_metadata.version("forklift-cosim")
    except package_metadata.PackageNotFoundError:
        return "unknown"


def _fmu_identity(fmu: str, base_dir: Path) -> str:
    """A built-in model's name, or an FMU file's absolute path."""
    is_path = fmu.endswith(".fmu") or "/" in fmu
    return str((base_dir / fmu).resolve()) if is_path else fmu


def _component_description(component: ComponentSpec, base_dir: Path,
                           fmu_identity: Callable[[str, Path], str] = _fmu_identity) -> dict:
    c = component
    return {"name": c.name, "fmu": fmu_identity(c.fmu, base_dir), "period_ns": c.period_ns, "parameters": c.parameters,
            "inputs": c.inputs, "delay": c.delay, "role": c.role, "record_every": c.record_every}


def _events_description(events: Sequence[EventSpec]) -> list[dict[str, Any]]:
    return [{"time_ns": e.time_ns, "action": e.action, "target": e.target, "value": e.value,
             "duration_ns": e.duration_ns} for e in events]


_RUN_MEMBERS = ("seed", "stop_time_ns", "events", "components")  # what a run's description may change


def describe(system: SystemSpec, seed: int, sources: str = "", *, components: bool = True) -> dict:
    """Everything that decides a run's outcome, as plain JSON data (without its components when
    `components` is false: Resolver encodes them itself).

    `sources` is the digest of the code the FMUs were built from (their directory's
    SOURCE_DIGEST), so an edited law re-runs on --resume even without a version bump."""
    description = {
        "version": package_version(),
        "sources": sources,
        "seed": seed,
        "stop_time_ns": system.stop_time_ns,
        "algorithm": system.algorithm,
        "order": list(system.order) if system.order else None,
        "recording": system.recording,
        "connections": [str(c) for c in system.connections],
        "events": _events_description(system.events),
    }
    if components:
        description["components"] = [_component_description(c, system.base_dir) for c in system.components]
    return description


def canonical_json(data: Any) -> str:
    return json.dumps(data, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=True)


def _encoded(value: Any) -> str:
    """canonical_json(value), quicker for a plain int."""
    return str(value) if type(value) is int else canonical_json(value)


def run_hash_text(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def run_hash(description: dict) -> str:
    return run_hash_text(canonical_json(description))


def resolve_all(campaign: Campaign, points: Sequence[RunPoint], variables: VariableLookup,
                base: SystemSpec | None = None, sources: str = "",
                progress: Callable[[str, int, int], None] | None = None) -> list[Run]:
    """Every point resolved and hashed; `progress(phase, done, total)` is told as it goes."""
    resolver = Resolver(base or load_system(campaign.system), variables, sources)
    runs = []
    for done, point in enumerate(points, 1):
        runs.append(resolver.run(point))
        if progress is not None and done % PROGRESS_EVERY == 0 and done < len(points):
            progress("resolved", done, len(points))
    if progress is not None:
        progress("resolved", len(points), len(points))
    return runs


def _structure(system: SystemSpec, shared: dict[int, tuple]) -> tuple:
    """What Execution checks of a system besides the values that Resolver has already coerced
    against the same variables: which FMUs, which keys, connections, events and stop time. The
    runs of one tracker share their connections' tuple: it is told apart by identity (`shared`
    holds it, so no other object takes its id), not hashed again for every run."""
    connections = shared.setdefault(id(system.connections), (system.connections, len(shared)))[1]
    return (tuple((c.name, c.fmu, c.period_ns, frozenset(c.parameters), frozenset(c.inputs), c.delay, c.role)
                  for c in system.components),
            connections, system.events, system.stop_time_ns, system.algorithm, system.order, system.overridden)


def check_runs(runs: Sequence[Run], fmu_dir: Path, warn: Callable[[str], None],
               progress: Callable[[str, int, int], None] | None = None) -> None:
    """Resolve every run against its FMUs (names, causalities, types, events) before any runs:
    one Execution per distinct structure (a campaign of 100,000 runs has a handful), whose values
    Resolver has checked with the same coerce."""
    from forklift_cosim.orchestration.engine.execution import Execution

    warned = set()
    checked = set()
    shared: dict[int, tuple] = {}
    for done, run in enumerate(runs, 1):
        structure = _structure(run.system, shared)
        if structure not in checked:
            checked.add(structure)
            try:
                execution = Execution(run.system, fmu_dir=fmu_dir)
            except BadInput as error:
                raise BadInput(f"run {run.id}: {error}") from None
            for message in execution.warnings:
                if message not in warned:
                    warned.add(message)
                    warn(message)
        if progress is not None and done % PROGRESS_EVERY == 0 and done < len(runs):
            progress("checked", done, len(runs))
    if progress is not None:
        progress("checked", len(runs), len(runs))
