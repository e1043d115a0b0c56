"""What limits the default cascade of native FMUs at 10 kHz, separated by measurement, beside the Python FMUs.

The default cascade (figure eight, plant and current loops at 10 kHz) runs on two FMU sets: the native
one (`forklift-cosim build`: C99 plant, current loops, PIDs and fork loop; the trackers stay Python)
and the all-Python one (`build --kind python`). benchmarks/native_cascade.py gives the two real-time
factors; this one says where a tick's time goes. Prints JSON, for each set:
- real_time_factor: the stepping loop without recording (metrics on, as `run` has them), recorded
  to MCAP, and end to end (`forklift-cosim run` in a fresh process, by its wall and its CPU time);
  end_to_end_s.cpu_outside_loop: that process's CPU time beyond its recorded loop; end_to_end_cpu_split_s:
  a run process's CPU by ablation, the interpreter and CLI start (`forklift-cosim --help`), the run's
  fixed set-up (a one-tick run minus that: imports, FMU loading, the tracker's design, the trace), and
  the CPU per simulated second (the whole run minus the one-tick run);
- tick_split_us, one recorded 0.1 ms tick split by ablation (each part measured on its own):
    master      the compiled tick loop and the metrics observer, with FMI functions that do nothing;
    fmi_calls.C per component, one FMI cycle (fmi2SetReal, fmi2DoStep, fmi2GetReal) as the tick loop
                makes it, the FMU alone in a master with the inputs the cascade gave it after 2 s held,
                times its steps per tick (runs of N and 2N steps: their difference drops fixed costs);
    rest        the bare run minus master and components: what they cost more together (caches, the
                data exchange between components);
    recording   the recorded run minus the bare one (the MCAP recorder, every signal at its rate);
  with each part's share of the recorded tick; for the native plant, its cycle split into the law
  (plant_model.c's step + outputs in a C loop on the same held inputs) and the FMI layer around it.
Every run is repeated in --rounds interleaved rounds and the fastest is kept. Loop times and cycles
are the process's CPU time by default (--clock cpu: steady on a shared machine, a real-time factor is
then simulated seconds per CPU second; --clock wall for the wall clock).
Run: .venv/bin/python benchmarks/native_tick_split.py [--stop-time S] [--rounds R] [--clock cpu|wall]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import fields, replace
from pathlib import Path

import cascade  # the Python-FMU cascade benchmark's ablation tools (run from benchmarks/)
from _common import fmu_dir
from cascade import IdleSimulator, timed_run

from forklift_cosim.orchestration.engine.execution import Execution
from forklift_cosim.orchestration.engine.master import Master
from forklift_cosim.orchestration.engine.simulators import FmiSimulator
from forklift_cosim.orchestration.forklift.app import prepare_system
from forklift_cosim.plant.model import INPUT_NAMES
from forklift_cosim.plant.params import CONFIGURATIONS, MODELS, PlantParams

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from native.plant_lib import NativePlant, PlantLib, build_plant_lib  # noqa: E402

TICK_NS = 100_000
CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}
CLI = "import sys; from forklift_cosim.orchestration.cli.commands import main; sys.exit(main(sys.argv[1:]))"


def build_python_set(directory: Path) -> Path:
    """Every FMU as its Python FMU, built in a process of its own (pythonfmu builds in a clean process)."""
    subprocess.run([sys.executable, "-c", CLI, "build", "--kind", "python", "--out", str(directory)], check=True,
                   capture_output=True)
    return directory


def cli_process(*arguments: str) -> dict:
    """A `forklift-cosim` process with the arguments: its wall and CPU seconds (user + system)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", CLI, *arguments], check=True, capture_output=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return {"wall_s": wall, "cpu_s": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)}


def cascade_run(directory: Path, stop_time: float, trace: Path) -> dict:
    """`forklift-cosim run` of the cascade with its trace, in a fresh process."""
    return cli_process("run", "--stop-time", repr(stop_time), "--set", "tracker.path=figure_eight", "--fmu-dir",
                       str(directory), "--out", str(trace), "--quiet")


class HeldInputs(FmiSimulator):
    """An FMU of the cascade that remembers the last inputs the master gave it (for the held cycles)."""

    last: dict[str, list] = {}

    def set_inputs(self, values):
        HeldInputs.last[self.name] = list(values)
        super().set_inputs(values)


def stopped(system, seconds: float):
    return replace(system, stop_time_ns=round(seconds * 1e9))


