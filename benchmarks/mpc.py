"""Cost of one PathMPCTracker.step() over the horizon N = 10, 20, 40, 80, as JSON.

A closed-loop run (rear-steer kinematics, steer and speed lags, as tests/unit/test_mpc.py) of
double_lane_change at 2 m/s is recorded once with PathMPC at N = 20 (its own closed loop, where the
steer-rate bound binds: OSQP's p99 is a few hundred iterations here, against ~55 at most in the
plant cascade); its tracker inputs are then replayed in
order through each MPC (the law is stateful: warm start, last command), every call timed on its
own. Figures per N: median and p99 of the whole step [ms], of its QP part (update + solve), OSQP
iterations (median, p99, max) and the steps that fell back. PathLQR's step on the same inputs is
the baseline. Modes: "inprocess" (the law as a Python object) and "fmi" (the built PathMPC.fmu and
PathLQR.fmu through fmpy's FMU2Slave, as the master calls them: setReal of the 7 tracker inputs,
doStep, getReal of the Real outputs and, for PathMPC, getInteger of iterations and fallback; the
issue's aim, median <= 2 ms and p99 <= 5 ms at N = 20).

Each step's wall time comes with its thread CPU time (time.thread_time): a step whose wall time is
far above its CPU time was preempted by the host's other processes, not slow. "over_5ms" counts the
steps above 5 ms and how many of them were preempted (CPU < half the wall time); "cpu" gives the
quantiles of the CPU time alone, which is what the step costs on an idle core. The load average at
the start and end is in the JSON. Run it with `nice -n -5` where allowed (root).

    .venv/bin/python benchmarks/mpc.py [--horizons 10 20 40 80] [--mode inprocess|fmi]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time

import numpy as np

from forklift_cosim.controllers.mpc import FALLBACK_NONE, PathMPCSettings, PathMPCTracker
from forklift_cosim.controllers.path import SpeedProfileSettings
from forklift_cosim.controllers.path_lqr import PathLQRSettings, PathLQRTracker

T = 0.02
PATH = "double_lane_change"
PROFILE = SpeedProfileSettings(cruise_speed=2.0)


def closed_loop_inputs() -> list[tuple]:
    """Tracker inputs along a PathMPC run of PATH (kinematics, 0.15 s steer and 0.3 s speed lags)."""
    from _common import closed_loop_inputs as replay

    return replay(PathMPCTracker(PathMPCSettings(path=PATH, speed_profile=PROFILE, time_limit=None)), 0.0, T)


def _ms(values) -> dict:
    values = sorted(values)
    return {"median_ms": round(statistics.median(values) * 1e3, 4),
            "p99_ms": round(values[int(0.99 * (len(values) - 1))] * 1e3, 4)}


def _timing(walls, cpus) -> dict:
    over = [(w, c) for w, c in zip(walls, cpus) if w > 5e-3]
    return {"step": _ms(walls), "cpu": _ms(cpus),
            "over_5ms": {"steps": len(over), "preempted": sum(c < 0.5 * w for w, c in over)}}


def replay_inprocess(tracker, inputs) -> dict:
    walls, cpus, outs = [], [], []
    for args in inputs:
        c0, t0 = time.thread_time(), time.perf_counter()
        out = tracker.step(*args)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.thread_time() - c0)
        outs.append(out)
    result = _timing(walls, cpus)
    if hasattr(outs[0], "solve_time"):
        iterations = np.array([o.iterations for o in outs if not o.done])
        result.update({
            "qp": _ms([o.solve_time for o in outs if not o.done]),
            "iterations": {"median": float(np.median(iterations)), "p99": float(np.percentile(iterations, 99)),
                           "max": int(iterations.max())},
            "fallback_steps": int(sum(o.fallback != FALLBACK_NONE for o in outs)),
        })
    return result


def replay_fmi(tracker, inputs) -> dict:
    """The same replay through the tracker's FMU (PathMPC.fmu or PathLQR.fmu) in fmpy's FMU2Slave."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from _common import fmu_dir

    name = "PathMPC" if isinstance(tracker, PathMPCTracker) else "PathLQR"
    fmu = str(fmu_dir() / f"{name}.fmu")
    description = read_model_description(fmu)
    refs = {v.name: v.valueReference for v in description.modelVariables}
    with tempfile.TemporaryDirectory() as unzipped:
        extract(fmu, unzipped)
        slave = FMU2Slave(guid=description.guid, unzipDirectory=unzipped,
                          modelIdentifier=description.coSimulation.modelIdentifier, instanceName="bench")
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.setString([refs["path"]], [PATH])
        slave.setReal([refs["cruise_speed"]], [PROFILE.cruise_speed])
        if name == "PathMPC":
            slave.setInteger([refs["horizon"]], [tracker.settings.horizon])
            slave.setBoolean([refs["report_solve_time"]], [True])
        slave.exitInitializationMode()
        inputs_vr = [refs[n] for n in ("x", "y", "yaw", "v", "steer_angle", "payload_mass", "fork_height")]
        names = ["progress"] + (["solve_time"] if name == "PathMPC" else [])
        outputs_vr = [refs[n] for n in names]
        # PathMPC's iterations (Integer) and fallback (Enumeration): one getInteger, as the master makes.
        integers_vr = [refs["iterations"], refs["fallback"]] if name == "PathMPC" else []
        done_vr = [refs["done"]]  # a Boolean, read outside the timed cycle
        walls, cpus, rows = [], [], []
        t = 0.0
        for x, y, yaw, v, steer, payload, dt in inputs:
            c0, t0 = time.thread_time(), time.perf_counter()
            slave.setReal(inputs_vr, [x, y, yaw, v, steer, payload, 0.0])
            slave.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
            row = slave.getReal(outputs_vr)
            counts = slave.getInteger(integers_vr) if integers_vr else []
            walls.append(time.perf_counter() - t0)
            cpus.append(time.thread_time() - c0)
            rows.append([float(slave.getBoolean(done_vr)[0]), *row[1:], *counts])
            t += dt
        slave.terminate()
        slave.freeInstance()
    result = _timing(walls, cpus)
    if name == "PathMPC":
        live = [(w, r) for w, r in zip(walls, rows) if r[0] < 0.5]
        iterations = np.array([r[2] for _, r in live])
        result.update({
            "qp": _ms([r[1] for _, r in live]),
            "iterations": {"median": float(np.median(iterations)), "p99": float(np.percentile(iterations, 99)),
                           "max": int(iterations.max())},
            "fallback_steps": int(sum(r[3] != FALLBACK_NONE for r in rows)),
        })
        # Are the slowest steps the ones with the most iterations? Their iterations against the median.
        slowest = sorted(live, key=lambda item: item[0])[-max(1, len(live) // 100):]
        result["slowest_1pct_iterations_median"] = float(np.median([r[2] for _, r in slowest]))
    return result


MODES = {"inprocess": replay_inprocess, "fmi": replay_fmi}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--horizons", type=int, nargs="+", default=[10, 20, 40, 80])
    parser.add_argument("--mode", choices=sorted(MODES), default="inprocess")
    args = parser.parse_args()
    replay = MODES[args.mode]
    inputs = closed_loop_inputs()
    results = {"python": platform.python_version(), "mode": args.mode, "path": PATH, "nice": os.nice(0),
               "loadavg_start": [round(x, 2) for x in os.getloadavg()], "cpus": os.cpu_count(),
               "cruise_speed": PROFILE.cruise_speed, "steps": len(inputs), "horizons": {}}
    results["lqr"] = replay(PathLQRTracker(PathLQRSettings(path=PATH, speed_profile=PROFILE)), inputs)
    for horizon in args.horizons:
        tracker = PathMPCTracker(PathMPCSettings(path=PATH, speed_profile=PROFILE, horizon=horizon))
        results["horizons"][str(horizon)] = replay(tracker, inputs)
    results["loadavg_end"] = [round(x, 2) for x in os.getloadavg()]
    print(json.dumps(results))


if __name__ == "__main__":
    main()
