"""The native plant against the Python plant, side by side in one run: microseconds per 100 us step.

Prints JSON, per vehicle model (kinematic, dynamic), the cost of one plant step with its outputs:
- python_model       ForkliftPlantModel.step + outputs, in-process (the Python law, no FMI);
- c_library          plant_model.c's plant_step + plant_outputs in a C loop (no Python per step);
- c_library_held     the same on the one input row the FMU cycles hold;
- c_library_ctypes   the same called step by step from Python through ctypes;
- python_fmu_compiled, native_fmu_compiled
                     one FMI cycle (fmi2SetReal/SetBoolean, fmi2DoStep, fmi2GetReal) of the Python
                     and of the native ForkliftPlant FMU as the compiled master loop makes it from C
                     (the FMU alone in a master, its inputs held);
- python_fmu_from_python, native_fmu_from_python
                     the same cycle made from Python (FmiSimulator's set_inputs, do_step, get_outputs);
and the ratios Python / native of the law alone and of each FMI cycle, and each native FMU cycle's
cost beyond the library's step on the same held row (the FMI layer). The laws run on a varying input
sequence (voltages with ripple, the valve lifting and lowering); the FMU cycles hold one row of it.
Every measurement is repeated in --rounds interleaved rounds and the fastest round is reported (a
shared machine slows some rounds, never speeds one up). Times are the process's CPU time by default
(--clock cpu: this single-threaded loop's steady figure on a shared machine), or the wall clock.
Run: .venv/bin/python benchmarks/native_plant.py [--steps N] [--rounds R] [--clock wall|cpu]
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import fmu_dir

from forklift_cosim.orchestration.engine.master import Master
from forklift_cosim.orchestration.engine.simulators import FmiSimulator
from forklift_cosim.plant.model import INPUT_NAMES, OUTPUT_NAMES, ForkliftPlantModel
from forklift_cosim.plant.params import PlantParams

# The ctypes build of plant_model.c is the twin tests' (one copy of the shim that fills plant_params).
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from native.plant_lib import NativePlant, PlantLib, build_plant_lib  # noqa: E402

STEP = 1e-4  # the plant's 10 kHz
PERIOD_NS = 100_000
CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}


def input_rows(count: int) -> list[list]:
    """`count` steps of plant inputs (INPUT_NAMES order): drive and steer voltages in the cascade's range
    with PWM-like ripple, the valve lifting and lowering, 500 kg on the forks; fork_stuck a Boolean."""
    rows = []
    for k in range(count):
        t = k * STEP
        drive = 24.0 * math.sin(0.9 * t) + 6.0 * math.sin(31.0 * t)
        steer = 12.0 * math.sin(2.3 * t)
        valve = 0.8 * math.sin(1.7 * t)
        rows.append([drive, steer, valve, 500.0, 0.0, False, 1.0, 0.0, 0.0])
    return rows


def python_fmu(directory: Path) -> Path:
    """The Python ForkliftPlant FMU, built in a process of its own (pythonfmu cannot build in a process
    that has loaded a Python FMU)."""
    main = "import sys; from forklift_cosim.orchestration.cli.commands import main; sys.exit(main(sys.argv[1:]))"
    subprocess.run([sys.executable, "-c", main, "build", "--kind", "python", "--only", "ForkliftPlant",
                    "--out", str(directory)], check=True, capture_output=True)
    return directory / "ForkliftPlant.fmu"


def fmi_plant(fmu: Path, model: str, name: str) -> FmiSimulator:
    simulator = FmiSimulator(name, fmu)
    simulator.configure(list(INPUT_NAMES), list(OUTPUT_NAMES))
    simulator.initialize({"model": model}, {}, 0.0)
    return simulator


def timers(model: str, rows: list[list], fmus: dict[str, Path], lib: PlantLib, clock) -> dict:
    """name -> a function that runs len(rows) steps and returns the seconds it took."""
    params = PlantParams(model=model)
    python = ForkliftPlantModel(params)
    native = NativePlant(lib, params)
    simulators = {kind: fmi_plant(fmu, model, f"{kind}_plant") for kind, fmu in fmus.items()}
    held = rows[len(rows) // 2]
    table, held_table = NativePlant.table(rows), NativePlant.table([held])
    for simulator in simulators.values():
        simulator.set_inputs(held)
    steps = len(rows)
    ticks = [0]

    def python_model():
        step, outputs = python.step, python.outputs
        start = clock()
        for row in rows:
            step(STEP, row)
            outputs()
        return clock() - start

    def c_library():
        start = clock()
        native.run(STEP, table, steps)
        return clock() - start

    def c_library_held():  # on the FMU cycles' held inputs, for their FMI layer's cost
        start = clock()
        native.run(STEP, held_table, steps)
        return clock() - start

    def c_library_ctypes():
        step, outputs = native.step, native.outputs
        start = clock()
        for row in rows:
            step(STEP, row)
            outputs()
        return clock() - start

    def compiled(simulator):
        def run():
            master = Master([simulator], [PERIOD_NS], [], names=[simulator.name],
                            input_starts=[list(held)])
            start = clock()
            master.run(steps * PERIOD_NS)
            elapsed = clock() - start
            assert master.loop == "compiled", master.loop
            return elapsed
        return run

    def from_python(simulator):
        def run():
            set_inputs, do_step, get_outputs = simulator.set_inputs, simulator.do_step, simulator.get_outputs
            start = clock()
            for _ in range(steps):
                set_inputs(held)
                do_step(ticks[0] * STEP, STEP)
                get_outputs()
                ticks[0] += 1
            return clock() - start
        return run

    result = {"python_model": python_model, "c_library": c_library, "c_library_held": c_library_held,
              "c_library_ctypes": c_library_ctypes}
    for kind, simulator in simulators.items():
        result[f"{kind}_fmu_compiled"] = compiled(simulator)
        result[f"{kind}_fmu_from_python"] = from_python(simulator)
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000, help="steps per measurement (default 20000)")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved rounds, the fastest kept (default 5)")
    parser.add_argument("--clock", choices=CLOCKS, default="cpu", help="cpu (default: steady on a shared machine) or wall")
    args = parser.parse_args()
    clock = CLOCKS[args.clock]
    directory = fmu_dir()
    with tempfile.TemporaryDirectory(prefix="native_plant_bench_") as scratch:
        fmus = {"python": python_fmu(Path(scratch) / "python"), "native": directory / "ForkliftPlant.fmu"}
        lib = PlantLib(build_plant_lib(Path(scratch) / "lib"))
        rows = input_rows(args.steps)
        report = {"steps": args.steps, "rounds": args.rounds, "clock": args.clock, "step_s": STEP, "models": {}}
        for model in ("kinematic", "dynamic"):
            runs = timers(model, rows, fmus, lib, clock)
            best = {name: math.inf for name in runs}
            for _ in range(args.rounds):
                for name, run in runs.items():
                    best[name] = min(best[name], run())
            us = {name: round(seconds / args.steps * 1e6, 3) for name, seconds in best.items()}
            report["models"][model] = {
                "us_per_step": us,
                "ratio_python_over_native": {
                    "law": round(us["python_model"] / us["c_library"], 1),
                    "fmu_compiled_loop": round(us["python_fmu_compiled"] / us["native_fmu_compiled"], 1),
                    "fmu_from_python": round(us["python_fmu_from_python"] / us["native_fmu_from_python"], 1),
                },
                "native_fmi_layer_us": {
                    "compiled_loop": round(us["native_fmu_compiled"] - us["c_library_held"], 3),
                    "from_python": round(us["native_fmu_from_python"] - us["c_library_held"], 3),
                },
            }
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
