"""The launcher: one process per local campaign that has imported what a run needs (numpy, scipy,
fmpy, the engine) and forks each run's worker process from there.

A worker started as `python -c ...worker_main()` spends about half of a short run importing
(0.56 s of ~1.2 s); a forked one starts with those modules loaded. Each run is still a process of
its own (its own FMUs, its own crash, its own exit through the interpreter's normal shutdown), so
a crash costs only its run. The launcher holds no FMU and runs no thread, so forking it is safe.

Protocol (length-prefixed pickles): the campaign sends (request id, RunTask, log path) on the
launcher's stdin; the launcher answers ("ready", pid) once, ("started", request id, pid) per run
and ("exited", pid, exit code) when it reaps a worker (negative: killed by that signal).
"""

from __future__ import annotations

import atexit
import importlib
import os
import pickle
import select
import signal
import struct
import subprocess
import sys
import threading
from pathlib import Path

from forklift_cosim.orchestration.campaign.worker import LauncherGone, become_worker, run_task
from forklift_cosim.orchestration.engine.exit_codes import ExitCode

LAUNCHER_COMMAND = "from forklift_cosim.orchestration.campaign.launcher import launcher_main; launcher_main()"
# What every run imports, so that a forked worker has it already (measured: 0.41 s of CPU).
PRELOAD = ("numpy", "scipy.linalg", "scipy.interpolate", "fmpy.fmi2", "forklift_cosim.orchestration.forklift.app",
           "forklift_cosim.orchestration.engine.recorder", "forklift_cosim.controllers.path_lqr")
READY_TIMEOUT_S = 60.0  # the launcher's imports; a launcher not ready by then is not used
START_TIMEOUT_S = 30.0  # a fork it does not report by then: the launcher is taken for gone
_HEADER = struct.Struct("<I")


def _send(fd: int, message) -> None:
    data = pickle.dumps(message)
    view = memoryview(_HEADER.pack(len(data)) + data)
    while view:
        view = view[os.write(fd, view):]


def _read_exactly(fd: int, size: int) -> bytes | None:
    chunks, left = [], size
    while left:
        chunk = os.read(fd, left)
        if not chunk:
            return None
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def _receive(fd: int):
    """The next message, or None at the end of the stream."""
    header = _read_exactly(fd, _HEADER.size)
    if header is None:
        return None
    data = _read_exactly(fd, _HEADER.unpack(header)[0])
    return None if data is None else pickle.loads(data)


# --- the launcher process ---------------------------------------------------------------------------

def launcher_main() -> None:
    """Entry of the launcher process: preload, then fork a worker per request until stdin closes and
    every worker has exited."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the campaign's to handle
    # The campaign's death ends the launcher and its workers: seen below as the end of the requests
    # or a new parent. (Not PR_SET_PDEATHSIG: it fires when the *thread* that started the launcher
    # ends, and a campaign may run in a thread while another campaign of its process shares it.)
    parent = int(os.environ.get("FORKLIFT_COSIM_CAMPAIGN_PARENT", "0")) or os.getppid()
    if os.getppid() != parent:
        sys.exit(ExitCode.INTERRUPTED)
    requests, replies = os.dup(0), os.dup(1)  # the protocol's; fds 0 and 1 become /dev/null
    null = os.open(os.devnull, os.O_RDWR)
    os.dup2(null, 0)
    os.dup2(null, 1)
    os.close(null)
    for name in PRELOAD:
        importlib.import_module(name)
    wake_read, wake_write = os.pipe()  # SIGCHLD wakes the select below
    os.set_blocking(wake_read, False)
    os.set_blocking(wake_write, False)
    signal.signal(signal.SIGCHLD, lambda signum, frame: None)
    signal.set_wakeup_fd(wake_write)
    _send(replies, ("ready", os.getpid()))
    children: set[int] = set()
    me = os.getpid()
    accepting = True
    while accepting or children:
        readable, _, _ = select.select([requests, wake_read] if accepting else [wake_read], [], [], 1.0)
        if os.getppid() != parent:  # the campaign died: so do its runs
            for child in children:
                try:
                    os.kill(child, signal.SIGTERM)
                except ProcessLookupError:
                    pass
            sys.exit(ExitCode.INTERRUPTED)
        if wake_read in readable:
            while True:
                try:
                    if not os.read(wake_read, 512):
                        break
                except BlockingIOError:
                    break
        if requests in readable:
            message = _receive(requests)
            if message is None:
                accepting = False
            else:
                request_id, task, log_path = message
                sys.stdout.flush()
                sys.stderr.flush()
                try:
                    pid = os.fork()
                except OSError:  # no process to be had (a pids limit, memory): that run starts its own
                    _send(replies, ("failed", request_id))
                    continue
                if pid == 0:  # the worker: never returns here
                    for fd in (requests, replies, wake_read, wake_write):
                        os.close(fd)
                    _forked_worker(task, log_path, parent=me)
                children.add(pid)
                _send(replies, ("started", request_id, pid))
        while children:
            pid, status = os.waitpid(-1, os.WNOHANG)
            if pid == 0:
                break
            children.discard(pid)
            _send(replies, ("exited", pid, os.waitstatus_to_exitcode(status)))


def _forked_worker(task, log_path: str, parent: int) -> None:
    """The forked worker: its own session and log (stdout and stderr), then the run. It ends by
    SystemExit, which unwinds out of launcher_main, so the interpreter shuts down as after
    worker_main: the same exit path for the FMUs."""
    signal.set_wakeup_fd(-1)
    signal.signal(signal.SIGCHLD, signal.SIG_DFL)
    os.setsid()
    log = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(log, 1)
    os.dup2(log, 2)
    os.close(log)
    become_worker(parent)
    run_task(task)
    sys.exit(0)


# --- the campaign's side ------------------------------------------------------------------------------

class ForkedWorker:
    """A worker forked by the launcher, with the part of subprocess.Popen's interface execute_run uses."""

    def __init__(self, launcher: "Launcher", pid: int):
        self.launcher = launcher
        self.pid = pid

    def wait(self, timeout: float | None = None) -> int:
        code = self.launcher._wait_exit(self.pid, timeout)
        if code is None:
            raise subprocess.TimeoutExpired(f"worker {self.pid}", timeout or 0.0)
        return code

    def _signal(self, signum: int) -> None:
        if self.launcher._exit_code(self.pid) is None:
            try:
                os.kill(self.pid, signum)
            except ProcessLookupError:
                pass

    def terminate(self) -> None:
        self._signal(signal.SIGTERM)

    def kill(self) -> None:
        self._signal(signal.SIGKILL)


