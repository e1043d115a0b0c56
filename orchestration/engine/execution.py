"""An execution: a system description resolved against its FMUs, ready to run.

It composes the master algorithm with observers (trace recorder, metrics, progress)
and scenario actions, the way libcosim's execution composes its algorithm, observers
and manipulators. Everything about the system is checked in `Execution.__init__`,
before anything runs.
"""

from __future__ import annotations

import math
import os
import time as wallclock
from dataclasses import dataclass, field, replace
from graphlib import CycleError, TopologicalSorter
from pathlib import Path
from typing import Any, Callable, Sequence

from forklift_cosim.orchestration.engine import signals
from forklift_cosim.orchestration.engine.master import Action, Link, Master
from forklift_cosim.orchestration.engine.observer import ComponentInfo, Observer, RunInfo, SceneDrawing
from forklift_cosim.orchestration.engine.simulators import FmiSimulator, SimulationError, Simulator, VariableInfo
from forklift_cosim.orchestration.engine.system import BadInput, ComponentSpec, EventSpec, SystemSpec, suggest
from forklift_cosim.orchestration.engine.values import coerce, start_value

__all__ = ["Execution", "RunOutcome", "coerce", "parse_assignment", "apply_assignments", "locate_fmu"]

FMU_DIR_VARIABLE = "FORKLIFT_COSIM_FMU_DIR"


def fmu_dir_default() -> Path:
    """Where built-in model names find their FMUs: $FORKLIFT_COSIM_FMU_DIR, else a folder of the
    user's cache for this installation, the same from any working directory (docs/campaigns.md)."""
    configured = os.environ.get(FMU_DIR_VARIABLE)
    return Path(configured) if configured else installation_cache() / "fmus"


def installation_cache() -> Path:
    """$XDG_CACHE_HOME (or ~/.cache)/forklift-cosim/<version>-<digest of the package's folder>: one
    per installed copy (a wheel in a venv, a checkout), so that two never overwrite each other's
    FMUs, and an upgrade starts afresh. Without a home folder: the temporary folder, per user."""
    import hashlib
    from importlib import metadata

    import forklift_cosim

    try:
        version = metadata.version("forklift-cosim")
    except metadata.PackageNotFoundError:
        version = "unknown"
    package = str(Path(forklift_cosim.__file__).resolve().parent)
    key = f"{version}-{hashlib.sha256(package.encode()).hexdigest()[:12]}"
    cache = os.environ.get("XDG_CACHE_HOME")
    try:
        base = Path(cache) if cache and Path(cache).is_absolute() else Path.home() / ".cache"
    except RuntimeError:  # no home folder to find
        import tempfile

        base = Path(tempfile.gettempdir()) / f"cache-{os.getuid()}"
    return base / "forklift-cosim" / key


def locate_fmu(component: ComponentSpec, system: SystemSpec, fmu_dir: Path) -> Path:
    """A built-in model name maps to fmu_dir/<Model>.fmu; anything else is a path."""
    if component.fmu.endswith(".fmu") or "/" in component.fmu:
        path = Path(component.fmu)
        path = path if path.is_absolute() else system.base_dir / path
    else:
        path = Path(fmu_dir) / f"{component.fmu}.fmu"
    return path


def missing_fmu(component: ComponentSpec, system: SystemSpec, fmu_dir: Path, path: Path) -> BadInput | None:
    """The error for an FMU path that is no file (with the closest model names), or None."""
    where = f"{system.source}: components.{component.name}.fmu"
    if Path(fmu_dir).exists() and not Path(fmu_dir).is_dir():
        return BadInput(f"--fmu-dir {fmu_dir}: is a file, not a directory of FMUs")
    if path.is_dir():
        return BadInput(f"{where}: {path} is a directory, not an .fmu")
    if not path.exists():
        known = sorted(p.stem for p in Path(fmu_dir).glob("*.fmu")) if Path(fmu_dir).is_dir() else []
        return BadInput(f"{where}: {path}: FMU not found{suggest(component.fmu, known)}")
    return None