def held_cycle_us(simulator: FmiSimulator, period_ns: int, held: list, steps: int, clock) -> tuple[float, str]:
    """One FMI cycle (set, doStep, get) as the master's tick loop makes it, per step [us], and that loop
    (compiled, or python for an FMU the compiled loop does not step): the simulator alone in a master,
    its inputs held. Runs of steps and 2 * steps: their difference leaves out a run's fixed cost."""
    elapsed = []
    for count in (steps, 2 * steps):
        master = Master([simulator], [period_ns], [], names=[simulator.name], input_starts=[list(held)])
        start = clock()
        master.run(count * period_ns)
        elapsed.append(clock() - start)
    return (elapsed[1] - elapsed[0]) / steps * 1e6, master.loop


def component_cycles(system, directory: Path, ticks: int, clock) -> dict:
    """Per component: its model, steps per tick and FMI cycle [us] alone, on the inputs the cascade gave
    it after 2 simulated seconds (held)."""
    HeldInputs.last = {}
    previous = os.environ.get("FORKLIFT_COSIM_MASTER")
    os.environ["FORKLIFT_COSIM_MASTER"] = "python"  # set_inputs sees every step's inputs in the Python loop only
    try:
        Execution(stopped(system, 2.0), fmu_dir=directory, simulator_factory=HeldInputs).run()
    finally:
        if previous is None:
            del os.environ["FORKLIFT_COSIM_MASTER"]
        else:
            os.environ["FORKLIFT_COSIM_MASTER"] = previous
    execution = Execution(system, fmu_dir=directory)
    cycles = {}
    for component in system.components:
        simulator = execution.simulators[component.name]
        simulator.initialize(execution.parameters[component.name], execution.input_starts[component.name], 0.0)
        held = HeldInputs.last[component.name]
        steps = max(20_000, ticks * TICK_NS // component.period_ns)  # enough to leave the noise
        cycle, loop = held_cycle_us(simulator, component.period_ns, held, steps, clock)
        cycles[component.name] = {"model": component.fmu, "steps_per_tick": TICK_NS / component.period_ns,
                                  "cycle_us": cycle, "loop": loop, "inputs": dict(zip(simulator.input_names, held)),
                                  "parameters": execution.parameters[component.name]}
        simulator.terminate()
    return cycles


def plant_law_us(lib: PlantLib, plant: dict, steps: int, clock) -> float:
    """plant_model.c's step + outputs in a C loop [us], with the cascade plant's parameters and held inputs."""
    known = {f.name for f in fields(PlantParams)}
    given = {k: v for k, v in plant["parameters"].items() if k in known}
    for name, items in (("configuration", CONFIGURATIONS), ("model", MODELS)):  # an FMI Enumeration: 1-based
        if isinstance(given.get(name), int):
            given[name] = items[given[name] - 1]
    params = PlantParams(**given)
    defaults = {"fork_stuck": 0.0, "steer_friction_scale": 1.0}  # the FMU's start values of inputs not set
    row = [float(plant["inputs"].get(name, defaults.get(name, 0.0))) for name in INPUT_NAMES]
    native = NativePlant(lib, params)
    table = NativePlant.table([row])
    start = clock()
    native.run(TICK_NS * 1e-9, table, steps)
    return (clock() - start) / steps * 1e6


def measure(system, directory: Path, scratch: Path, clock) -> dict:
    """One FMU set's runs (name -> a function returning its time) and its component cycles."""
    ticks = round(system.stop_time_ns / TICK_NS)
    stop = system.stop_time_ns / 1e9
    runs = {
        "bare": lambda: timed_run(system, directory),
        "recorded": lambda: timed_run(system, directory, record=scratch / "trace.mcap"),
        "master_alone": lambda: timed_run(system, directory, factory=IdleSimulator),
        "end_to_end": lambda: cascade_run(directory, stop, scratch / "e2e.mcap"),
        "one_tick_run": lambda: cascade_run(directory, TICK_NS * 1e-9, scratch / "tick.mcap"),  # a run's fixed cost
        "cli_start": lambda: cli_process("--help"),  # the interpreter and the command line's imports
    }
    return {"ticks": ticks, "runs": runs, "cycles": lambda: component_cycles(system, directory, ticks // 10, clock)}


def summarize(best: dict, cycles: dict, plant_law: float | None, stop: float, ticks: int) -> dict:
    """One FMU set's figures: real-time factors, the tick split and its shares, the cycles."""
    tick = {key: best[key] / ticks * 1e6 for key in ("bare", "recorded", "master_alone")}
    components = {n: c["cycle_us"] * c["steps_per_tick"] for n, c in cycles.items()}
    split = {"master": tick["master_alone"], **{f"fmi_calls.{n}": v for n, v in components.items()},
             "rest": tick["bare"] - tick["master_alone"] - sum(components.values()),
             "recording": tick["recorded"] - tick["bare"]}
    e2e = best["end_to_end"]
    result = {
        "real_time_factor": {"loop_no_recording": round(stop / best["bare"], 1),
                             "loop_recorded": round(stop / best["recorded"], 1),
                             "end_to_end_wall": round(stop / e2e["wall_s"], 1),
                             "end_to_end_cpu": round(stop / e2e["cpu_s"], 1)},
        "end_to_end_s": {**{k: round(v, 3) for k, v in e2e.items()},
                         # what a `run` process spends outside its loop (a loop time by --clock cpu)
                         "cpu_outside_loop": round(e2e["cpu_s"] - best["recorded"], 3)},
        # a run's CPU seconds by ablation: the interpreter and CLI start; the run's fixed set-up (the
        # engine's imports, FMU loading, the tracker's design, the trace opened and closed: a one-tick run
        # minus the start); and per simulated second (the whole run minus the one-tick run, over its length)
        "end_to_end_cpu_split_s": {
            "cli_start": round(best["cli_start"]["cpu_s"], 3),
            "run_setup": round(best["one_tick_run"]["cpu_s"] - best["cli_start"]["cpu_s"], 3),
            "per_simulated_second": round((e2e["cpu_s"] - best["one_tick_run"]["cpu_s"]) / stop, 4)},
        "tick_split_us": {**{k: round(v, 3) for k, v in split.items()}, "sum": round(sum(split.values()), 3),
                          "measured_recorded_tick": round(tick["recorded"], 3)},
        "share_of_recorded_tick": {k: round(v / tick["recorded"], 3) for k, v in split.items()},
        "cycle_us": {n: {"model": c["model"], "cycle_us": round(c["cycle_us"], 3), "loop": c["loop"],
                         "steps_per_tick": c["steps_per_tick"]} for n, c in cycles.items()},
    }
    if plant_law is not None:
        plant = cycles["plant"]["cycle_us"]
        result["plant"] = {"law_us": round(plant_law, 3), "fmi_layer_us": round(plant - plant_law, 3),
                           "cycle_us": round(plant, 3)}
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-time", type=float, default=20.0, help="simulated seconds per run (default 20)")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds, the fastest kept (default 3)")
    parser.add_argument("--clock", choices=CLOCKS, default="cpu", help="cpu (default) or wall, for the loops")
    args = parser.parse_args()
    clock = cascade.clock = CLOCKS[args.clock]  # timed_run's LoopClock reads cascade's clock
    system = prepare_system("forklift", stop_time=args.stop_time, assignments=["tracker.path=figure_eight"])
    native_dir = fmu_dir()
    with tempfile.TemporaryDirectory(prefix="native_tick_split_") as tmp:
        scratch = Path(tmp)
        python_dir = build_python_set(scratch / "python_fmus")
        lib = PlantLib(build_plant_lib(scratch / "lib"))
        sets = {"native": native_dir, "python": python_dir}
        for directory in sets.values():  # warm-up: first-call costs, the page cache
            timed_run(stopped(system, 1.0), directory, record=scratch / "warm.mcap")
        plans = {name: measure(system, directory, scratch, clock) for name, directory in sets.items()}
        best: dict[str, dict] = {name: {} for name in sets}
        cycles: dict[str, dict] = {}
        for _ in range(args.rounds):
            for name, plan in plans.items():
                for key, run in plan["runs"].items():
                    value = run()
                    previous = best[name].get(key)
                    if isinstance(value, dict):  # a process: the round with the least CPU
                        best[name][key] = value if previous is None or value["cpu_s"] < previous["cpu_s"] else previous
                    else:
                        best[name][key] = value if previous is None else min(previous, value)
                measured = plan["cycles"]()
                cycles[name] = measured if name not in cycles else {
                    n: c if c["cycle_us"] < cycles[name][n]["cycle_us"] else cycles[name][n] for n, c in measured.items()}
        ticks = plans["native"]["ticks"]
        native_plant = cycles["native"]["plant"]
        plant_law = min(plant_law_us(lib, native_plant, ticks // 10, clock) for _ in range(args.rounds))
        report = {"benchmark": "native_tick_split", "simulated_s": args.stop_time, "clock": args.clock,
                  "rounds": args.rounds, "load_average": os.getloadavg(),
                  "rates_hz": {c.name: 1e9 / c.period_ns for c in system.components},
                  "native": summarize(best["native"], cycles["native"], plant_law, args.stop_time, ticks),
                  "python": summarize(best["python"], cycles["python"], None, args.stop_time, ticks)}
        n, p = report["native"]["real_time_factor"], report["python"]["real_time_factor"]
        report["ratio_native_over_python"] = {k: round(n[k] / p[k], 2) for k in n}
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
