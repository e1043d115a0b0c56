"""The campaign's side of execution: it starts each run's worker process (forked by the launcher,
or `python -c ...worker_main()`), waits for it, stops it, and records what became of a run that
left no record of its own (crashed, timed out, lost with the launcher).

The worker processes' side is worker.py and launcher.py; this module imports neither: it names
them only in the commands it starts (WORKER_COMMAND, LAUNCHER_COMMAND). Both sides share
protocol.py (the task, the launcher's messages) and results.py (the records).
"""

from __future__ import annotations

import atexit
import os
import pickle
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Protocol

from forklift_cosim.orchestration.campaign.protocol import (PARENT_VARIABLE, WORKER_ENVIRONMENT, RunTask, receive,
                                                            send)
from forklift_cosim.orchestration.campaign.results import (LOG_FILE, RECORD_FILE, Record, failed_record,
                                                           read_record, write_json_atomic)
from forklift_cosim.orchestration.engine.exit_codes import ExitCode

WORKER_COMMAND = "from forklift_cosim.orchestration.campaign.worker import worker_main; worker_main()"
LAUNCHER_COMMAND = "from forklift_cosim.orchestration.campaign.launcher import launcher_main; launcher_main()"
READY_TIMEOUT_S = 60.0  # the launcher's imports; a launcher not ready by then is not used
START_TIMEOUT_S = 30.0  # a fork it does not report by then: the launcher is taken for gone


class LauncherGone(Exception):
    """The launcher ended or did not answer: the run starts a process of its own instead."""


class WorkerProcess(Protocol):
    """What execute_run needs of a worker process: subprocess.Popen's, or a ForkedWorker's."""

    pid: int

    def wait(self, timeout: float | None = None) -> int: ...

    def terminate(self) -> None: ...

    def kill(self) -> None: ...


# Not passed on: pytest names the test it runs in PYTEST_CURRENT_TEST, which bears on no run; in the
# shared launcher's key (the environment) it gave every test of a session a launcher of its own
# (about 1 s of CPU each).
NOT_PASSED_ON = ("PYTEST_CURRENT_TEST",)


def worker_environment() -> dict[str, str]:
    """The environment of a worker process (or of the launcher that forks them)."""
    inherited = {name: value for name, value in os.environ.items() if name not in NOT_PASSED_ON}
    return {**inherited, **WORKER_ENVIRONMENT, PARENT_VARIABLE: str(os.getpid())}


# --- the launcher, from the campaign's side ---------------------------------------------------------

class ForkedWorker:
    """A worker forked by the launcher, with the part of subprocess.Popen's interface execute_run uses."""

    def __init__(self, launcher: Launcher, pid: int):
        self.launcher = launcher
        self.pid = pid

    def wait(self, timeout: float | None = None) -> int:
        code = self.launcher.wait_exit(self.pid, timeout)
        if code is None:
            raise subprocess.TimeoutExpired(f"worker {self.pid}", timeout or 0.0)
        return code

    def _signal(self, signum: int) -> None:
        if self.launcher.exit_code(self.pid) is None:
            try:
                os.kill(self.pid, signum)
            except ProcessLookupError:
                pass

    def terminate(self) -> None:
        self._signal(signal.SIGTERM)

    def kill(self) -> None:
        self._signal(signal.SIGKILL)


