"""The default cascade end to end with its trace, native FMUs beside Python FMUs in one run, and what
limits it, separated by measurement (issue 24, ask 5).

Prints JSON, for each FMU set ("native": `forklift-cosim build`, every model with a C twin in C;
"python": `build --kind python`), on the figure eight with the plant and current loops at 10 kHz:
- real_time_factor.end_to_end_wall / _cpu: `forklift-cosim run --stop-time S --out trace.mcap` in a
  fresh process (S = --stop-time, default 120), by its wall clock and by its CPU time (user + system);
- end_to_end_cpu_s, that process's CPU split by ablation:
    interpreter_and_cli   `forklift-cosim --help` (Python, the command line's imports);
    setup_and_teardown    a one-tick run minus that: FMU loading and instantiation, the run's imports,
                          the trace opened, finished and renamed, the FMUs freed;
    loop                  the rest: S simulated seconds of stepping, metrics and recording;
- loop_cpu_per_simulated_s (in this process, --loop-time simulated seconds a run, the FMUs loaded and
  initialized beforehand, the observers' finish included): bare (no observer), metrics (the `run` metrics observer alone), recording (the MCAP
  recorder alone), both (as `run` has them), and their differences: what metrics and the trace cost;
- loop_real_time_factor: the same as factors (simulated seconds per CPU second);
- plant_fmi_us (native only): one plant cycle through FMI (set, doStep, get) as the compiled loop makes
  it, against plant_model.c's own step in a C loop on the same inputs (benchmarks/native_tick_split.py's
  ablation): the FMI layer is the difference.
ratio_native_over_python: the native set's factors over the Python set's.
Rounds are interleaved and the fastest of --rounds is kept. CPU time is the steadier figure on a shared
machine; the wall factor is what a user sees and needs the second core free.
Run: .venv/bin/python benchmarks/end_to_end.py [--stop-time S] [--loop-time L] [--rounds R]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from _common import fmu_dir
from native_tick_split import build_python_set, cli_process, component_cycles, plant_law_us

from forklift_cosim.orchestration.engine.execution import Execution
from forklift_cosim.orchestration.engine.observer import Observer, RunInfo
from forklift_cosim.orchestration.engine.recorder import McapRecorder
from forklift_cosim.orchestration.forklift.app import prepare_system
from forklift_cosim.orchestration.forklift.metrics import MetricsObserver
from forklift_cosim.orchestration.forklift.scene import ForkliftDrawing, forklift_scene

PATH = "tracker.path=figure_eight"
ABLATIONS = {"bare": (False, False), "metrics": (True, False), "recording": (False, True), "both": (True, True)}


def run_process(directory: Path, stop_time: float, trace: Path) -> dict:
    return cli_process("run", "--stop-time", repr(stop_time), "--set", PATH, "--fmu-dir", str(directory),
                       "--out", str(trace), "--quiet")


class LoopClock(Observer):
    """CPU time from the last observer's start to the last observer's finish (it is the last)."""

    def start(self, run: RunInfo) -> None:
        self.started = time.process_time()

    def finish(self, status: str) -> None:
        self.elapsed = time.process_time() - self.started


def loop_cpu_s(system, directory: Path, trace: Path, metrics: bool, recording: bool) -> float:
    """CPU seconds of the stepping loop with its observers, their finish included (the trace's summary),
    the FMUs loaded and initialized before."""
    execution = Execution(system, fmu_dir=directory, drawing=ForkliftDrawing(), scene=forklift_scene)
    clock = LoopClock()
    observers = ([MetricsObserver()] if metrics else []) + ([McapRecorder(trace)] if recording else []) + [clock]
    execution.run(observers=observers)
    return clock.elapsed


def plant_split(system, directory: Path, scratch: Path) -> dict:
    """The native plant's FMI cycle against its C law alone [us]."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from native.plant_lib import PlantLib, build_plant_lib

    ticks = 20_000
    cycles = component_cycles(system, directory, ticks, time.process_time)
    law = plant_law_us(PlantLib(build_plant_lib(scratch / "lib")), cycles["plant"], ticks, time.process_time)
    cycle = cycles["plant"]["cycle_us"]
    return {"cycle_us": round(cycle, 3), "law_us": round(law, 3), "fmi_layer_us": round(cycle - law, 3),
            "loop": cycles["plant"]["loop"]}


def keep_best(best: dict, key: str, value) -> None:
    previous = best.get(key)
    if isinstance(value, dict):  # a process: the round with the least CPU
        best[key] = value if previous is None or value["cpu_s"] < previous["cpu_s"] else previous
    else:
        best[key] = value if previous is None else min(previous, value)


def summarize(best: dict, stop: float, loop_time: float) -> dict:
    e2e, tick, start = best["end_to_end"], best["one_tick"], best["cli_start"]
    per_s = {name: best[name] / loop_time for name in ABLATIONS}
    return {
        "real_time_factor": {"end_to_end_wall": round(stop / e2e["wall_s"], 1),
                             "end_to_end_cpu": round(stop / e2e["cpu_s"], 1)},
        "end_to_end_s": {k: round(v, 3) for k, v in e2e.items()},
        "end_to_end_cpu_s": {"interpreter_and_cli": round(start["cpu_s"], 3),
                             "setup_and_teardown": round(tick["cpu_s"] - start["cpu_s"], 3),
                             "loop": round(e2e["cpu_s"] - tick["cpu_s"], 3)},
        "loop_cpu_per_simulated_s": {**{k: round(v, 4) for k, v in per_s.items()},
                                     "metrics_cost": round(per_s["metrics"] - per_s["bare"], 4),
                                     "recording_cost": round(per_s["recording"] - per_s["bare"], 4)},
        "loop_real_time_factor": {k: round(1 / v, 1) for k, v in per_s.items()},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-time", type=float, default=120.0, help="simulated seconds end to end (default 120)")
    parser.add_argument("--loop-time", type=float, default=20.0, help="simulated seconds of the loop ablations")
    parser.add_argument("--rounds", type=int, default=2, help="interleaved rounds, the fastest kept (default 2)")
    args = parser.parse_args()
    system = prepare_system("forklift", stop_time=args.loop_time, assignments=[PATH])
    with tempfile.TemporaryDirectory(prefix="end_to_end_") as tmp:
        scratch = Path(tmp)
        sets = {"native": fmu_dir(), "python": build_python_set(scratch / "python_fmus")}
        best: dict[str, dict] = {name: {} for name in sets}
        for directory in sets.values():  # warm-up: first-call costs, the page cache
            loop_cpu_s(system, directory, scratch / "warm.mcap", True, True)
        for _ in range(args.rounds):
            for name, directory in sets.items():
                runs = {"cli_start": lambda: cli_process("--help"),
                        "one_tick": lambda: run_process(directory, 1e-4, scratch / "tick.mcap"),
                        "end_to_end": lambda: run_process(directory, args.stop_time, scratch / "e2e.mcap"),
                        **{k: (lambda m=m, r=r: loop_cpu_s(system, directory, scratch / "loop.mcap", m, r))
                           for k, (m, r) in ABLATIONS.items()}}
                for key, run in runs.items():
                    keep_best(best[name], key, run())
        report: dict = {"benchmark": "end_to_end", "simulated_s": args.stop_time, "loop_simulated_s": args.loop_time,
                        "rounds": args.rounds, "cpus": os.cpu_count(), "load_average": os.getloadavg(),
                        **{name: summarize(best[name], args.stop_time, args.loop_time) for name in sets}}
        report["native"]["plant_fmi_us"] = plant_split(system, sets["native"], scratch)
    n, p = report["native"]["real_time_factor"], report["python"]["real_time_factor"]
    report["ratio_native_over_python"] = {k: round(n[k] / p[k], 2) for k in n}
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
