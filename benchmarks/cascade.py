"""The default cascade through FMI: real-time factors and where a tick's time goes.

Prints JSON, for runs of --stop-time simulated seconds (default 30):
- loop time (by --clock) and real-time factor through FMI without and with MCAP recording, of the
  monolithic reference (the same FMU classes stepped in-process, no FMI) and the ratio
  FMI / reference; the same with 20 kHz current loops (plant still 10 kHz);
- tick_split_us, the split of one recorded 0.1 ms tick with the compiled tick loop (the default,
  engine/compiled.py), by ablation (each part measured on its own):
    law        each component's own step() (the law and its FMU module's wrapper) in-process, on
               inputs captured in a cascade run, counted as often per tick as the component steps;
    fmu_base   FmuBase's do_step around it, in the same replay;
    master     the tick loop and the observers (metrics) with FMI functions that do nothing;
    c_bridge   the rest of the bare run: the loader's C path into the FMUs' Python, and what the
               laws cost more inside the whole cascade than in a replay loop;
    recording  the recorded run minus the bare one;
  python_loop_tick_split_us, the same with the Python tick loop (FORKLIFT_COSIM_MASTER=python),
  where the master is measured with simulators that do nothing and the C bridge (ctypes and the
  loader) from the replay; each split adds up to its measured recorded tick;
- per FMU model: the law's step in-process (replaying inputs captured in a cascade run); the FMI
  cycle (set, doStep, get) as the compiled loop makes it (the FMU alone in a master, inputs held)
  and its per-call overhead (that cycle minus the law on the same held inputs); the same cycle made
  from Python (FmiSimulator's set_inputs/do_step/get_outputs, replayed) and its overhead.
The runs are interleaved in one process so the ratios are fair on a shared machine; the FMU
loading and the tracker's gain design (one-off) are excluded by timing the loop only.
--clock cpu times with the process's CPU clock instead of the wall clock: on a machine
shared with other work the CPU time of this single-threaded process is the steadier figure
(a real-time factor is then "simulated seconds per CPU second").
With --memory-minutes M it also samples the resident memory over M simulated minutes.
Every run is repeated in --rounds interleaved rounds (default 3) and the fastest is reported.
Run: .venv/bin/python benchmarks/cascade.py [--stop-time S] [--rounds N] [--clock wall|cpu] [--memory-minutes M]
"""

from __future__ import annotations

import argparse
import ctypes
import functools
import json
import os
import subprocess
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from _common import fmu_dir

from forklift_cosim.orchestration.engine import compiled as compiled_loop
from forklift_cosim.orchestration.engine.execution import Execution
from forklift_cosim.orchestration.engine.master import Master
from forklift_cosim.orchestration.engine.observer import Observer
from forklift_cosim.orchestration.engine.recorder import McapRecorder
from forklift_cosim.orchestration.engine.simulators import FmiSimulator
from forklift_cosim.orchestration.forklift.app import prepare_system
from forklift_cosim.orchestration.forklift.metrics import MetricsObserver
from forklift_cosim.orchestration.forklift.reference import InProcessSimulator
from forklift_cosim.orchestration.forklift.scene import ForkliftDrawing

TICK_NS = 100_000  # the default cascade's base tick (10 kHz)
CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}
clock = time.perf_counter  # set by --clock


class LoopClock(Observer):
    """Wall time of the stepping loop alone: from start() to finish()."""

    def start(self, run):
        self.started = clock()

    def finish(self, status):
        self.elapsed = clock() - self.started


class MemorySampler(Observer):
    """Resident set size every 10 simulated seconds."""

    def subscriptions(self, run):
        slowest = max(range(len(run.components)), key=lambda i: run.components[i].period_ns)
        self.samples = []
        return {slowest: max(1, round(10e9 / run.components[slowest].period_ns))}

    def on_step(self, component, t_ns, inputs, outputs):
        with open("/proc/self/statm") as statm:
            rss_pages = int(statm.read().split()[1])
        self.samples.append((round(t_ns * 1e-9), round(rss_pages * os.sysconf("SC_PAGE_SIZE") / 2**20, 1)))