def parse_assignment(text: str) -> tuple[str, str, Any]:
    """'inst.var=value' -> (inst, var, value) with value parsed as bool, number or string."""
    if "=" not in text or "." not in text.split("=", 1)[0]:
        raise BadInput(f"--set '{text}': expected instance.variable=value")
    target, raw = text.split("=", 1)
    instance, variable = target.strip().split(".", 1)
    raw = raw.strip()
    value: Any
    if raw.lower() in ("true", "false"):
        value = raw.lower() == "true"
    else:
        try:
            value = int(raw)
        except ValueError:
            try:
                value = float(raw)
            except ValueError:
                value = raw.strip("'\"")
    return instance, variable, value


def apply_assignments(system: SystemSpec, assignments: Sequence[str], simulators: dict[str, Simulator] | None = None
                      ) -> SystemSpec:
    """Apply --set overrides to parameters (or input start values) of a system."""
    for text in assignments:
        instance, variable, value = parse_assignment(text)
        if instance not in system.names:
            raise BadInput(f"--set {text}: {system.source} has no component '{instance}'"
                           f"{suggest(instance, system.names)}")
        component = system.component(instance)
        if simulators is not None:
            info = simulators[instance].variable(variable, "--set: ")
            if info.causality == "input":
                if info.type == "String" and not isinstance(value, str):
                    value = text.split("=", 1)[1].strip()  # --set s=123 on a String input is the text "123"
                value = coerce(value, info, f"--set {text}")
                system = system.with_component(instance, inputs={**component.inputs, variable: value})
                system = replace(system, overridden=system.overridden | {(instance, variable)})
                continue
            if info.causality != "parameter":
                raise BadInput(f"--set {text}: {instance}.{variable} is an {info.causality}, not a parameter or input")
        system = system.with_component(instance, parameters={**component.parameters, variable: value})
        system = replace(system, overridden=system.overridden | {(instance, variable)},
                         set_texts=system.set_texts + (((instance, variable), text.split("=", 1)[1].strip()),))
    return system


@dataclass
class RunOutcome:
    status: str  # ok, terminated (an FMU ended the simulation), failed, interrupted
    ticks: int
    wall_time: float
    sim_time: float
    error: str | None = None
    metrics: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    @property
    def real_time_factor(self) -> float:
        return self.sim_time / self.wall_time if self.wall_time > 0 else math.inf


