"""Cost of the path LQR: offline schedule design, online PathLQRTracker.step() and Path.project(), as JSON.

- design: GainSchedule on the default grid (9 signed speeds x 4 payloads = 36 DARE solves), best of
  REPEATS, for the kinematic and the dynamic design model; tracker construction includes the path.
- step / projection: the inputs of a closed-loop run on s_curve (rear-steer kinematics, steer and
  speed lags) are replayed; the figure is the median over blocks of BLOCK calls of the per-call
  time, in microseconds.

    .venv/bin/python benchmarks/lqr.py
"""

from __future__ import annotations

import json
import platform
import statistics
import time

from forklift_cosim.controllers.lqr import GainSchedule
from forklift_cosim.controllers.path_lqr import PathLQRSettings, PathLQRTracker

REPEATS = 5
BLOCK = 500
T = 0.02


def _best_seconds(make) -> float:
    times = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        make()
        times.append(time.perf_counter() - t0)
    return min(times)


def _closed_loop_inputs(tracker: PathLQRTracker) -> list[tuple]:
    """Tracker inputs along a run of the tracker's path with 500 kg, a 5 cm initial offset."""
    from _common import closed_loop_inputs

    inputs = closed_loop_inputs(tracker, 500.0, T)
    tracker.reset()
    return inputs


def _per_call_us(call, inputs, reset) -> tuple[float, float]:
    per_call = []
    for _ in range(4):
        reset()
        for start in range(0, len(inputs) - BLOCK + 1, BLOCK):
            block = inputs[start:start + BLOCK]
            t0 = time.perf_counter_ns()
            for args in block:
                call(*args)
            per_call.append((time.perf_counter_ns() - t0) / BLOCK / 1000.0)
    per_call.sort()
    return statistics.median(per_call), per_call[int(0.99 * (len(per_call) - 1))]


def main() -> None:
    results = {"python": platform.python_version(), "grid": None, "design": {}, "online": {}}
    for model in ("kinematic", "dynamic"):
        settings = PathLQRSettings(path="s_curve", model=model)
        tracker = PathLQRTracker(settings)
        schedule = tracker.schedule
        results["grid"] = f"{len(schedule.speeds)} speeds x {len(schedule.payloads)} payloads"
        results["design"][model] = {
            "schedule_s": round(_best_seconds(lambda: GainSchedule(
                settings.speeds, settings.payloads, tracker.design_model, schedule.Q, schedule.R,
                settings.speed_floor)), 4),
            "tracker_construction_s": round(_best_seconds(lambda: PathLQRTracker(settings)), 4),
            "max_dare_residual": float(schedule.residuals.max()),
            "max_spectral_radius": round(float(schedule.spectral_radii.max()), 6),
        }
        inputs = _closed_loop_inputs(tracker)
        step_median, step_p99 = _per_call_us(tracker.step, inputs, tracker.reset)
        path = tracker.path
        hint = [None]

        def project(x, y, *_):
            hint[0] = path.project(x, y, hint[0]).index

        projection_median, projection_p99 = _per_call_us(project, inputs, lambda: hint.__setitem__(0, None))
        results["online"][model] = {
            "calls": len(inputs),
            "step_us_median": round(step_median, 2), "step_us_p99": round(step_p99, 2),
            "project_us_median": round(projection_median, 2), "project_us_p99": round(projection_p99, 2),
        }
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
