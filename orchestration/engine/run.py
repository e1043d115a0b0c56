"""One run of any FMI 2.0 system: the execution composed with the trace recorder, the given
observers and progress, and the outcome as a RunOutcome. Knows no application.

`run_system` never raises for a failing simulation: a failed or interrupted run, or one whose
trace could not be finished, is a result (its trace is complete up to the failure). Bad input
raises BadInput.
"""

from __future__ import annotations

import json
import platform
import subprocess
from importlib import metadata as package_metadata
from pathlib import Path
from typing import Any, Callable, Sequence

from forklift_cosim.orchestration.engine.errors import ObserverFailed, RunFailed, RunInterrupted
from forklift_cosim.orchestration.engine.execution import Execution, RunOutcome, fmu_dir_default
from forklift_cosim.orchestration.engine.files import OutputLock, leftover_partials, output_file
from forklift_cosim.orchestration.engine.observer import Observer, SceneDrawing
from forklift_cosim.orchestration.engine.simulators import Simulator
from forklift_cosim.orchestration.engine.system import SystemSpec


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


def run_system(system: SystemSpec, *, trace_path: Path | None = None, fmu_dir: Path | None = None,
               jacobi: bool | None = None, progress: bool = False, metadata: dict[str, str] | None = None,
               warn: Callable[[str], None] | None = None, observers: Sequence[Observer] = (),
               scene: Callable[[dict[str, Simulator]], dict[str, Any]] | None = None,
               drawing: SceneDrawing | None = None, live: Any = None) -> RunOutcome:
    """Run `system` with `observers` (plus a recorder when trace_path is set, and a progress bar).

    `scene(simulators)` gives what a 3D view draws besides the body frame (RunInfo.scene), `drawing`
    the application's entities (RunInfo.drawing).
    `live`: an engine.live.LiveServer that gets the trace's channels while the run goes.
    """
    fmu_dir = Path(fmu_dir) if fmu_dir is not None else fmu_dir_default()
    execution = Execution(system, fmu_dir=fmu_dir, jacobi=jacobi, warn=warn, scene=scene, drawing=drawing)
    observers = list(observers)
    lock = None
    recording = system.recording
    recorder_options: dict[str, Any] = dict(
        decimation={c.name: c.record_every for c in system.components if c.record_every is not None},
        record_period_ns=round(float(recording.get("record_period", 0.01)) * 1e9),
        scene_rate_hz=float(recording.get("scene_rate_hz", 25.0)))
    if trace_path is not None:
        from forklift_cosim.orchestration.engine.recorder import McapRecorder

        trace_path = output_file(trace_path, "--out")
        observers.append(McapRecorder(trace_path, **recorder_options))
    if live is not None:
        from forklift_cosim.orchestration.engine.live import LiveView

        observers.append(LiveView(live, **recorder_options))
    if progress:
        from forklift_cosim.orchestration.engine.progress import ProgressBar

        observers.append(ProgressBar())
    if trace_path is not None:
        lock = OutputLock(trace_path, "--out").acquire()  # two runs never write one trace
        for leftover in leftover_partials(trace_path):  # a killed run's: kept, and said
            pid = leftover.name.rsplit(".", 2)[1]  # <trace>.<pid>.partial (files.PARTIAL_NAME)
            execution.warn(f"{leftover}: the unfinished trace of a run that was killed (process {pid} is gone); "
                           f"`forklift-cosim trace recover {leftover}` writes it as a complete trace up to its last "
                           "complete message")
    try:
        return execution.run(observers=observers, metadata=run_metadata(system, metadata))
    except RunFailed as failure:
        return RunOutcome("failed", 0, 0.0, failure.error.time or 0.0, str(failure.error),
                         warnings=execution.warnings)
    except RunInterrupted as interrupt:
        return RunOutcome("interrupted", 0, 0.0, 0.0, str(interrupt), warnings=execution.warnings)
    except ObserverFailed as failure:  # e.g. the trace could not be finished: the run fails
        return RunOutcome("failed", 0, 0.0, 0.0, f"could not finish the run's observers: {failure}",
                         warnings=execution.warnings)
    finally:
        if lock is not None:
            lock.release()
