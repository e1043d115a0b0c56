"""Cost of one PathMPCTracker.step() over the horizon N = 10, 20, 40, 80, as JSON.

A closed-loop run (rear-steer kinematics, steer and speed lags, as tests/unit/test_mpc.py) of
double_lane_change at 2 m/s is recorded once with PathLQR; its tracker inputs are then replayed in
order through each MPC (the law is stateful: warm start, last command), every call timed on its
own. Figures per N: median and p99 of the whole step [ms], of its QP part (update + solve), OSQP
iterations (median, p99, max) and the steps that fell back. PathLQR's step on the same inputs is
the baseline. Modes: "inprocess" (the law as a Python object); "fmi" is for the PathMPC FMU once it
exists (the same replay through fmpy), so the two can be compared side by side in one process.

    .venv/bin/python benchmarks/mpc.py [--horizons 10 20 40 80] [--mode inprocess]
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import time

import numpy as np

from forklift_cosim.controllers.mpc import PathMPCSettings, PathMPCTracker
from forklift_cosim.controllers.path import SpeedProfileSettings
from forklift_cosim.controllers.path_lqr import PathLQRSettings, PathLQRTracker

T = 0.02
PATH = "double_lane_change"
PROFILE = SpeedProfileSettings(cruise_speed=2.0)


def closed_loop_inputs() -> list[tuple]:
    """Tracker inputs along a PathLQR run of PATH (kinematics, 0.15 s steer and 0.3 s speed lags)."""
    tracker = PathLQRTracker(PathLQRSettings(path=PATH, speed_profile=PROFILE))
    x, y, yaw = tracker.path.pose_at(0.0)
    y += 0.05
    v = delta = 0.0
    L = tracker.wheelbase
    inputs = []
    for _ in range(5000):
        args = (x, y, yaw, v, delta, 0.0, T)
        out = tracker.step(*args)
        inputs.append(args)
        if out.done:
            break
        for _ in range(4):
            x += T / 4 * v * math.cos(yaw)
            y += T / 4 * v * math.sin(yaw)
            yaw -= T / 4 * v * math.tan(delta) / L
            delta += T / 4 * (out.steer_ref - delta) / 0.15
            v += T / 4 * (out.speed_ref - v) / 0.3
    return inputs


def _ms(values) -> dict:
    values = sorted(values)
    return {"median_ms": round(statistics.median(values) * 1e3, 4),
            "p99_ms": round(values[int(0.99 * (len(values) - 1))] * 1e3, 4)}


def replay_inprocess(tracker, inputs) -> dict:
    steps, outs = [], []
    for args in inputs:
        t0 = time.perf_counter()
        out = tracker.step(*args)
        steps.append(time.perf_counter() - t0)
        outs.append(out)
    result = {"step": _ms(steps)}
    if hasattr(outs[0], "solve_time"):
        iterations = np.array([o.iterations for o in outs if not o.done])
        result.update({
            "qp": _ms([o.solve_time for o in outs if not o.done]),
            "iterations": {"median": float(np.median(iterations)), "p99": float(np.percentile(iterations, 99)),
                           "max": int(iterations.max())},
            "fallback_steps": int(sum(o.fallback > 0 for o in outs)),
        })
    return result


MODES = {"inprocess": replay_inprocess}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--horizons", type=int, nargs="+", default=[10, 20, 40, 80])
    parser.add_argument("--mode", choices=sorted(MODES), default="inprocess")
    args = parser.parse_args()
    replay = MODES[args.mode]
    inputs = closed_loop_inputs()
    results = {"python": platform.python_version(), "mode": args.mode, "path": PATH,
               "cruise_speed": PROFILE.cruise_speed, "steps": len(inputs), "horizons": {}}
    results["lqr"] = replay(PathLQRTracker(PathLQRSettings(path=PATH, speed_profile=PROFILE)), inputs)
    for horizon in args.horizons:
        tracker = PathMPCTracker(PathMPCSettings(path=PATH, speed_profile=PROFILE, horizon=horizon))
        results["horizons"][str(horizon)] = replay(tracker, inputs)
    print(json.dumps(results))


if __name__ == "__main__":
    main()
