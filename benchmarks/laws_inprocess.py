"""Cost of one step() of the inner-loop laws as plain Python objects, printed as JSON.

Each law runs CALLS steps on varying inputs, timed in blocks of BLOCK calls; the figure is the
median over blocks of the per-call time (loop overhead included, ~0.03 us), in microseconds.

    .venv/bin/python benchmarks/laws_inprocess.py
"""

from __future__ import annotations

import json
import math
import platform
import statistics
import time

from forklift_cosim.controllers.current_loop import CurrentLoop
from forklift_cosim.controllers.fork_loop import ForkLoop
from forklift_cosim.controllers.pid import PID
from forklift_cosim.plant.params import PlantParams

CALLS = 100_000
BLOCK = 1_000


def _median_us_per_call(step, inputs) -> float:
    per_call = []
    for start in range(0, CALLS, BLOCK):
        block = inputs[start:start + BLOCK]
        t0 = time.perf_counter_ns()
        for args in block:
            step(*args)
        per_call.append((time.perf_counter_ns() - t0) / len(block) / 1000.0)
    return statistics.median(per_call)


def main() -> None:
    params = PlantParams()
    phases = [0.001 * k for k in range(CALLS)]
    pid = PID(kp=2.0, ki=5.0, kd=0.05, u_min=-50.0, u_max=50.0)  # speed loop at 100 Hz
    pid_inputs = [(1.5, 1.5 + 0.3 * math.sin(7 * t), 0.2, 0.01) for t in phases]
    current = CurrentLoop.for_drive_motor(params)  # 10 kHz; bus sags with load
    current_inputs = [(80.0 * math.sin(t), 78.0 * math.sin(t - 0.02), 150.0, 48.0 - 2.0 * abs(math.sin(t)), 1e-4)
                      for t in phases]
    fork = ForkLoop(params)  # 100 Hz; payload changes now and then
    fork_inputs = [(1.0 + 0.8 * math.sin(t), 1.0 + 0.78 * math.sin(t - 0.05), 1500.0 if (t // 10) % 2 else 0.0, 0.01)
                   for t in phases]
    figures = {
        "pid_step_us": _median_us_per_call(pid.step, pid_inputs),
        "current_loop_step_us": _median_us_per_call(current.step, current_inputs),
        "fork_loop_step_us": _median_us_per_call(fork.step, fork_inputs),
        "calls": CALLS,
        "block": BLOCK,
        "python": platform.python_version(),
    }
    print(json.dumps({key: round(v, 3) if isinstance(v, float) else v for key, v in figures.items()}))


if __name__ == "__main__":
    main()
