"""Recording with the Foxglove SDK's MCAP writer against today's McapRecorder, side by side in one run.

Both write the same 600k signal messages (10 components x 60k steps, 4 inputs + 20 outputs,
the synthetic run of benchmarks/recording.py) as JSON with the same JSON schemas into zstd
chunks of 1 MiB, and both files are read back with Trace to check they hold every message.

- recorder_seconds: McapRecorder on McapFileWriter (the python `mcap` Writer), start + every
  on_step + finish, as before the SDK;
- recorder_on_sdk_seconds: the same McapRecorder on SdkWriter, its default when the SDK is installed;
- raw_mcap_writer_seconds: a bare loop of orjson + the python `mcap` Writer (recording.py's floor);
- sdk_seconds: the SDK (foxglove-sdk, a Rust core): one Channel per component in a private
  Context, each row serialised with orjson (the SDK's own dict path uses json.dumps) and
  handed over with Channel.log(bytes, log_time=...); zstd on the SDK's default threads;
- sdk_single_thread_seconds: the same with compression_threads=0, as on a loaded 2-core machine;
- sdk_seconds is a bare loop too: sdk_over_raw_mcap_writer compares the two writers alone.

Run: .venv/bin/python benchmarks/recording_sdk.py [--steps N] [--outputs N]  (needs the `live` extra)
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from importlib import metadata as package_metadata
from pathlib import Path

import orjson

from forklift_cosim.orchestration.engine.recorder import SIGNALS_TOPIC_PREFIX, McapFileWriter, signal_schema
from forklift_cosim.orchestration.engine.sdk_writer import SdkWriter
from forklift_cosim.orchestration.trace.reader import Trace

from recording import COMPONENTS, INPUTS, PERIOD_NS, raw_writer, record, synthetic_run


def sdk_record(path: Path, steps: int, outputs: int, threads: int | None) -> float:
    import foxglove

    run = synthetic_run(steps, outputs)
    inputs = [0.1 * i for i in range(INPUTS)]
    begin = time.perf_counter()
    context = foxglove.Context()
    options = foxglove.mcap.MCAPWriteOptions(compression=foxglove.mcap.MCAPCompression.Zstd,
                                             chunk_size=1 << 20, compression_threads=threads)
    writer = foxglove.open_mcap(path, allow_overwrite=True, context=context, writer_options=options)
    writers = []
    for component in run.components:
        schema = signal_schema(component)
        channel = foxglove.Channel(SIGNALS_TOPIC_PREFIX + component.name, context=context, message_encoding="json",
                                   schema=foxglove.Schema(name=schema["title"], encoding="jsonschema",
                                                          data=orjson.dumps(schema)))
        keys = ("t", *component.input_names, *component.output_names)
        writers.append((channel.log, keys))
    dumps = orjson.dumps
    for step in range(1, steps + 1):
        t_ns = step * PERIOD_NS
        values = [step * 1e-3 + 0.123456789 * i for i in range(outputs)]
        for log, keys in writers:
            log(dumps(dict(zip(keys, (t_ns / 1e9, *inputs, *values)))), log_time=t_ns)
    writer.close()
    return time.perf_counter() - begin


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=60_000, help="steps per component (default 60000)")
    parser.add_argument("--outputs", type=int, default=20, help="outputs per component (default 20)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        paths = {name: Path(folder) / f"{name}.mcap" for name in ("recorder", "recorder_sdk", "raw", "sdk", "sdk1")}
        recorder_seconds, _ = record(paths["recorder"], args.steps, args.outputs, writer_factory=McapFileWriter)
        recorder_sdk_seconds, _ = record(paths["recorder_sdk"], args.steps, args.outputs, writer_factory=SdkWriter)
        raw_seconds = raw_writer(paths["raw"], args.steps, args.outputs)
        sdk_seconds = sdk_record(paths["sdk"], args.steps, args.outputs, threads=None)
        sdk1_seconds = sdk_record(paths["sdk1"], args.steps, args.outputs, threads=0)
        counts = {}
        for name, path in paths.items():
            if name == "raw":  # schema-less: not a trace
                continue
            data = Trace(path).all_signals()
            counts[name] = sum(len(columns["t"]) for columns in data.values())
        sizes = {name: path.stat().st_size for name, path in paths.items()}
    messages = args.steps * COMPONENTS
    assert all(count == messages for count in counts.values()), counts
    print(json.dumps({
        "messages": messages,
        "values_per_message": 1 + INPUTS + args.outputs,
        "foxglove_sdk": package_metadata.version("foxglove-sdk"),
        "recorder_seconds": round(recorder_seconds, 3),
        "recorder_on_sdk_seconds": round(recorder_sdk_seconds, 3),
        "recorder_on_sdk_over_recorder": round(recorder_sdk_seconds / recorder_seconds, 2),
        "raw_mcap_writer_seconds": round(raw_seconds, 3),
        "sdk_seconds": round(sdk_seconds, 3),
        "sdk_single_thread_seconds": round(sdk1_seconds, 3),
        "sdk_over_raw_mcap_writer": round(sdk_seconds / raw_seconds, 2),
        "recorder_bytes": sizes["recorder"],
        "recorder_on_sdk_bytes": sizes["recorder_sdk"],
    }, indent=2))


if __name__ == "__main__":
    main()
