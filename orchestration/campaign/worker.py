"""The worker process's side of execution: one run in a process of its own, its record written to
runs/<id>/metrics.json (results.py). It is started as `python -c ...worker_main()` with a pickled
RunTask on stdin, or forked by the launcher (launcher.py), which calls become_worker and run_task.

The campaign's side (supervisor.py) starts, waits for and stops these processes; the two share only
protocol.py and results.py.
"""

from __future__ import annotations

import json
import os
import pickle
import signal
import sys
import time
from pathlib import Path

from forklift_cosim.orchestration.campaign.protocol import RunTask, campaign_parent
from forklift_cosim.orchestration.campaign.results import (RECORD_FILE, TRACE_FILE, Record, failed_record,
                                                           run_record, write_json_atomic)
from forklift_cosim.orchestration.engine.exit_codes import ExitCode
from forklift_cosim.orchestration.engine.system import BadInput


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
    become_worker(campaign_parent())
    run_task(pickle.load(sys.stdin.buffer))


def become_worker(parent: int) -> None:
    """This process becomes a worker of the campaign `parent` (its pid; 0: not known)."""
    import faulthandler

    faulthandler.enable()  # a crash in native code leaves a Python traceback in worker.log
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the campaign's to handle; it stops us by SIGTERM
    _die_with_parent()
    if parent and os.getppid() != parent:
        sys.exit(ExitCode.INTERRUPTED)  # the parent died before we could follow it


def run_task(task: RunTask) -> None:
    """One run in this (worker) process: its record to metrics.json, or exit INTERRUPTED when stopped."""
    from forklift_cosim.orchestration.engine import signals
    from forklift_cosim.orchestration.engine.simulators import FmuArchive
    from forklift_cosim.orchestration.forklift.app import run_system

    run_dir = Path(task.run_dir)
    metadata = {"campaign": task.campaign, "run_id": task.run_id, "run_hash": task.hash,
                "scenario": task.scenario, "seed": str(task.seed), "settings": json.dumps(task.labels, default=str)}
    started = time.perf_counter()
    record: Record
    try:
        with signals.installed((signal.SIGTERM,)):  # the campaign stops us by SIGTERM: finish the trace first
            result = run_system(task.system, trace_path=run_dir / TRACE_FILE, fmu_dir=Path(task.fmu_dir),
                                progress=False, build=False, metadata=metadata,
                                warn=lambda message: print(f"warning: {message}", file=sys.stderr))
        metrics = dict(result.metrics)
        metrics.setdefault("status", result.status)
        record = run_record(task, result.status, result.error, wall_time=time.perf_counter() - started,
                            sim_time=result.sim_time, metrics=metrics, warnings=result.warnings)
    except BadInput as error:  # a value the FMU rejects at initialization fails this run only
        record = failed_record(task, "failed", str(error), time.perf_counter() - started)
    finally:
        FmuArchive.clear_cache()
    if record["status"] == "interrupted":
        sys.exit(ExitCode.INTERRUPTED)
    write_json_atomic(run_dir / RECORD_FILE, record)
