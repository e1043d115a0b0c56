"""The default cascade on the native FMUs and on their Python twins, side by side in one process.

Prints JSON: for each set, the real-time factor of the stepping loop with the MCAP trace on and off
(benchmarks/cascade.py's timed_run: loading and the tracker's design excluded), and end to end
(run_system with the trace: loading, design, stepping, writing the trace), and the ratio native / Python.
"native" is build/fmus as built by default (the models with a native twin are C99 FMUs, the others
Python); "python" is the same directory with each native FMU replaced by its Python twin, built here.
Rounds are interleaved; the fastest of --rounds is reported. --clock cpu times with the process's CPU
clock (the steadier figure on a shared machine: simulated seconds per CPU second).
Run: .venv/bin/python benchmarks/native_cascade.py [--stop-time S] [--rounds N] [--clock wall|cpu]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

from _common import fmu_dir
import cascade
from cascade import CLOCKS, timed_run

from forklift_cosim.fmus.builder import build_all
from forklift_cosim.fmus.native_build import NATIVE_BY_NAME
from forklift_cosim.orchestration.forklift.app import prepare_system, run_system


def python_set(native_dir: Path, out: Path) -> Path:
    """native_dir with each native FMU replaced by its Python twin."""
    build_all(out / "twins", sorted(NATIVE_BY_NAME), quiet=True, kind="python")
    (out / "set").mkdir()
    for fmu in native_dir.glob("*.fmu"):
        source = out / "twins" / fmu.name if fmu.stem in NATIVE_BY_NAME else fmu
        os.symlink(source.resolve(), out / "set" / fmu.name)
    return out / "set"


def end_to_end_s(system, directory: Path, trace: Path) -> float:
    start = cascade.clock()
    result = run_system(system, trace_path=trace, fmu_dir=directory, build=False)
    assert result.status == "ok", result.status
    return cascade.clock() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-time", type=float, default=30.0)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--clock", choices=sorted(CLOCKS), default="wall")
    args = parser.parse_args()
    cascade.clock = CLOCKS[args.clock]  # timed_run's loop clock too
    system = prepare_system("forklift", stop_time=args.stop_time)
    native_dir = fmu_dir()
    with tempfile.TemporaryDirectory(prefix="native_bench_") as tmp:
        sets = {"native": native_dir, "python": python_set(native_dir, Path(tmp))}
        best: dict[str, dict[str, float]] = {name: {} for name in sets}
        for _ in range(args.rounds):
            for name, directory in sets.items():
                trace = Path(tmp) / f"{name}.mcap"
                times = {"loop_traced_s": timed_run(system, directory, record=trace),
                         "loop_s": timed_run(system, directory),
                         "end_to_end_traced_s": end_to_end_s(system, directory, trace)}
                for key, value in times.items():
                    best[name][key] = min(best[name].get(key, float("inf")), value)
    report: dict = {"stop_time_s": args.stop_time, "rounds": args.rounds, "clock": args.clock,
                    "native_models": sorted(NATIVE_BY_NAME)}
    for name, times in best.items():
        report[name] = {**{k: round(v, 3) for k, v in times.items()},
                        **{k.replace("_s", "_real_time_factor"): round(args.stop_time / v, 2)
                           for k, v in times.items()}}
    report["native_over_python_speedup"] = {k.removesuffix("_s"): round(best["python"][k] / best["native"][k], 2)
                                            for k in best["native"]}
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
