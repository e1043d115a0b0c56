"""Cost of recording a trace: McapRecorder writing 600k signal messages (10 components x 60k steps).

Prints one JSON object:
- record_seconds: wall time of start + every on_step + finish (file closed and complete);
- on_step_us: median per-call cost of on_step over the run, from blocks of 1000 calls;
- bytes, bytes_per_message: the finished file's size;
- read_seconds: Trace.all_signals reading every component back in one pass.

Each component has 20 outputs and 4 inputs, like the plant's larger end; none is the plant,
so /tf and /scene are not written (their cost is one message per 40 ms of simulated time).

Run: .venv/bin/python benchmarks/recording.py [--steps N]
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

from forklift_cosim.orchestration.observer import ComponentInfo, RunInfo
from forklift_cosim.orchestration.recorder import McapRecorder
from forklift_cosim.orchestration.trace import Trace

COMPONENTS = 10
INPUTS = 4
OUTPUTS = 20
PERIOD_NS = 10_000_000  # 100 Hz: recorded every step
BLOCK = 1000


def synthetic_run(steps: int) -> RunInfo:
    components = tuple(
        ComponentInfo(
            name=f"c{index}", model_name="Synthetic", period_ns=PERIOD_NS,
            input_names=tuple(f"in{i}" for i in range(INPUTS)),
            output_names=tuple(f"out{i}" for i in range(OUTPUTS)),
            units={f"out{i}": "m" for i in range(OUTPUTS)},
        )
        for index in range(COMPONENTS)
    )
    return RunInfo("synthetic", components, PERIOD_NS, steps * PERIOD_NS)


def record(path: Path, steps: int) -> tuple[float, list[float]]:
    run = synthetic_run(steps)
    recorder = McapRecorder(path)
    assert all(every == 1 for every in recorder.subscriptions(run).values())
    inputs = [0.1 * i for i in range(INPUTS)]
    block_costs = []
    begin = time.perf_counter()
    recorder.start(run)
    block_start = time.perf_counter()
    calls = 0
    for step in range(1, steps + 1):
        t_ns = step * PERIOD_NS
        outputs = [step * 1e-3 + 0.123456789 * i for i in range(OUTPUTS)]
        for component in range(COMPONENTS):
            recorder.on_step(component, t_ns, inputs, outputs)
        calls += COMPONENTS
        if calls >= BLOCK:
            now = time.perf_counter()
            block_costs.append((now - block_start) / calls * 1e6)
            block_start, calls = now, 0
    recorder.finish("ok")
    return time.perf_counter() - begin, block_costs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=60_000, help="steps per component (default 60000)")
    steps = parser.parse_args().steps
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "bench.mcap"
        seconds, block_costs = record(path, steps)
        size = path.stat().st_size
        begin = time.perf_counter()
        data = Trace(path).all_signals()
        read_seconds = time.perf_counter() - begin
        assert all(len(columns["t"]) == steps for columns in data.values())
    messages = steps * COMPONENTS
    print(json.dumps({
        "messages": messages,
        "record_seconds": round(seconds, 3),
        # Includes building the outputs list in the loop, about 1 us per call of the total.
        "on_step_us": round(statistics.median(block_costs), 2),
        "bytes": size,
        "bytes_per_message": round(size / messages, 1),
        "read_seconds": round(read_seconds, 3),
    }, indent=2))


if __name__ == "__main__":
    main()
