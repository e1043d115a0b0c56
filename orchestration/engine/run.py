"""One run of a system: FMUs located (and built if they are ours and stale), the execution
composed with the trace recorder, metrics and progress, and the outcome as a RunResult.

`run_system` never raises for a failing simulation: a failed or interrupted run is a
result (its trace is complete up to the failure). Bad input raises BadInput.
"""

from __future__ import annotations

import json
import platform
import subprocess
from dataclasses import replace
from importlib import metadata as package_metadata
from pathlib import Path
from typing import Callable, Sequence

from forklift_cosim.orchestration.engine.execution import (TRACKER_MODELS, Execution, RunResult, apply_assignments,
                                                   fmu_dir_default)
from forklift_cosim.orchestration.engine.master import RunFailed, RunInterrupted
from forklift_cosim.orchestration.forklift.metrics import MetricsObserver
from forklift_cosim.orchestration.engine.system import BadInput, SystemSpec, load_system



def ensure_builtin_fmus(system: SystemSpec, fmu_dir: Path, log: Callable[[str], None] = print) -> None:
    """Build our FMUs into fmu_dir when a system needs them and they are missing or stale."""
    from forklift_cosim.fmus import builder  # a build tool; the run itself only talks FMI

    if not {c.fmu for c in system.components} & {spec.model_name for spec in builder.FMU_SPECS}:
        return

    if builder.is_up_to_date(fmu_dir):
        return
    log(f"building FMUs into {fmu_dir} (sources changed or FMUs missing) ...")
    builder.build_all(fmu_dir, quiet=True)


def run_metadata(system: SystemSpec, extra: dict[str, str] | None = None) -> dict[str, str]:
    versions = {}
    for package in ("forklift-cosim", "fmpy", "pythonfmu", "numpy", "scipy", "mcap"):
        try:
            versions[package] = package_metadata.version(package)
        except package_metadata.PackageNotFoundError:
            versions[package] = "not installed"
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5,
                                cwd=Path(__file__).parent).stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        commit = "unknown"
    data = {
        "system": system.name,
        "source": system.source,
        "algorithm": system.algorithm,
        "stop_time": f"{system.stop_time_ns / 1e9:g}",
        "parameters": json.dumps({c.name: c.parameters for c in system.components}, sort_keys=True),
        "inputs": json.dumps({c.name: c.inputs for c in system.components}, sort_keys=True),
        "rates_hz": json.dumps({c.name: 1e9 / c.period_ns for c in system.components}),
        "scenario": json.dumps([{"time": e.time_ns / 1e9, "action": e.action, "target": e.target,
                                 "value": e.value, "duration": e.duration_ns / 1e9} for e in system.events]),
        "versions": json.dumps(versions),
        "python": platform.python_version(),
        "git_commit": commit,
    }
    data.update(extra or {})
    return data


def with_tracker(system: SystemSpec, tracker: str | None) -> SystemSpec:
    """Swap the tracker component's FMU (--tracker lqr|mppi), keeping its path."""
    if tracker is None:
        return system
    if tracker not in TRACKER_MODELS:
        raise BadInput(f"--tracker {tracker!r}: choose one of {', '.join(TRACKER_MODELS)}")
    trackers = [c for c in system.components if c.fmu in TRACKER_MODELS.values()]
    if not trackers:
        raise BadInput(f"--tracker: {system.source} has no PathLQR or PathMPPI component to swap")
    for component in trackers:
        keep = {k: v for k, v in component.parameters.items() if k == "path"}
        system = system.with_component(component.name, fmu=TRACKER_MODELS[tracker], parameters=keep)
    return system


def prepare_system(source: str | Path | SystemSpec | None, *, assignments: Sequence[str] = (),
                   stop_time: float | None = None, tracker: str | None = None,
                   step: float | None = None) -> SystemSpec:
    system = source if isinstance(source, SystemSpec) else load_system(source or "forklift", step)
    system = with_tracker(system, tracker)
    if stop_time is not None:
        from forklift_cosim.orchestration.engine.system import seconds_to_ns

        stop = seconds_to_ns(stop_time, "--stop-time")
        if stop == 0:
            raise BadInput("--stop-time must be > 0")
        system = replace(system, stop_time_ns=stop)
    return apply_assignments(system, assignments)


def run_system(system: SystemSpec, *, trace_path: Path | None = None, fmu_dir: Path | None = None,
               jacobi: bool | None = None, progress: bool = False, metadata: dict[str, str] | None = None,
               warn: Callable[[str], None] | None = None, build: bool = True,
               extra_observers: Sequence = ()) -> RunResult:
    fmu_dir = Path(fmu_dir) if fmu_dir is not None else fmu_dir_default()
    if build:
        ensure_builtin_fmus(system, fmu_dir, log=warn or print)
    execution = Execution(system, fmu_dir=fmu_dir, jacobi=jacobi, warn=warn)
    metrics = MetricsObserver()
    observers = [metrics, *extra_observers]
    if trace_path is not None:
        from forklift_cosim.orchestration.engine.recorder import McapRecorder

        trace_path = Path(trace_path)
        trace_path.parent.mkdir(parents=True, exist_ok=True)
        recording = system.recording
        decimation = {c.name: c.record_every for c in system.components if c.record_every is not None}
        observers.append(McapRecorder(trace_path, decimation=decimation,
                                      record_period_ns=round(float(recording.get("record_period", 0.01)) * 1e9),
                                      scene_rate_hz=float(recording.get("scene_rate_hz", 25.0)),
                                      plant_component=execution.plant or "plant"))
    if progress:
        from forklift_cosim.orchestration.engine.progress import ProgressBar

        observers.append(ProgressBar())
    try:
        result = execution.run(observers=observers, metadata=run_metadata(system, metadata))
    except RunFailed as failure:
        result = RunResult("failed", 0, 0.0, failure.error.time or 0.0, str(failure.error),
                           warnings=execution.warnings)
    except RunInterrupted as interrupt:
        result = RunResult("interrupted", 0, 0.0, 0.0, str(interrupt), warnings=execution.warnings)
    result.metrics = metrics.metrics
    return result

