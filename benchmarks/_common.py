"""Helpers shared by the benchmarks: locate (and build) the FMUs, time a callable robustly."""

from __future__ import annotations

import os
import statistics
import time
from pathlib import Path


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
