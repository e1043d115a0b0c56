"""Helpers shared by the benchmarks: locate (and build) the FMUs, time a callable robustly."""

from __future__ import annotations

import os
import statistics
import time
from pathlib import Path

from forklift_cosim.orchestration.cli.blas import one_blas_thread

one_blas_thread()  # as the command line does, before numpy is imported


def fmu_dir() -> Path:
    """The FMU directory (FORKLIFT_COSIM_FMU_DIR or build/fmus), built if stale."""
    from forklift_cosim.fmus.builder import build_all, is_up_to_date

    directory = Path(os.environ.get("FORKLIFT_COSIM_FMU_DIR", "build/fmus"))
    if not is_up_to_date(directory):
        build_all(directory, quiet=True)
    return directory


def per_call_us(function, calls: int, repeats: int = 5) -> dict:
    """Median and spread of the per-call time over `repeats` batches of `calls` calls."""
    batches = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            function()
        batches.append((time.perf_counter() - start) / calls * 1e6)
    return {"median_us": round(statistics.median(batches), 3), "min_us": round(min(batches), 3),
            "max_us": round(max(batches), 3)}


def closed_loop_inputs(tracker, payload_mass: float, period: float, offset: float = 0.05) -> list[tuple]:
    """The tracker's inputs along its own run of its path from `offset` [m] to the left, on rear-steer
    kinematics with 0.15 s steer and 0.3 s speed lags (4 Euler substeps a period): replayable args."""
    import math

    x, y, yaw = tracker.path.pose_at(0.0)
    y += offset
    v = delta = 0.0
    L = tracker.wheelbase
    h = period / 4
    inputs = []
    for _ in range(5000):
        args = (x, y, yaw, v, delta, payload_mass, period)
        out = tracker.step(*args)
        inputs.append(args)
        if out.done:
            break
        for _ in range(4):
            x += h * v * math.cos(yaw)
            y += h * v * math.sin(yaw)
            yaw -= h * v * math.tan(delta) / L
            delta += h * (out.steer_ref - delta) / 0.15
            v += h * (out.speed_ref - v) / 0.3
    return inputs