class CapturingSimulator(InProcessSimulator):
    """The reference simulator, keeping every step's (t, h, inputs) for the replays."""

    captured: dict[str, list] = {}

    def set_inputs(self, values):
        self._last = list(values)
        super().set_inputs(values)

    def do_step(self, time_, step):
        CapturingSimulator.captured.setdefault(self.name, []).append((time_, step, self._last))
        super().do_step(time_, step)


IDLE_FMI_C = r"""
#include <stddef.h>
int idle_set(void *c, const unsigned *vr, size_t n, const void *v) { (void)c; (void)vr; (void)n; (void)v; return 0; }
int idle_get_real(void *c, const unsigned *vr, size_t n, double *v) {
    (void)c; (void)vr; for (size_t k = 0; k < n; k++) v[k] = 0.0; return 0;
}
int idle_get_int(void *c, const unsigned *vr, size_t n, int *v) {
    (void)c; (void)vr; for (size_t k = 0; k < n; k++) v[k] = 0; return 0;
}
int idle_get_string(void *c, const unsigned *vr, size_t n, const char **v) {
    (void)c; (void)vr; for (size_t k = 0; k < n; k++) v[k] = ""; return 0;
}
int idle_do_step(void *c, double t, double h, int no_prior) { (void)c; (void)t; (void)h; (void)no_prior; return 0; }
"""
_IDLE_NAMES = {"fmi2SetReal": "idle_set", "fmi2SetInteger": "idle_set", "fmi2SetBoolean": "idle_set",
               "fmi2GetReal": "idle_get_real", "fmi2GetInteger": "idle_get_int", "fmi2GetBoolean": "idle_get_int",
               "fmi2SetString": "idle_set", "fmi2GetString": "idle_get_string", "fmi2DoStep": "idle_do_step"}


@functools.cache
def idle_fmi() -> ctypes.CDLL:
    """FMI set/get/doStep functions that do nothing, for the compiled loop's master measured alone."""
    directory = Path(tempfile.mkdtemp(prefix="idle_fmi_"))
    source, library = directory / "idle_fmi.c", directory / "idle_fmi.so"
    source.write_text(IDLE_FMI_C)
    subprocess.run(["cc", "-O2", "-shared", "-fPIC", "-o", str(library), str(source)], check=True)
    return ctypes.CDLL(str(library))


class IdleSimulator(FmiSimulator):
    """The FMU's interface and nothing else: what the master costs on its own, with either tick
    loop (the compiled one calls FMI functions that do nothing)."""

    def initialize(self, parameters, inputs, start_time):
        self._zeros = [0.0] * len(self.output_names)
        self._idle = idle_fmi()
        self._bind_groups(self._idle_function)

    def _idle_function(self, name: str):
        function = getattr(self._idle, _IDLE_NAMES[name])
        function.restype = ctypes.c_int
        return function

    def compiled_parts(self):
        return self._compiled_parts(lambda name: ctypes.cast(self._idle_function(name), ctypes.c_void_p).value,
                                    0, False)

    def set_inputs(self, values):
        pass

    def do_step(self, time_, step):
        pass

    def get_outputs(self):
        return self._zeros[:]

    def terminate(self):
        pass


def timed_run(system, directory, *, record: Path | None = None, factory=FmiSimulator, metrics=True, extra=(),
              loop: str = "auto"):
    """The loop's time of one run; `loop` chooses the master's tick loop (engine/compiled.py)."""
    previous = os.environ.get(compiled_loop.MODE_VARIABLE)
    os.environ[compiled_loop.MODE_VARIABLE] = loop
    try:
        return _timed_run(system, directory, record, factory, metrics, extra)
    finally:
        if previous is None:
            os.environ.pop(compiled_loop.MODE_VARIABLE)
        else:
            os.environ[compiled_loop.MODE_VARIABLE] = previous


def _timed_run(system, directory, record, factory, metrics, extra):
    clock = LoopClock()
    observers = [clock, *([MetricsObserver()] if metrics else []), *extra]
    # the truck drawn as `forklift-cosim run` draws it (the recording's scene)
    execution = Execution(system, fmu_dir=directory, simulator_factory=factory, drawing=ForkliftDrawing())
    if record is not None:
        observers.append(McapRecorder(record))
    execution.run(observers=observers)
    return clock.elapsed


