"""The launcher process: one per local campaign, it imports what a run needs (numpy, scipy, fmpy,
the engine) and forks each run's worker process from there.

A worker started as `python -c ...worker_main()` spends about half of a short run importing
(0.56 s of ~1.2 s); a forked one starts with those modules loaded. Each run is still a process of
its own (its own FMUs, its own crash, its own exit through the interpreter's normal shutdown), so
a crash costs only its run. The launcher holds no FMU and runs no thread, so forking it is safe.

This is the worker processes' side; the campaign's side of the launcher (starting it, asking it for
workers, reading its replies) is supervisor.Launcher. Protocol (protocol.send/receive): the
campaign sends (request id, RunTask, log path) on the launcher's stdin; the launcher answers
("ready", pid) once, ("started", request id, pid) per run (("failed", request id) when it cannot
fork) and ("exited", pid, exit code) when it reaps a worker (negative: killed by that signal).
"""

from __future__ import annotations

import gc
import importlib
import os
import select
import signal
import sys

from forklift_cosim.orchestration.campaign.protocol import RunTask, campaign_parent, receive, send
from forklift_cosim.orchestration.campaign.worker import become_worker, run_task
from forklift_cosim.orchestration.engine.exit_codes import ExitCode

# What every run imports, so that a forked worker has it already (measured: 0.41 s of CPU).
PRELOAD = ("numpy", "scipy.linalg", "scipy.interpolate", "fmpy.fmi2", "forklift_cosim.orchestration.forklift.app",
           "forklift_cosim.orchestration.engine.recorder", "forklift_cosim.controllers.path_lqr")


def launcher_main() -> None:
    """Entry of the launcher process: preload, then fork a worker per request until stdin closes and
    every worker has exited."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the campaign's to handle
    # The campaign's death ends the launcher and its workers: seen below as the end of the requests
    # or a new parent. (Not PR_SET_PDEATHSIG: it fires when the *thread* that started the launcher
    # ends, and a campaign may run in a thread while another campaign of its process shares it.)
    parent = campaign_parent() or os.getppid()
    if os.getppid() != parent:
        sys.exit(ExitCode.INTERRUPTED)
    requests, replies = os.dup(0), os.dup(1)  # the protocol's; fds 0 and 1 become /dev/null
    null = os.open(os.devnull, os.O_RDWR)
    os.dup2(null, 0)
    os.dup2(null, 1)
    os.close(null)
    for name in PRELOAD:
        importlib.import_module(name)
    # What the preload made, moved out of the collector's reach: a forked worker's collections no
    # longer walk (and so copy, page by page) the launcher's objects. A short run's worker: 0.34 ->
    # 0.21 s of CPU, the same metrics (benchmarks/launcher_fork.py); the FMUs' objects are the
    # worker's own, collected as before.
    gc.freeze()
    wake_read, wake_write = os.pipe()  # SIGCHLD wakes the select below
    os.set_blocking(wake_read, False)
    os.set_blocking(wake_write, False)
    signal.signal(signal.SIGCHLD, lambda signum, frame: None)
    signal.set_wakeup_fd(wake_write)
    send(replies, ("ready", os.getpid()))
    _serve(requests, replies, (wake_read, wake_write), parent)


def _serve(requests: int, replies: int, wake: tuple[int, int], parent: int) -> None:
    """Fork a worker per request and report each one's exit, until the requests end and no worker is left."""
    wake_read = wake[0]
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
            message = receive(requests)
            if message is None:
                accepting = False
            else:
                request_id, task, log_path = message
                sys.stdout.flush()
                sys.stderr.flush()
                try:
                    pid = os.fork()
                except OSError:  # no process to be had (a pids limit, memory): that run starts its own
                    send(replies, ("failed", request_id))
                    continue
                if pid == 0:  # the worker: never returns here
                    for fd in (requests, replies, *wake):
                        os.close(fd)
                    _forked_worker(task, log_path, parent=me)
                children.add(pid)
                send(replies, ("started", request_id, pid))
        while children:
            pid, status = os.waitpid(-1, os.WNOHANG)
            if pid == 0:
                break
            children.discard(pid)
            send(replies, ("exited", pid, os.waitstatus_to_exitcode(status)))


def _forked_worker(task: RunTask, log_path: str, parent: int) -> None:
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
