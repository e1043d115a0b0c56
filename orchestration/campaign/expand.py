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
from typing import Callable, Sequence

from forklift_cosim.orchestration.engine.execution import coerce, locate_fmu
from forklift_cosim.orchestration.forklift.roles import PLANT, TRACKER, resolve_roles, tracker_names_text
from forklift_cosim.orchestration.engine.system import (NS_PER_S, BadInput, ComponentSpec, SystemSpec,
                                                        period_from_rate, seconds_to_ns, suggest)
from forklift_cosim.orchestration.forklift.app import load_system

from forklift_cosim.orchestration.campaign.spec import (RATES_PREFIX, MAX_ID_LENGTH, MAX_RUNS, Value, _is_number,
                                                        NAMED_TARGETS, merge, Campaign, RunPoint, Run)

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
        value = coerce(setting.value, info, f"{setting.where} ({instance}.{variable})")  # items, min, max too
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

@functools.cache
def package_version() -> str:
    try:
        return package_metadata.version("forklift-cosim")
    except package_metadata.PackageNotFoundError:
        return "unknown"


def _fmu_identity(fmu: str, base_dir: Path) -> str:
    """A built-in model's name, or an FMU file's absolute path (resolved once per name and folder)."""
    is_path = fmu.endswith(".fmu") or "/" in fmu
    return str((base_dir / fmu).resolve()) if is_path else fmu


def describe(system: SystemSpec, seed: int, sources: str = "",
             fmu_identity: Callable[[str, Path], str] = _fmu_identity) -> dict:
    """Everything that decides a run's outcome, as plain JSON data.

    `sources` is the digest of the code the FMUs were built from (their directory's
    SOURCE_DIGEST), so an edited law re-runs on --resume even without a version bump."""
    return {
        "version": package_version(),
        "sources": sources,
        "seed": seed,
        "stop_time_ns": system.stop_time_ns,
        "algorithm": system.algorithm,
        "order": list(system.order) if system.order else None,
        "recording": system.recording,
        "components": [{"name": c.name, "fmu": fmu_identity(c.fmu, system.base_dir), "period_ns": c.period_ns, "parameters": c.parameters,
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
    fmu_identity = functools.cache(_fmu_identity)  # a path is resolved once per campaign, not once per run
    runs = []
    for point in points:
        system = resolve(point, base, variables)
        runs.append(Run(point, system, run_hash(describe(system, point.seed, sources, fmu_identity))))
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