class Launcher:
    """The launcher process of one local campaign (launcher.launcher_main), started by start_launcher()."""

    def __init__(self, environment: dict[str, str]):
        self.process = subprocess.Popen([sys.executable, "-c", LAUNCHER_COMMAND], stdin=subprocess.PIPE,
                                        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=environment,
                                        start_new_session=True)
        assert self.process.stdin is not None and self.process.stdout is not None  # PIPE
        self._requests = self.process.stdin.fileno()
        self._replies = self.process.stdout.fileno()
        self._lock = threading.Lock()
        self._changed = threading.Condition(self._lock)
        self._next_request = 0
        self.started = 0  # workers forked
        self._started: dict[int, int | None] = {}  # request id -> pid (None: it could not fork one)
        self._exits: dict[int, int] = {}  # pid -> exit code
        self._ready = False
        self.gone = False
        self.broken = ""  # why the reply reader stopped, when it was not the launcher's end
        threading.Thread(target=self._read_replies, name="campaign-launcher", daemon=True).start()

    def _read_replies(self) -> None:
        try:
            while (message := receive(self._replies)) is not None:
                with self._changed:
                    if message[0] == "ready":
                        self._ready = True
                    elif message[0] == "started":
                        self._started[message[1]] = message[2]
                        # a pid the system gives again: its earlier worker's exit came before this
                        self._exits.pop(message[2], None)
                    elif message[0] == "failed":
                        self._started[message[1]] = None
                    elif message[0] == "exited":
                        self._exits[message[1]] = message[2]
                    self._changed.notify_all()
        except (OSError, EOFError, pickle.UnpicklingError):  # the launcher ended mid-message
            pass
        except Exception as error:  # a reply this reader did not expect: said by every run it costs
            self.broken = f"its replies could not be read: {type(error).__name__}: {error}"
        finally:
            with self._changed:
                self.gone = True
                self._changed.notify_all()

    def wait_ready(self, timeout: float = READY_TIMEOUT_S) -> bool:
        with self._changed:
            self._changed.wait_for(lambda: self._ready or self.gone, timeout)
            return self._ready and not self.gone

    def start(self, task: RunTask, log_path: Path) -> ForkedWorker:
        """Fork a worker for task; LauncherGone when the launcher cannot."""
        with self._changed:
            if self.gone:
                raise LauncherGone(self.broken)
            request = self._next_request
            self._next_request += 1
            try:
                send(self._requests, (request, task, str(log_path)))
            except OSError:
                raise LauncherGone from None
            if not self._changed.wait_for(lambda: request in self._started or self.gone, START_TIMEOUT_S):
                self.gone = True  # it stopped answering: no run waits on it again
                raise LauncherGone
            pid = self._started.pop(request, None)
            if pid is None:  # gone, or it could not fork this one
                raise LauncherGone
            self.started += 1
            return ForkedWorker(self, pid)

    def exit_code(self, pid: int) -> int | None:
        """A forked worker's exit code, None while it runs."""
        with self._lock:
            return self._exits.get(pid)

    def wait_exit(self, pid: int, timeout: float | None) -> int | None:
        """The worker's exit code; None on timeout; LauncherGone when the launcher ended first (its
        workers follow it, and nobody is left to tell their codes)."""
        with self._changed:
            self._changed.wait_for(lambda: pid in self._exits or self.gone, timeout)
            if pid in self._exits:
                return self._exits[pid]
            if self.gone:
                raise LauncherGone(self.broken)
            return None

    def close(self) -> None:
        """Close the requests; the launcher exits once its workers have."""
        try:
            self.process.stdin.close()  # type: ignore[union-attr]
        except OSError:
            pass
        try:
            self.process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        self.process.stdout.close()  # type: ignore[union-attr]


def start_launcher(environment: dict[str, str]) -> Launcher | None:
    """A ready launcher, or None (not on this platform, or it did not start): then each run starts
    a process of its own."""
    if not hasattr(os, "fork") or not sys.platform.startswith("linux"):
        return None
    try:
        launcher = Launcher(environment)
    except OSError:  # no process to be had: each run tries its own
        return None
    if launcher.wait_ready():
        return launcher
    launcher.close()
    return None


_shared: tuple[tuple[object, ...], Launcher | None] | None = None
_shared_lock = threading.Lock()