class Launcher:
    """The launcher process of one local campaign (launcher_main), started by start_launcher()."""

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
        self._gone = False
        self.broken = ""  # why the reply reader stopped, when it was not the launcher's end
        threading.Thread(target=self._read_replies, name="campaign-launcher", daemon=True).start()

    def _read_replies(self) -> None:
        try:
            while (message := _receive(self._replies)) is not None:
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
                self._gone = True
                self._changed.notify_all()

    def wait_ready(self, timeout: float = READY_TIMEOUT_S) -> bool:
        with self._changed:
            self._changed.wait_for(lambda: self._ready or self._gone, timeout)
            return self._ready and not self._gone

    def start(self, task, log_path: Path) -> ForkedWorker:
        """Fork a worker for task; LauncherGone when the launcher cannot."""
        with self._changed:
            if self._gone:
                raise LauncherGone(self.broken)
            request = self._next_request
            self._next_request += 1
            try:
                _send(self._requests, (request, task, str(log_path)))
            except OSError:
                raise LauncherGone from None
            if not self._changed.wait_for(lambda: request in self._started or self._gone, START_TIMEOUT_S):
                self._gone = True  # it stopped answering: no run waits on it again
                raise LauncherGone
            pid = self._started.pop(request, None)
            if pid is None:  # gone, or it could not fork this one
                raise LauncherGone
            self.started += 1
            return ForkedWorker(self, pid)

    def _exit_code(self, pid: int) -> int | None:
        with self._lock:
            return self._exits.get(pid)

    def _wait_exit(self, pid: int, timeout: float | None) -> int | None:
        """The worker's exit code; None on timeout; LauncherGone when the launcher ended first (its
        workers follow it, by PR_SET_PDEATHSIG, and nobody is left to tell their codes)."""
        with self._changed:
            self._changed.wait_for(lambda: pid in self._exits or self._gone, timeout)
            if pid in self._exits:
                return self._exits[pid]
            if self._gone:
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


_shared: tuple[tuple, Launcher | None] | None = None
_shared_lock = threading.Lock()


def shared_launcher(environment: dict[str, str], fmu_dir: str | Path) -> Launcher | None:
    """This process's launcher, kept from one local campaign to the next (a test session runs many;
    the command line runs one): a new one when the environment, sys.path or the FMUs' sources
    (fmu_dir/SOURCE_DIGEST) changed, or when the last one ended. None: runs start `python -c`."""
    global _shared
    digest = Path(fmu_dir) / "SOURCE_DIGEST"
    # forked workers inherit the launcher's working directory: a new one where that changed
    key = (tuple(sorted(environment.items())), tuple(sys.path), os.getcwd(),
           digest.read_text() if digest.exists() else "")
    with _shared_lock:
        if _shared is not None and _shared[0] == key and (_shared[1] is None or not _shared[1]._gone):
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