def _pass_us(function, samples) -> float:
    """Mean time per sample [us] of one pass over the samples."""
    start = clock()
    for sample in samples:
        function(*sample)
    return (clock() - start) / len(samples) * 1e6


def compiled_cycle_us(fmu: FmiSimulator, period_ns: int, steps: int) -> float:
    """One FMI cycle (set, doStep, get) made by the compiled master loop, per step [us]: the FMU
    alone in a master, its inputs held at the last values it was given."""
    master = Master([fmu], [period_ns], [], names=[fmu.name], input_starts=[list(fmu._in_val)])
    start = clock()
    master.run(steps * period_ns)
    elapsed = clock() - start
    assert master.loop == "compiled", master.loop
    return elapsed / steps * 1e6


def component_costs(system, directory, steps: int, rounds: int = 5) -> dict:
    """Per component: law, FmuBase and FMI-cycle cost per step [us], on captured inputs."""
    CapturingSimulator.captured = {}
    capture_stop = min(system.stop_time_ns, 2_000_000_000)
    execution = Execution(replace(system, stop_time_ns=capture_stop), fmu_dir=directory,
                          simulator_factory=CapturingSimulator.factory)
    execution.run()
    costs = {}
    for component in system.components:
        name = component.name
        samples = CapturingSimulator.captured[name][:steps]
        made = {}
        for layer, factory in (("in_process", InProcessSimulator.factory), ("fmi", FmiSimulator)):
            simulator = execution.simulators[name]
            fresh = factory(name, Path(directory) / f"{component.fmu}.fmu")
            fresh.configure(simulator.input_names, simulator.output_names)
            fresh.initialize(execution.parameters[name], execution.input_starts[name], 0.0)
            made[layer] = fresh
        instance = made["in_process"].instance
        # a second in-process instance for the full FmuBase cycle (the first one's state runs ahead)
        base_sim = InProcessSimulator.factory(name, Path(directory) / f"{component.fmu}.fmu")
        base_sim.configure(made["fmi"].input_names, made["fmi"].output_names)
        base_sim.initialize(execution.parameters[name], execution.input_starts[name], 0.0)
        base = base_sim.instance
        in_vr, out_vr = base_sim._in_vr, base_sim._out_vr
        fmi = made["fmi"]

        def base_cycle(t, h, u):
            base.set_real(in_vr, u)
            base.do_step(t, h)
            base.get_real(out_vr)

        inputs_slice = base._inputs

        def base_step(t, h, u):  # what the FMI path still runs in Python: the inputs land, do_step
            base._values[inputs_slice] = u
            base.do_step(t, h)

        def fmi_cycle(t, h, u):
            fmi.set_inputs(u)
            fmi.do_step(t, h)
            fmi.get_outputs()

        # The law takes every input in its table's order (Booleans and Enumerations too), the master
        # sets only the Real inputs it drives: complete each sample once, before the timed passes.
        law_samples = []
        for t, h, u in samples:
            base.set_real(in_vr, u)
            law_samples.append((t, h, list(base._values[inputs_slice])))

        # Interleaved passes, the minimum of each: the least disturbed by the machine's other load.
        passes: dict[str, list[float]] = {"law": [], "step": [], "full": [], "cycle": []}
        for _ in range(rounds):
            passes["law"].append(_pass_us(lambda t, h, u: instance.step(t, h, u), law_samples))
            passes["step"].append(_pass_us(base_step, samples))
            passes["full"].append(_pass_us(base_cycle, samples))
            passes["cycle"].append(_pass_us(fmi_cycle, samples))
        law, step, full, cycle = (min(passes[k]) for k in ("law", "step", "full", "cycle"))
        # the law on the inputs the compiled cycle holds (the last sample's), then that cycle
        held = [law_samples[-1]] * len(law_samples)
        held_law = min(_pass_us(lambda t, h, u: instance.step(t, h, u), held) for _ in range(rounds))
        compiled = min(compiled_cycle_us(fmi, component.period_ns, len(samples)) for _ in range(rounds)) \
            if fmi._real_inputs and compiled_loop.available() is None else None
        fmi.terminate()
        costs[name] = {"model": component.fmu, "steps_per_tick": TICK_NS / component.period_ns,
                       "law_us": law, "fmu_base_us": step - law, "c_bridge_us": cycle - step, "fmi_cycle_us": cycle,
                       "in_process_get_set_us": full - step,
                       "compiled_cycle_us": compiled, "held_law_us": held_law}
    return costs