def shared_launcher(environment: dict[str, str], fmu_dir: str | Path) -> Launcher | None:
    """This process's launcher, kept from one local campaign to the next (a test session runs many;
    the command line runs one): a new one when the environment, the working directory or the FMUs'
    sources (fmu_dir/SOURCE_DIGEST) changed, or when the last one ended. None: runs start `python -c`.

    Not this process's sys.path: the launcher (`python -c`, like a worker of its own) gets its path
    from the environment and its working directory, and a Python FMU run in this process adds its
    resources to this one's, which gave the next campaign a new launcher (about 1 s of CPU)."""
    global _shared
    digest = Path(fmu_dir) / "SOURCE_DIGEST"
    # forked workers inherit the launcher's working directory: a new one where that changed
    key = (tuple(sorted(environment.items())), os.getcwd(), digest.read_text() if digest.exists() else "")
    with _shared_lock:
        if _shared is not None and _shared[0] == key and (_shared[1] is None or not _shared[1].gone):
            return _shared[1]
        if _shared is None:
            atexit.register(_close_shared)
        elif _shared[1] is not None:
            _shared[1].close()  # settings changed, or it ended (then this reaps it)
        _shared = (key, start_launcher(environment))
        return _shared[1]


def _close_shared() -> None:
    global _shared
    with _shared_lock:
        if _shared is not None and _shared[1] is not None:
            _shared[1].close()
        _shared = None


# --- one run's worker process -------------------------------------------------------------------------

live_workers: dict[int, WorkerProcess] = {}  # worker processes this process started, by pid
_live_lock = threading.Lock()
campaign_stopping = threading.Event()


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


def _start_worker(task: RunTask, log_path: Path, launcher: Launcher | None) -> WorkerProcess:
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


def _wait(process: WorkerProcess, timeout: float | None) -> tuple[int, bool, str]:
    """(exit code, timed out, why it was lost): the worker waited for, killed when it overruns."""
    try:
        try:
            return process.wait(timeout=timeout), False, ""
        except subprocess.TimeoutExpired:
            process.kill()
            return process.wait(), True, ""
    except LauncherGone as gone:
        return 1, False, f"lost: the campaign's launcher process ended first{f' ({gone})' if str(gone) else ''}"


def execute_run(task: RunTask, launcher: Launcher | None = None) -> Record | None:
    """Run one task in a worker process of its own; its record, or None when the campaign stopped it.

    launcher: a Launcher that forks the worker (run_local's), or None: a fresh `python -c` process.
    A worker that crashes, exits badly or overruns its timeout is recorded as "crashed" or "failed"
    with what its log says; the campaign goes on. Called locally from a thread, or inside a Dask task.
    """
    run_dir = Path(task.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    metrics_path = run_dir / RECORD_FILE
    metrics_path.unlink(missing_ok=True)
    log_path = run_dir / LOG_FILE
    started = time.perf_counter()
    if campaign_stopping.is_set():  # the campaign is stopping: no new run
        return None
    process = _start_worker(task, log_path, launcher)
    with _live_lock:
        live_workers[process.pid] = process
    if campaign_stopping.is_set():  # it began to stop while this worker started: stop_workers did not see it
        process.terminate()
    try:
        code, timed_out, lost = _wait(process, task.timeout)
    finally:
        with _live_lock:
            live_workers.pop(process.pid, None)
    wall = time.perf_counter() - started
    if log_path.exists() and log_path.stat().st_size == 0:
        log_path.unlink()
    if campaign_stopping.is_set() and code != 0:
        return None
    if timed_out:
        record = failed_record(task, "failed", f"timed out after {task.timeout:g} s of wall time (killed)", wall)
    elif code == 0 and (written := read_record(metrics_path)) is not None:
        return written
    elif code == ExitCode.INTERRUPTED:
        return None
    else:
        how = (lost if lost
               else f"killed by {signal.Signals(-code).name}" if code < 0 and -code in signal.valid_signals()
               else f"exited with code {code}")
        tail = _log_tail(log_path)
        record = failed_record(task, "crashed", f"worker process {how}" + (f" (worker.log ends:\n{tail})" if tail
                                                                           else ""), wall)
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
