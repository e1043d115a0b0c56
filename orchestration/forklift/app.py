"""The forklift application's run: its built-in systems (systems/*.toml), a system prepared
(roles resolved once, tracker swapped, overrides applied), our FMUs built when stale, and the
engine's run with the forklift's metrics and scene when the system has the application's components.
"""

from __future__ import annotations

from dataclasses import replace
from importlib import resources
from pathlib import Path
from typing import Any, Callable, Sequence

from forklift_cosim.fmus import catalogue
from forklift_cosim.orchestration.engine.errors import BadInput
from forklift_cosim.orchestration.engine.execution import RunOutcome, apply_assignments, fmu_dir_default
from forklift_cosim.orchestration.engine.run import run_metadata, run_system as run_engine
from forklift_cosim.orchestration.engine.system import SystemSpec, load_toml_system, stop_time_to_ns
from forklift_cosim.orchestration.forklift.roles import (MODELS, TRACKER, has_application_components, resolve_roles,
                                                         tracker_model, tracker_names_text)
from forklift_cosim.orchestration.interop.ssp import load_ssp

__all__ = ["BUILTIN_SYSTEMS", "ensure_builtin_fmus", "load_system", "prepare_system", "run_metadata", "run_system",
           "with_tracker"]

BUILTIN_SYSTEMS = ("forklift",)  # systems/<name>.toml, package data


def _builtin_text(name: str) -> Callable[[], str]:
    return lambda: resources.files("forklift_cosim.orchestration.forklift").joinpath(f"systems/{name}.toml").read_text()


def load_system(path: str | Path, step: float | None = None) -> SystemSpec:
    """A system from a TOML file, an SSP archive (`step`: the period of components it gives none for),
    or one of the built-in systems by name."""
    if str(path).endswith(".ssp"):
        return load_ssp(path, step)
    if step is not None:
        raise BadInput(f"--step applies to .ssp systems only, not to {path}")
    return load_toml_system(path, builtins={name: _builtin_text(name) for name in BUILTIN_SYSTEMS})


def _our_models(system: SystemSpec) -> set[str]:
    return {c.fmu for c in system.components} & {model.model_name for model in MODELS}


def builtin_fmus_ready(system: SystemSpec, fmu_dir: Path) -> bool:
    """Whether fmu_dir holds every FMU of ours that `system` needs, built from the current sources
    (or the system needs none): what ensure_builtin_fmus would leave as it is."""
    from forklift_cosim.fmus import builder

    ours = _our_models(system)
    if not ours & {spec.model_name for spec in builder.available_specs()}:
        return all((Path(fmu_dir) / f"{m}.fmu").exists() for m in ours)
    return builder.is_up_to_date(fmu_dir)


def ensure_builtin_fmus(system: SystemSpec, fmu_dir: Path, log: Callable[[str], None] = print) -> None:
    """Build our FMUs into fmu_dir when a system needs them and they are missing or stale."""
    from forklift_cosim.fmus import builder  # a build tool; the run itself only talks FMI
    from forklift_cosim.orchestration.engine.files import output_dir

    ours = _our_models(system)
    buildable = {spec.model_name for spec in builder.available_specs()}
    missing = sorted(m for m in ours - buildable if not (Path(fmu_dir) / f"{m}.fmu").exists())
    if missing:
        raise BadInput(f"{', '.join(missing)}: no {missing[0]}.fmu in {fmu_dir}, and this checkout has no FMU "
                       f"source to build it from")
    if not ours & buildable:
        return
    if builder.is_up_to_date(fmu_dir):
        return
    output_dir(fmu_dir, "the FMU folder (--fmu-dir, $FORKLIFT_COSIM_FMU_DIR)")
    log(f"building FMUs into {fmu_dir} (sources changed or FMUs missing) ...")
    builder.build_all(fmu_dir, quiet=True)


def tracker_parameters(model: str) -> set[str]:
    """The parameter names of one of our tracker models (from its settings' declaration, which the
    catalogue names: fmus/catalogue.py, Entry.settings)."""
    import importlib

    from forklift_cosim.controllers.tracker_settings import setting_fields

    module, _, name = str(catalogue.entry(model).settings).rpartition(".")
    settings = getattr(importlib.import_module(f"forklift_cosim.controllers.{module}"), name)
    return {f.name for f in setting_fields(settings)}


def with_tracker(system: SystemSpec, tracker: str | None, warn: Callable[[str], None] | None = None) -> SystemSpec:
    """Swap the tracker component's FMU (--tracker lqr|mpc|mppi|pid), keeping every parameter the system
    gives its tracker that the new tracker has; warn names each one it drops."""
    system = resolve_roles(system)
    if tracker is None:
        return system
    model = tracker_model(tracker)
    trackers = [c for c in system.components if c.role == TRACKER]
    if not trackers:
        raise BadInput(f"--tracker: {system.source} has no {tracker_names_text()} component to swap")
    known = tracker_parameters(model)
    for component in trackers:
        keep = {k: v for k, v in component.parameters.items() if k in known}
        dropped = sorted(set(component.parameters) - set(keep))
        if dropped and warn is not None:
            settings = ", ".join(f"{component.name}.{k} = {component.parameters[k]!r}" for k in dropped)
            warn(f"--tracker {tracker}: {model} has no parameter for {settings}; dropped")
        system = system.with_component(component.name, fmu=model, parameters=keep)
    return system


def prepare_system(source: str | Path | SystemSpec | None, *, assignments: Sequence[str] = (),
                   stop_time: float | None = None, tracker: str | None = None,
                   step: float | None = None, warn: Callable[[str], None] | None = None) -> SystemSpec:
    """The system to run: loaded, its tracker swapped (warn names the settings the swap drops), the
    stop time and the --set assignments applied."""
    system = source if isinstance(source, SystemSpec) else load_system(source or "forklift", step)
    system = with_tracker(system, tracker, warn)
    if stop_time is not None:
        system = replace(system, stop_time_ns=stop_time_to_ns(stop_time, "--stop-time"))
    return apply_assignments(system, assignments)


def run_system(system: SystemSpec, *, trace_path: Path | None = None, fmu_dir: Path | None = None,
               jacobi: bool | None = None, progress: bool = False, metadata: dict[str, str] | None = None,
               warn: Callable[[str], None] | None = None, build: bool = True,
               extra_observers: Sequence = (), live: Any = None) -> RunOutcome:
    """The engine's run_system, with the forklift's metrics and scene for systems that have its components.

    live: an engine.live.LiveServer to publish the run to while it runs (`run --live`).
    """
    from forklift_cosim.orchestration.forklift.metrics import MetricsObserver
    from forklift_cosim.orchestration.forklift.scene import ForkliftDrawing, forklift_scene

    system = resolve_roles(system)
    fmu_dir = Path(fmu_dir) if fmu_dir is not None else fmu_dir_default()
    if build:
        ensure_builtin_fmus(system, fmu_dir, log=warn or print)
    ours = has_application_components(system)
    metrics = MetricsObserver() if ours else None
    observers = [metrics, *extra_observers] if metrics is not None else list(extra_observers)
    result = run_engine(system, trace_path=trace_path, fmu_dir=fmu_dir, jacobi=jacobi, progress=progress,
                        metadata=metadata, warn=warn, observers=observers, scene=forklift_scene if ours else None,
                        drawing=ForkliftDrawing() if ours else None, live=live)
    if metrics is not None:
        result.metrics = metrics.metrics
    return result