def with_current_loops_at(system, rate_hz: int):
    period = round(1e9 / rate_hz)
    return replace(system, components=tuple(replace(c, period_ns=period) if c.fmu == "CurrentLoop" else c
                                            for c in system.components))


# main is 112 lines on purpose: the runs, the ablation and the JSON read top to bottom as the method.
def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-time", type=float, default=30.0, help="simulated seconds per run")
    parser.add_argument("--replay-steps", type=int, default=4000, help="captured steps replayed per component")
    parser.add_argument("--memory-minutes", type=float, default=0.0,
                        help="also sample memory over this many simulated minutes (recording on)")
    parser.add_argument("--rounds", type=int, default=3,
                        help="interleaved rounds of every run; the fastest of each is reported")
    parser.add_argument("--clock", choices=sorted(CLOCKS), default="wall",
                        help="wall clock (default), or the process's CPU time on a shared machine")
    args = parser.parse_args()
    global clock
    clock = CLOCKS[args.clock]
    directory = fmu_dir()
    system = prepare_system("forklift", stop_time=args.stop_time, assignments=["tracker.path=figure_eight"])
    fast = with_current_loops_at(system, 20_000)
    sim = args.stop_time
    ticks = round(sim * 1e9 / TICK_NS)
    with tempfile.TemporaryDirectory() as tmp:
        # warm-up (first-call costs of the libraries, the page cache), not timed
        warm = replace(system, stop_time_ns=min(system.stop_time_ns, 1_000_000_000))
        timed_run(warm, directory, record=Path(tmp) / "warm.mcap")
        timed_run(warm, directory, factory=InProcessSimulator.factory)
        runs = {
            "bare": lambda: timed_run(system, directory),
            "bare_python": lambda: timed_run(system, directory, loop="python"),
            "recorded": lambda: timed_run(system, directory, record=Path(tmp) / "trace.mcap"),
            "recorded_python": lambda: timed_run(system, directory, record=Path(tmp) / "trace_python.mcap",
                                                 loop="python"),
            "reference": lambda: timed_run(system, directory, factory=InProcessSimulator.factory),
            "fast_recorded": lambda: timed_run(fast, directory, record=Path(tmp) / "fast.mcap"),
            "fast_reference": lambda: timed_run(fast, directory, factory=InProcessSimulator.factory),
            "master_alone": lambda: timed_run(system, directory, factory=IdleSimulator),
            "master_alone_python": lambda: timed_run(system, directory, factory=IdleSimulator, loop="python"),
        }
        # Interleaved rounds, the fastest of each: the run least disturbed by the machine's other load.
        times: dict[str, list[float]] = {name: [] for name in runs}
        rounds_of_costs = []
        for _ in range(args.rounds):
            for name, run in runs.items():
                times[name].append(run())
            rounds_of_costs.append(component_costs(system, directory, args.replay_steps))
        # per component and figure, the fastest round (the same rule as the runs)
        costs = {name: {key: (min(r[name][key] for r in rounds_of_costs) if isinstance(value, float) else value)
                        for key, value in cost.items()} for name, cost in rounds_of_costs[0].items()}
        best = {name: min(values) for name, values in times.items()}
        bare, bare_python, recorded, recorded_python = (best[k] for k in ("bare", "bare_python", "recorded",
                                                                          "recorded_python"))
        reference, fast_recorded, fast_reference = (best[k] for k in ("reference", "fast_recorded", "fast_reference"))
        master_alone, master_alone_python = best["master_alone"], best["master_alone_python"]
        trace_bytes = (Path(tmp) / "trace.mcap").stat().st_size
        memory = None
        if args.memory_minutes > 0:
            long = prepare_system("forklift", stop_time=60 * args.memory_minutes,
                                  assignments=["tracker.path=figure_eight"])
            sampler = MemorySampler()
            timed_run(long, directory, record=Path(tmp) / "long.mcap", extra=[sampler])
            memory = {"rss_mib_by_sim_time_s": sampler.samples,
                      "growth_mib_after_first_minute": round(sampler.samples[-1][1] - sampler.samples[
                          min(6, len(sampler.samples) - 1)][1], 1)}
    # Ablation: each part measured on its own; what the bare run adds to them is the rest.
    law = sum(c["law_us"] * c["steps_per_tick"] for c in costs.values())
    fmu_base = sum(c["fmu_base_us"] * c["steps_per_tick"] for c in costs.values())
    master = master_alone / ticks * 1e6
    split = {"law": law, "fmu_base": fmu_base, "c_bridge": bare / ticks * 1e6 - law - fmu_base - master,
             "master": master, "recording": (recorded - bare) / ticks * 1e6}
    # The same with the Python tick loop: its master measured alone, the C bridge from the replays.
    master = master_alone_python / ticks * 1e6
    fmi_layer = bare_python / ticks * 1e6 - master - law
    bridge = sum(c["c_bridge_us"] * c["steps_per_tick"] for c in costs.values())
    python_split = {"law": law, "fmu_base": fmi_layer - bridge, "c_bridge": bridge, "master": master,
                    "recording": (recorded_python - bare_python) / ticks * 1e6}
    models: dict[str, dict] = {}
    for c in costs.values():
        compiled = c["compiled_cycle_us"]
        models.setdefault(c["model"], {
            "law_us": round(c["law_us"], 3),
            "compiled_cycle_us": None if compiled is None else round(compiled, 3),
            "per_call_overhead_us": None if compiled is None else round(compiled - c["held_law_us"], 3),
            "python_host_cycle_us": round(c["fmi_cycle_us"], 3),
            "python_host_overhead_us": round(c["fmi_cycle_us"] - c["law_us"], 3)})
    result = {
        "benchmark": "cascade",
        "load_average": os.getloadavg(),
        "simulated_s": sim,
        "rates_hz": {c.name: 1e9 / c.period_ns for c in system.components},
        "fmi_no_recording": {"loop_s": round(bare, 3), "real_time_factor": round(sim / bare, 2)},
        "fmi_recording": {"loop_s": round(recorded, 3), "real_time_factor": round(sim / recorded, 2),
                          "trace_mib": round(trace_bytes / 2**20, 2)},
        "python_loop": {"fmi_no_recording_real_time_factor": round(sim / bare_python, 2),
                        "fmi_recording_real_time_factor": round(sim / recorded_python, 2),
                        "compiled_speedup_recording": round(recorded_python / recorded, 2)},
        "recording_overhead": round(recorded / bare - 1, 3),
        "monolithic_reference": {"loop_s": round(reference, 3), "real_time_factor": round(sim / reference, 2)},
        "ratio_fmi_to_reference": round(bare / reference, 2),
        "current_loops_20khz": {"fmi_recording_real_time_factor": round(sim / fast_recorded, 2),
                                "reference_real_time_factor": round(sim / fast_reference, 2),
                                "ratio_fmi_recording_to_reference": round(fast_recorded / fast_reference, 2)},
        "clock": args.clock,
        "rounds": args.rounds,
        "master_loop": compiled_loop.available() or "compiled",
        "tick_split_us": {**{k: round(v, 2) for k, v in split.items()}, "sum": round(sum(split.values()), 2),
                          "measured_recorded_tick": round(recorded / ticks * 1e6, 2)},
        "python_loop_tick_split_us": {**{k: round(v, 2) for k, v in python_split.items()},
                                      "sum": round(sum(python_split.values()), 2),
                                      "measured_recorded_tick": round(recorded_python / ticks * 1e6, 2)},
        "per_model": models,
        "per_component": {n: {k: (round(v, 3) if isinstance(v, float) else v) for k, v in c.items()}
                          for n, c in costs.items()},
        "memory": memory,
    }
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
