"""`trace diff` on the traces of every shipped system: the built-in cascade with each tracker
(whose trace holds the tracker's `path_geometry` String, and for PathMPC Integers and Enumerations).
Diffed with itself, each is clean; a copy with one value changed is caught, a String included.
The foreign-FMU systems: tests/integration/test_generic_fmus.py."""

from __future__ import annotations

from pathlib import Path

import orjson
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from forklift_cosim.orchestration.cli import main
from forklift_cosim.orchestration.forklift.app import prepare_system, run_system
from forklift_cosim.orchestration.forklift.roles import TRACKER_KEYS
from forklift_cosim.orchestration.trace.compare import diff
from forklift_cosim.orchestration.trace.reader import Trace

STOP_S = 0.1


def changed_copy(source: Path, target: Path, topic: str, key: str, value, at_ns: int) -> None:
    """A copy of the trace with `key` of the `topic` message at `at_ns` set to `value`, all else as it was."""
    with open(source, "rb") as stream, open(target, "wb") as out:
        reader, writer = make_reader(stream), Writer(out, compression=CompressionType.ZSTD)
        writer.start()
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if schema is not None and schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = writer.register_channel(channel.topic, channel.message_encoding,
                                                               schemas.get(channel.schema_id, 0), channel.metadata)
            data = message.data
            if channel.topic == topic and message.log_time == at_ns:
                data = orjson.dumps({**orjson.loads(data), key: value})
            writer.add_message(channels[channel.id], message.log_time, data, message.publish_time)
        for record in reader.iter_metadata():
            writer.add_metadata(record.name, record.metadata)
        writer.finish()


@pytest.fixture(scope="module", params=TRACKER_KEYS)
def shipped_trace(request, fmu_dir, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp(request.param) / "trace.mcap"
    system = prepare_system("forklift", stop_time=STOP_S, tracker=request.param)
    assert run_system(system, trace_path=path, fmu_dir=fmu_dir).status == "ok"
    return path


def test_a_shipped_systems_trace_diffed_with_itself_is_clean(shipped_trace):
    result = diff(shipped_trace, shipped_trace)
    assert result.ok, result.text()
    assert {"Real", "Boolean", "String"} <= {d.fmi_type for d in result.signals}
    assert main(["trace", "diff", str(shipped_trace), str(shipped_trace)]) == 0


def test_a_changed_string_in_a_shipped_systems_trace_is_caught(shipped_trace, tmp_path, capsys):
    trace = Trace(shipped_trace)
    tracker = trace.signals("tracker")
    text = "path_geometry"  # every tracker's: the path it follows, as text
    assert trace.types("tracker")[text] == "String"
    at_ns = round(tracker["t"][2] * 1e9)
    changed = tmp_path / "changed.mcap"
    changed_copy(shipped_trace, changed, "/signals/tracker", text, tracker[text][2] + " ", at_ns)
    assert main(["trace", "diff", str(shipped_trace), str(changed), "--tol", "1"]) == 1
    out = capsys.readouterr().out
    assert f"DIFFERS tracker.{text} (String): 1 of {len(tracker['t'])} samples differ, first at t = " \
           f"{at_ns / 1e9:.6g} s" in out and "1 beyond tolerance" in out, out
