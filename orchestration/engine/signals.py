"""Ctrl-C (SIGINT) and SIGTERM end a run cleanly at any moment.

The FMUs run Python code in this process (pythonfmu), so a KeyboardInterrupt raised by Python's
default handler can land inside an FMU's own code and turn into a fake "FMU fatal error", or
leave an instance half-freed. Instead, while `install()` is in force:

- outside `deferred()` blocks a signal raises KeyboardInterrupt at once (loading, checking), and
  is noted as well, in case the raise lands in a finalizer, which swallows it (and, noted, its
  "Exception ignored" traceback is not printed);
- inside them (every FMI call: instantiation, the master's loop, termination) it is only noted;
  the master looks at `PENDING` between ticks and stops there, as "interrupted", and a
  `deferred()` block that ends with a signal noted raises KeyboardInterrupt on leaving.

So an interrupted run always finishes its observers (a complete trace with status
"interrupted"), terminates its FMUs and, on exit, removes its unpacked FMUs. The command line
exits 130 for both signals (README, "Exit codes").
"""

from __future__ import annotations

import ctypes
import signal
import sys
import threading
from contextlib import contextmanager
from types import FrameType
from typing import Iterator, Sequence

HANDLED = (signal.SIGINT, signal.SIGTERM)
PENDING: list[int | None] = [None]  # the signal noted inside a deferred block; the master reads PENDING[0]
STOP = ctypes.c_int32(0)  # the same, for the compiled master loop (engine/compiled.py): non-zero while one is noted
_depth = [0]


def _handler(signum: int, frame: FrameType | None) -> None:
    # Noted even when raised: Python runs the handler wherever the main thread is, a finalizer
    # included, and a KeyboardInterrupt raised in a __del__ is printed as unraisable and lost
    # (measured under 3.13: a ZipFile.__del__ during loading, and the run went on to "ok").
    # The note makes the run that follows stop at its first tick, as "interrupted".
    PENDING[0] = signum
    STOP.value = 1
    if _depth[0] == 0:
        raise KeyboardInterrupt(signal.Signals(signum).name)


def take() -> int | None:
    """The pending signal, cleared: whoever acts on it takes it."""
    signum, PENDING[0] = PENDING[0], None
    STOP.value = 0
    return signum


@contextmanager
def deferred() -> Iterator[None]:
    """Note SIGINT/SIGTERM instead of raising inside this block; raise on leaving it if one came."""
    _depth[0] += 1
    try:
        yield
    finally:
        _depth[0] -= 1
        signum = take() if _depth[0] == 0 else None
        if signum is not None:
            raise KeyboardInterrupt(signal.Signals(signum).name)


@contextmanager
def installed(signals: Sequence[signal.Signals] = HANDLED) -> Iterator[None]:
    """Handle `signals` as above for the duration of the block (main thread only; elsewhere a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {signum: signal.signal(signum, _handler) for signum in signals}
    previous_hook = sys.unraisablehook

    def unraisable(failure: "sys.UnraisableHookArgs") -> None:
        # _handler's KeyboardInterrupt, raised in a finalizer and swallowed there: it is noted (PENDING),
        # and the run stops at its next tick; a user sees no traceback of it
        if not (isinstance(failure.exc_value, KeyboardInterrupt) and PENDING[0] is not None):
            previous_hook(failure)

    sys.unraisablehook = unraisable
    PENDING[0] = None
    STOP.value = 0
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        sys.unraisablehook = previous_hook
        take()  # a signal raised (and acted on) outside a deferred block is still noted
