"""A progress bar on stderr for runs that take more than a couple of seconds of wall time."""

from __future__ import annotations

import sys
import time
from typing import Sequence, TextIO

from forklift_cosim.orchestration.engine.observer import Observer, RunInfo


class ProgressBar(Observer):
    """Shows simulated time, the real-time factor and the ETA; silent for short runs."""

    def __init__(self, stream: TextIO | None = None, delay: float = 2.0, width: int = 30):
        self.stream = stream or sys.stderr
        self.delay = delay  # s of wall time before the bar first shows
        self.width = width
        self._shown = False

    def subscriptions(self, run: RunInfo) -> dict[int, int]:
        # the slowest component is called rarely enough to cost nothing
        slowest = max(range(len(run.components)), key=lambda i: run.components[i].period_ns)
        period = run.components[slowest].period_ns
        self._stop = run.stop_time_ns
        return {slowest: max(1, round(0.1e9 / period))}

    def start(self, run: RunInfo) -> None:
        self._started = time.perf_counter()
        self._last = 0.0

    def on_step(self, component: int, t_ns: int, inputs: Sequence[float], outputs: Sequence[float]) -> None:
        now = time.perf_counter()
        elapsed = now - self._started
        if elapsed < self.delay or now - self._last < 0.25:
            return
        self._last = now
        fraction = min(1.0, t_ns / self._stop)
        eta = elapsed * (1 - fraction) / fraction if fraction > 0 else float("inf")
        filled = int(self.width * fraction)
        line = (f"\r[{'#' * filled}{'.' * (self.width - filled)}] {100 * fraction:5.1f}%  "
                f"t={t_ns * 1e-9:7.2f} s  {t_ns * 1e-9 / elapsed:5.1f}x real time  ETA {eta:5.1f} s")
        if self.stream.isatty():
            self.stream.write(line)
        elif int(10 * fraction) > int(10 * getattr(self, "_printed", 0.0)):
            self.stream.write(line.lstrip("\r") + "\n")
            self._printed = fraction
        self.stream.flush()
        self._shown = True

    def finish(self, status: str) -> None:
        if self._shown and self.stream.isatty():
            self.stream.write("\n")
            self.stream.flush()
