"""Cost of recording a trace: McapRecorder writing 600k signal messages (10 components x 60k steps).

Prints one JSON object:
- record_seconds: wall time of start + every on_step + finish (file closed and complete);
- on_step_us: median per-call cost of on_step over the run, from blocks of 1000 calls;
- bytes, bytes_per_message: the finished file's size;
- raw_writer_seconds: the same messages written by a bare loop (dict, orjson, mcap Writer with
  zstd), the floor the recorder's own overhead is measured against (recorder_over_raw);
- read_seconds: Trace.all_signals reading every component back in one pass.

Each component has 4 inputs and 20 outputs (about the plant's size; --outputs 2 gives the
small messages of the recorder's earlier measured figure). None is the plant, so /tf and /scene are not
written (their cost is two messages per 40 ms of simulated time).

Run: .venv/bin/python benchmarks/recording.py [--steps N] [--outputs N]
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import orjson
from mcap.writer import CompressionType, Writer

from forklift_cosim.orchestration.engine.observer import ComponentInfo, RunInfo
from forklift_cosim.orchestration.engine.recorder import McapRecorder
from forklift_cosim.orchestration.trace.reader import Trace

COMPONENTS = 10
INPUTS = 4
PERIOD_NS = 10_000_000  # 100 Hz: recorded every step
BLOCK = 1000


def synthetic_run(steps: int, outputs: int) -> RunInfo:
    components = tuple(
        ComponentInfo(
            name=f"c{index}", model_name="Synthetic", period_ns=PERIOD_NS,
            input_names=tuple(f"in{i}" for i in range(INPUTS)),
            output_names=tuple(f"out{i}" for i in range(outputs)),
            units={f"out{i}": "m" for i in range(outputs)},
        )
        for index in range(COMPONENTS)
    )
    return RunInfo("synthetic", components, PERIOD_NS, steps * PERIOD_NS)


def record(path: Path, steps: int, outputs: int) -> tuple[float, list[float]]:
    run = synthetic_run(steps, outputs)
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
        values = [step * 1e-3 + 0.123456789 * i for i in range(outputs)]
        for component in range(COMPONENTS):
            recorder.on_step(component, t_ns, inputs, values)
        calls += COMPONENTS
        if calls >= BLOCK:
            now = time.perf_counter()
            block_costs.append((now - block_start) / calls * 1e6)
            block_start, calls = now, 0
    recorder.finish("ok")
    return time.perf_counter() - begin, block_costs


def raw_writer(path: Path, steps: int, outputs: int) -> float:
    """The floor: the same messages through orjson and mcap's Writer, no observer around them."""
    keys = ("t", *(f"in{i}" for i in range(INPUTS)), *(f"out{i}" for i in range(outputs)))
    inputs = [0.1 * i for i in range(INPUTS)]
    begin = time.perf_counter()
    with open(path, "wb") as stream:
        writer = Writer(stream, chunk_size=1 << 20, compression=CompressionType.ZSTD)
        writer.start()
        schema = writer.register_schema("Synthetic signals", "jsonschema", b"{}")
        channels = [writer.register_channel(f"/signals/c{index}", "json", schema) for index in range(COMPONENTS)]
        for step in range(1, steps + 1):
            t_ns = step * PERIOD_NS
            values = [step * 1e-3 + 0.123456789 * i for i in range(outputs)]
            for channel in channels:
                data = orjson.dumps(dict(zip(keys, (t_ns / 1e9, *inputs, *values))))
                writer.add_message(channel, t_ns, data, t_ns)
        writer.finish()
    return time.perf_counter() - begin


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=60_000, help="steps per component (default 60000)")
    parser.add_argument("--outputs", type=int, default=20, help="outputs per component (default 20)")
    args = parser.parse_args()
    steps = args.steps
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "bench.mcap"
        seconds, block_costs = record(path, steps, args.outputs)
        size = path.stat().st_size
        begin = time.perf_counter()
        data = Trace(path).all_signals()
        read_seconds = time.perf_counter() - begin
        raw_seconds = raw_writer(Path(folder) / "raw.mcap", steps, args.outputs)
        assert all(len(columns["t"]) == steps for columns in data.values())
    messages = steps * COMPONENTS
    print(json.dumps({
        "messages": messages,
        "values_per_message": 1 + INPUTS + args.outputs,
        "record_seconds": round(seconds, 3),
        "on_step_us": round(statistics.median(block_costs), 2),
        "raw_writer_seconds": round(raw_seconds, 3),
        "recorder_over_raw": round(seconds / raw_seconds, 2),
        "bytes": size,
        "bytes_per_message": round(size / messages, 1),
        "read_seconds": round(read_seconds, 3),
    }, indent=2))


if __name__ == "__main__":
    main()
