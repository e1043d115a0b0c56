"""The default cascade with 10 kHz current loops: speed through FMI, with and without recording.

Prints JSON with, for a run of --stop-time simulated seconds (default 60):
- wall time and real-time factor, through FMI without and with MCAP recording;
- the ratio to the monolithic reference (the same FMU classes stepped in-process, no FMI);
- the share of the loop's time spent in FMU calls (doStep, and set/get) against the
  orchestration's own overhead, from a run whose simulators time every call;
and with --memory-minutes M, the resident memory sampled over M simulated minutes.
The runs are interleaved in one process so the ratios are fair on a shared machine; the FMU
loading and the tracker's gain design (one-off, ~0.5 s) are excluded by timing the loop only.
Run: .venv/bin/python benchmarks/cascade.py [--stop-time S] [--memory-minutes M]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from _common import fmu_dir

from forklift_cosim.orchestration.engine.execution import Execution
from forklift_cosim.orchestration.forklift.metrics import MetricsObserver
from forklift_cosim.orchestration.engine.observer import Observer
from forklift_cosim.orchestration.engine.recorder import McapRecorder
from forklift_cosim.orchestration.forklift.reference import InProcessSimulator
from forklift_cosim.orchestration.forklift.app import prepare_system
from forklift_cosim.orchestration.engine.simulators import FmiSimulator


class LoopClock(Observer):
    """Wall time of the stepping loop alone: from start() to finish()."""

    def start(self, run):
        self.started = time.perf_counter()

    def finish(self, status):
        self.elapsed = time.perf_counter() - self.started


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


CALL_TIME: dict[str, float] = defaultdict(float)


class TimedFmiSimulator(FmiSimulator):
    def set_inputs(self, values):
        start = time.perf_counter()
        super().set_inputs(values)
        CALL_TIME["set_get"] += time.perf_counter() - start

    def do_step(self, t, h):
        start = time.perf_counter()
        super().do_step(t, h)
        CALL_TIME["do_step"] += time.perf_counter() - start

    def get_outputs(self):
        start = time.perf_counter()
        outputs = super().get_outputs()
        CALL_TIME["set_get"] += time.perf_counter() - start
        return outputs


def timed_run(system, directory, *, record: Path | None = None, factory=FmiSimulator, extra=()):
    clock = LoopClock()
    observers = [clock, MetricsObserver(), *extra]
    execution = Execution(system, fmu_dir=directory, simulator_factory=factory)
    if record is not None:
        observers.append(McapRecorder(record, plant_component=execution.plant))
    execution.run(observers=observers)
    return clock.elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-time", type=float, default=60.0, help="simulated seconds per run")
    parser.add_argument("--memory-minutes", type=float, default=0.0,
                        help="also sample memory over this many simulated minutes (recording on)")
    args = parser.parse_args()
    directory = fmu_dir()
    system = prepare_system("forklift", stop_time=args.stop_time, assignments=["tracker.path=figure_eight"])
    with tempfile.TemporaryDirectory() as tmp:
        bare = timed_run(system, directory)
        recorded = timed_run(system, directory, record=Path(tmp) / "trace.mcap")
        trace_bytes = (Path(tmp) / "trace.mcap").stat().st_size
        reference = timed_run(system, directory, factory=InProcessSimulator.factory)
        CALL_TIME.clear()
        instrumented = timed_run(system, directory, factory=TimedFmiSimulator)
        memory = None
        if args.memory_minutes > 0:
            long = prepare_system("forklift", stop_time=60 * args.memory_minutes,
                                  assignments=["tracker.path=figure_eight"])
            sampler = MemorySampler()
            timed_run(long, directory, record=Path(tmp) / "long.mcap", extra=[sampler])
            memory = {"rss_mib_by_sim_time_s": sampler.samples,
                      "growth_mib_after_first_minute": round(sampler.samples[-1][1] - sampler.samples[
                          min(6, len(sampler.samples) - 1)][1], 1)}
    sim = args.stop_time
    fmi_share = (CALL_TIME["do_step"] + CALL_TIME["set_get"]) / instrumented
    result = {
        "benchmark": "cascade",
        "simulated_s": sim,
        "rates_hz": {c.name: 1e9 / c.period_ns for c in system.components},
        "fmi_no_recording": {"wall_s": round(bare, 3), "real_time_factor": round(sim / bare, 2)},
        "fmi_recording": {"wall_s": round(recorded, 3), "real_time_factor": round(sim / recorded, 2),
                          "trace_mib": round(trace_bytes / 2**20, 2)},
        "recording_overhead": round(recorded / bare - 1, 3),
        "monolithic_reference": {"wall_s": round(reference, 3), "real_time_factor": round(sim / reference, 2)},
        "ratio_fmi_to_reference": round(bare / reference, 2),
        "time_share_instrumented_run": {
            "fmu_do_step": round(CALL_TIME["do_step"] / instrumented, 3),
            "fmu_set_get": round(CALL_TIME["set_get"] / instrumented, 3),
            "orchestration": round(1 - fmi_share, 3),
        },
        "memory": memory,
    }
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