class Execution:
    """A system resolved against its simulators. `simulator_factory(name, fmu_path)` makes them."""

    def __init__(self, system: SystemSpec, *, fmu_dir: Path | None = None, jacobi: bool | None = None,
                 simulator_factory: Callable[[str, Path], Simulator] = FmiSimulator,
                 warn: Callable[[str], None] | None = None,
                 scene: Callable[[dict[str, Simulator]], dict[str, Any]] | None = None,
                 drawing: SceneDrawing | None = None):
        self.system = system
        self._scene = scene
        self._drawing = drawing
        self.fmu_dir = Path(fmu_dir) if fmu_dir is not None else fmu_dir_default()
        self.jacobi = system.algorithm == "jacobi" if jacobi is None else jacobi
        self.warnings: list[str] = []
        self._warn = warn or (lambda message: None)
        self.simulators: dict[str, Simulator] = {}
        for component in system.components:
            path = locate_fmu(component, system, self.fmu_dir)
            try:
                self.simulators[component.name] = simulator_factory(component.name, path)
            except BadInput as error:  # named by the file and key that chose the FMU
                raise missing_fmu(component, system, self.fmu_dir, path) or BadInput(
                    f"{system.source}: components.{component.name}.fmu: {error}") from None
        self._resolve()

    def warn(self, message: str) -> None:
        self.warnings.append(message)
        self._warn(message)

    # --- checks ---------------------------------------------------------------------------------
    def _resolve(self) -> None:
        system = self.system
        names = list(self.simulators)
        index = {name: i for i, name in enumerate(names)}
        self._check_connections()
        self.parameters: dict[str, dict[str, Any]] = {}
        self.input_starts: dict[str, dict[str, float]] = {}
        for component in system.components:
            self.parameters[component.name], self.input_starts[component.name] = self._values_of(component)
        # Each simulator is given all its inputs and returns all its outputs, Real ones first and
        # String ones last (the master checks the numeric ones for NaN and infinity).
        for name, simulator in self.simulators.items():
            def of(causality: str, simulator: Simulator = simulator) -> list[str]:
                chosen = [v for v in simulator.variables.values()
                          if v.causality == causality and v.type in simulator.supported_types]
                return [v.name for v in sorted(chosen, key=lambda v: _TYPE_ORDER[v.type])]

            simulator.configure(of("input"), of("output"))
        connected = {(c.target, c.target_var) for c in system.connections}
        event_targets = {(e.instance, e.variable) for e in system.events}
        for name, simulator in self.simulators.items():
            for input_name in simulator.input_names:
                pair = (name, input_name)
                if pair not in connected and input_name not in self.input_starts[name] and pair not in event_targets:
                    self.warn(f"{system.source}: input {name}.{input_name} is not connected; it keeps its start "
                              f"value {simulator.variables[input_name].start}")
        self.links = []
        for connection in system.connections:
            producer, consumer = self.simulators[connection.source], self.simulators[connection.target]
            self.links.append(Link(index[connection.source], producer.output_names.index(connection.source_var),
                                   index[connection.target], consumer.input_names.index(connection.target_var)))
        self.actions = [self._action(event, index) for event in system.events]
        for event in system.events:
            if event.time_ns >= system.stop_time_ns:
                self.warn(f"{event.key}.time: {event.time_ns / 1e9:g} s is not before the stop time "
                          f"{system.stop_time_ns / 1e9:g} s; the event never fires")
        self.order = self._order(index)
        pose = system.roles.pose
        self.pose_component = next((c.name for c in system.components if pose is not None and c.role == pose), None)

    def _check_connections(self) -> None:
        """Each connection joins an output to an input of equal type."""
        for connection in self.system.connections:
            source = self.simulators[connection.source].variable(connection.source_var,
                                                                 f"{connection.key} '{connection}': ")
            target = self.simulators[connection.target].variable(connection.target_var,
                                                                 f"{connection.key} '{connection}': ")
            if source.causality != "output":
                raise BadInput(f"{connection.key} '{connection}': {connection.source}.{connection.source_var} is "
                               f"an {source.causality}, not an output; a connection goes output -> input")
            if target.causality != "input":
                raise BadInput(f"{connection.key} '{connection}': {connection.target}.{connection.target_var} is "
                               f"an {target.causality}, not an input; a connection goes output -> input")
            if source.type != target.type or source.items != target.items:
                what = "Enumerations with other items" if source.type == target.type else "types"
                raise BadInput(f"{connection.key} '{connection}': {what} differ: {connection.source}.{connection.source_var} "
                               f"is {_a(source.type)}, {connection.target}.{connection.target_var} is {_a(target.type)}"
                               f"{_items_text(source, target)}; a connection joins equal types")

    def _values_of(self, component: ComponentSpec) -> tuple[dict[str, Any], dict[str, float]]:
        """A component's parameters and input start values, each checked against its variable and coerced; a
        --set names itself as the place of an error."""
        system = self.system
        set_texts = dict(system.set_texts)
        simulator = self.simulators[component.name]
        where = f"{system.source}: components.{component.name}"
        params: dict[str, Any] = {}
        starts: dict[str, float] = {}
        for key, value in component.parameters.items():
            given = set_texts.get((component.name, key), value)  # as typed: 1e400, not the inf it reads as
            key_where = (f"--set {component.name}.{key}={given}" if (component.name, key) in system.overridden
                         else f"{where}.parameters.{key}")
            info = simulator.variable(key, f"{key_where}: ")
            if info.type == "String" and not isinstance(value, str) and (component.name, key) in system.overridden:
                value = given  # --set s=123: the text
            if info.causality == "input" and (component.name, key) in system.overridden:
                starts[key] = coerce(value, info, key_where)  # --set on an input: its start value
                continue
            if info.causality != "parameter":
                raise BadInput(f"{key_where}: {component.name}.{key} is an {info.causality}, not a parameter")
            params[key] = coerce(value, info, f"{key_where} ({component.name}.{key})")
        for key, value in component.inputs.items():
            if key in starts:  # --set wins over the file
                continue
            info = simulator.variable(key, f"{where}.inputs.{key}: ")
            if info.causality != "input":
                raise BadInput(f"{where}.inputs.{key}: {component.name}.{key} is an {info.causality}, not an input")
            key_where = (f"--set {component.name}.{key}" if (component.name, key) in system.overridden
                         else f"{where}.inputs.{key}")
            starts[key] = coerce(value, info, key_where)
        return params, starts

    def _action(self, event: EventSpec, index: dict[str, int]) -> Action:
        simulator = self.simulators[event.instance]
        info = simulator.variable(event.variable, f"{event.key}.target: ")
        k = index[event.instance]
        value = None if event.value is None else coerce(event.value, info, f"{event.key}.value ({event.target})")
        shown = f"{value:g}" if isinstance(value, float) else repr(value)
        text = f"{event.action} {event.target}" + (f" = {shown}" if value is not None else "") + (
            f" over {event.duration_ns / 1e9:g} s" if event.action == "ramp" else "")
        if info.causality == "parameter":
            if info.variability != "tunable":
                raise BadInput(f"{event.key}.target: {event.target} is a fixed parameter; events can change inputs "
                               f"and tunable parameters")
            if event.action != "override":
                raise BadInput(f"{event.key}.action: a parameter can only be overridden, not '{event.action}'")
            return Action(0, "override", k, parameter=event.variable, value=value, description=text)
        if info.causality != "input":
            raise BadInput(f"{event.key}.target: {event.target} is {_a(info.type)} {info.causality}; events act on "
                           f"inputs and tunable parameters")
        if event.action in ("bias", "ramp") and info.type != "Real":
            raise BadInput(f"{event.key}.action: '{event.action}' needs a Real input; {event.target} is a "
                           f"{info.type} (override and reset act on every type)")
        return Action(0, event.action, k, input=simulator.input_names.index(event.variable), value=value,
                      description=text)

    def _order(self, index: dict[str, int]) -> list[int]:
        """Cascade order: outer loops first by the connections, the roles that step last (the plant) last;
        or the file's order."""
        if self.system.order:
            return [index[name] for name in self.system.order]
        last = {c.name for c in self.system.components if c.role in self.system.roles.steps_last}
        graph: dict[str, set[str]] = {name: set() for name in self.simulators if name not in last}
        for connection in self.system.connections:
            if connection.source not in last and connection.target not in last:
                graph[connection.target].add(connection.source)
        try:
            controllers = list(TopologicalSorter(graph).static_order())
        except CycleError as error:
            self.warn(f"{self.system.source}: the controllers' connections form a loop {error.args[1]}; "
                      f"they step in file order (set 'order' to choose)")
            controllers = [name for name in self.simulators if name not in last]
        # stable: keep file order among independent components
        file_order = list(self.simulators)
        controllers.sort(key=lambda name: (_depth(name, graph), file_order.index(name)))
        return [index[name] for name in controllers] + [index[name] for name in file_order if name in last]

    # --- running ------------------------------------------------------------------------------
    def run(self, *, stop_ns: int | None = None, observers: Sequence[Observer] = (),
            delays: dict[str, bool] | None = None, metadata: dict[str, str] | None = None) -> RunOutcome:
        stop_ns = stop_ns or self.system.stop_time_ns
        started = wallclock.perf_counter()
        with signals.deferred():  # no KeyboardInterrupt inside an FMU's code: the master acts between ticks
            ticks, master = self._run(stop_ns, observers, delays, metadata)
        wall = wallclock.perf_counter() - started
        status = "terminated" if master.terminated is not None else "ok"
        return RunOutcome(status, ticks, wall, ticks * master.base_tick * 1e-9, warnings=self.warnings)

    def _run(self, stop_ns: int, observers: Sequence[Observer], delays: dict[str, bool] | None,
             metadata: dict[str, str] | None) -> tuple[int, Master]:
        system = self.system
        names = list(self.simulators)
        try:
            for component in system.components:
                try:
                    self.simulators[component.name].initialize(self.parameters[component.name],
                                                               self.input_starts[component.name], 0.0)
                except SimulationError as error:  # a parameter the FMU rejects is bad input
                    raise BadInput(f"{system.source}: components.{component.name}: {error}") from None
            periods = [system.component(n).period_ns for n in names]
            master = Master(
                [self.simulators[n] for n in names], periods, self.links, order=self.order, jacobi=self.jacobi,
                delays=[(delays or {}).get(n, system.component(n).delay) for n in names],
                input_starts=[[self.input_starts[n].get(i, _start(self.simulators[n], i))
                               for i in self.simulators[n].input_names] for n in names],
                names=names,
            )
            actions = [replace(a, tick=-(-event.time_ns // master.base_tick),
                               duration_ticks=-(-event.duration_ns // master.base_tick))
                       for a, event in zip(self.actions, system.events)]
            self.master = master
            info = self.run_info(master, stop_ns, metadata or {})
            ticks = master.run(stop_ns, observers, actions, info)
        finally:
            for name, simulator in self.simulators.items():
                try:
                    simulator.terminate()
                except Exception as error:  # reported; the others are still terminated
                    self.warn(f"{name}: terminate failed: {error}")
        return ticks, master

    def run_info(self, master: Master, stop_ns: int, metadata: dict[str, str]) -> RunInfo:
        components = []
        for name, simulator in self.simulators.items():
            variables = simulator.variables
            components.append(ComponentInfo(
                name=name, model_name=simulator.model_name, period_ns=self.system.component(name).period_ns,
                input_names=tuple(simulator.input_names), output_names=tuple(simulator.output_names),
                units={v.name: v.unit for v in variables.values()},
                types={v.name: v.type for v in variables.values()},
                parameters={**{v.name: v.start for v in variables.values() if v.causality == "parameter"},
                            **self.parameters[name]},
                role=self.system.component(name).role,
            ))
        return RunInfo(
            system_name=self.system.name, components=tuple(components), base_tick_ns=master.base_tick,
            stop_time_ns=stop_ns, metadata=metadata,
            attachments={self._attachment_name(): self.system.text.encode()} if self.system.text else {},
            scene=self.scene(), drawing=self._drawing, pose_component=self.pose_component,
        )

    def _attachment_name(self) -> str:
        source = self.system.source
        if source.endswith(".ssp"):
            return "SystemStructure.ssd"
        return Path(source).name if source.endswith(".toml") else "system.toml"

    def scene(self) -> dict:
        """What the trace's 3D view draws besides the body frame: what the application's scene gives."""
        scene: dict[str, Any] = {"path": None}
        if self._scene is not None:
            scene.update(self._scene(self.simulators))
        return scene


_TYPE_ORDER = {"Real": 0, "Integer": 1, "Enumeration": 2, "Boolean": 3, "String": 4}  # String last


def _a(word: str) -> str:
    """'a Real', 'an Integer'."""
    return f"{'an' if word[:1].lower() in 'aeiou' else 'a'} {word}"


def _items_text(source: VariableInfo, target: VariableInfo) -> str:
    if source.type == target.type == "Enumeration":
        return f" ({', '.join(n for n, _ in source.items)} against {', '.join(n for n, _ in target.items)})"
    return ""


def _start(simulator: Simulator, name: str) -> Any:
    return start_value(simulator.variables[name])


def _depth(name: str, graph: dict[str, set[str]], seen: frozenset = frozenset()) -> int:
    """Longest chain of producers above `name` (outer loops have depth 0)."""
    if name in seen:
        return 0
    return max((1 + _depth(p, graph, seen | {name}) for p in graph.get(name, ())), default=0)
