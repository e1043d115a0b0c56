"""One run in a worker process of its own: the task, the process protocol (pickled RunTask on stdin,
metrics.json written atomically), and the record of a run."""

from __future__ import annotations

import json
import os
import pickle
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from forklift_cosim.orchestration.engine.exit_codes import ExitCode
from forklift_cosim.orchestration.engine.system import BadInput, SystemSpec

from forklift_cosim.orchestration.campaign.expand import package_version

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


def run_record(task: "RunTask", status: str, error: str | None, **fields) -> dict:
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


WORKER_COMMAND = "from forklift_cosim.orchestration.campaign.worker import worker_main; worker_main()"
# One BLAS thread per run: runs are parallel across processes, and a fixed thread count keeps
# results bit-identical whichever executor (local or Dask worker, with its own environment) ran them.
WORKER_ENVIRONMENT = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}

live_workers: dict[int, subprocess.Popen] = {}  # worker processes this process started, by pid
_live_lock = threading.Lock()
campaign_stopping = threading.Event()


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
    become_worker(int(os.environ.get("FORKLIFT_COSIM_CAMPAIGN_PARENT", "0")))
    run_task(pickle.load(sys.stdin.buffer))


def become_worker(parent: int) -> None:
    import faulthandler

    faulthandler.enable()  # a crash in native code leaves a Python traceback in worker.log
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the campaign's to handle; it stops us by SIGTERM
    _die_with_parent()
    if parent and os.getppid() != parent:
        sys.exit(ExitCode.INTERRUPTED)  # the parent died before we could follow it


def run_task(task: "RunTask") -> None:
    """One run in this (worker) process: its record to metrics.json, or exit INTERRUPTED when stopped."""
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
        record = run_record(task, result.status, result.error, wall_time=time.perf_counter() - started,
                         sim_time=result.sim_time, metrics=metrics, warnings=result.warnings)
    except BadInput as error:  # a value the FMU rejects at initialization fails this run only
        record = run_record(task, "failed", str(error), wall_time=time.perf_counter() - started, sim_time=0.0,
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


def worker_environment() -> dict[str, str]:
    """The environment of a worker process (or of the launcher that forks them)."""
    return {**os.environ, **WORKER_ENVIRONMENT, "FORKLIFT_COSIM_CAMPAIGN_PARENT": str(os.getpid())}


class LauncherGone(Exception):
    """The launcher (campaign/launcher.py) ended or did not answer: the run starts a process of its own instead."""


def _start_worker(task: RunTask, log_path: Path, launcher):
    """The run's worker process: forked by the launcher when there is one, else `python -c`."""
    if launcher is not None:
        try:
            return launcher.start(task, log_path)
        except LauncherGone:
            pass
    with open(log_path, "wb") as log:
        process = subprocess.Popen([sys.executable, "-c", WORKER_COMMAND], stdin=subprocess.PIPE, stdout=log,
                                   stderr=subprocess.STDOUT, env=worker_environment(), start_new_session=True)
    stdin = process.stdin
    assert stdin is not None  # stdin=PIPE
    try:
        stdin.write(pickle.dumps(task))
        stdin.close()
    except BrokenPipeError:
        pass
    return process


def execute_run(task: RunTask, launcher=None) -> dict | None:
    """Run one task in a worker process of its own; its record, or None when the campaign stopped it.

    launcher: a campaign.launcher.Launcher that forks the worker (run_local's), or None: a fresh
    `python -c` process. A worker that crashes, exits badly or overruns its timeout is recorded as
    "crashed" or "failed" with what its log says; the campaign goes on. Called locally from a
    thread, or inside a Dask task.
    """
    run_dir = Path(task.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    metrics_path = run_dir / "metrics.json"
    metrics_path.unlink(missing_ok=True)
    log_path = run_dir / "worker.log"
    started = time.perf_counter()
    if campaign_stopping.is_set():  # the campaign is stopping: no new run
        return None
    process = _start_worker(task, log_path, launcher)
    with _live_lock:
        live_workers[process.pid] = process
    if campaign_stopping.is_set():  # it began to stop while this worker started: stop_workers did not see it
        process.terminate()
    lost, timed_out = "", False
    try:
        try:
            code = process.wait(timeout=task.timeout)
        except subprocess.TimeoutExpired:
            timed_out = True
            process.kill()
            code = process.wait()
    except LauncherGone as gone:
        code, lost = 1, f"lost: the campaign's launcher process ended first{f' ({gone})' if str(gone) else ''}"
    finally:
        with _live_lock:
            live_workers.pop(process.pid, None)
    wall = time.perf_counter() - started
    if log_path.exists() and log_path.stat().st_size == 0:
        log_path.unlink()
    if campaign_stopping.is_set() and code != 0:
        return None
    if timed_out:
        record = run_record(task, "failed", f"timed out after {task.timeout:g} s of wall time (killed)",
                         wall_time=wall, sim_time=0.0, metrics={"status": "failed"}, warnings=[])
    elif code == 0 and (written := read_record(metrics_path)) is not None:
        return written
    elif code == ExitCode.INTERRUPTED:
        return None
    else:
        how = (lost if lost
               else f"killed by {signal.Signals(-code).name}" if code < 0 and -code in signal.valid_signals()
               else f"exited with code {code}")
        tail = _log_tail(log_path)
        error = f"worker process {how}" + (f" (worker.log ends:\n{tail})" if tail else "")
        record = run_record(task, "crashed", error, wall_time=wall, sim_time=0.0, metrics={"status": "crashed"},
                         warnings=[])
    write_json_atomic(metrics_path, record)
    return record


def stop_workers() -> None:
    """Terminate the worker processes this process started (by their pids)."""
    campaign_stopping.set()
    with _live_lock:
        processes = list(live_workers.values())
    for process in processes:
        try:
            process.terminate()
        except ProcessLookupError:
            pass
