"""Traces after a kill: `trace recover` and the note that a killed run left one.

A run writes its trace as `<trace>.<pid>.partial` and renames it at the end (engine/recorder.py). A
process killed outright (SIGKILL, the OOM killer, a power cut) never gets there: the .partial stays,
without summary or footer, its last chunk cut off. The reader reads such a file up to its last
complete message (reader.salvaged_records); `recover` writes that as a complete trace:

- every schema, channel, metadata record, attachment and message the file holds, in file order;
- a warning on /events at the last message's time, and metadata `status` = "killed", so that the
  trace says how it ended, as a finished one does;
- written beside it as `<trace>` (the name without `.<pid>.partial`) unless that exists, through a
  partial file and a rename; the .partial and the dead process's `<trace>.lock` are removed after.

The next run to the same trace warns about each .partial of it whose process is gone
(engine/files.leftover_partials, engine/run.py), so none is left behind silently.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import orjson

from forklift_cosim.orchestration.engine import foxglove
from forklift_cosim.orchestration.engine.errors import TraceError
from forklift_cosim.orchestration.engine.files import PARTIAL_NAME, partial_path
from forklift_cosim.orchestration.engine.recorder import EVENTS_TOPIC, McapFileWriter
from forklift_cosim.orchestration.trace.reader import Trace

KILLED_STATUS = "killed"


@dataclass(frozen=True)
class Recovered:
    path: Path  # the complete trace written
    messages: int
    end_s: float  # the last message's time
    removed: tuple[Path, ...]  # the .partial and the stale lock, unless kept


def default_target(partial: Path) -> Path:
    """`<trace>` for `<trace>.<pid>.partial`, else `<name>.recovered.mcap`."""
    match = PARTIAL_NAME.fullmatch(partial.name)
    return partial.with_name(match["target"] if match else f"{partial.stem}.recovered.mcap")


def recover(path: str | Path, out: str | Path | None = None, *, keep: bool = False) -> Recovered:
    """Write the unfinished trace `path` as a complete one (module docstring); TraceError if it is not one."""
    path = Path(path)
    trace = Trace(path)
    if trace.is_complete():
        raise TraceError(f"{path}: the trace is complete; there is nothing to recover")
    target = Path(out) if out is not None else default_target(path)
    if target.exists():
        raise TraceError(f"{target}: exists; give another --out for the trace recovered from {path}")
    temporary = partial_path(target)
    try:
        messages, end_ns = _copy(trace, temporary)
        os.replace(temporary, target)
    except OSError as error:
        temporary.unlink(missing_ok=True)
        raise TraceError(f"{target}: cannot write the recovered trace: {error.strerror or error}") from None
    removed: list[Path] = []
    if not keep:
        path.unlink()
        removed.append(path)
        match = PARTIAL_NAME.fullmatch(path.name)
        if match is not None:
            lock = path.with_name(f"{match['target']}.lock")
            if lock.is_file() and lock.read_text().strip() == match["pid"]:
                lock.unlink()  # the killed writer's; a live writer's lock holds another pid
                removed.append(lock)
    return Recovered(target, messages, end_ns / 1e9, tuple(removed))


def _copy(trace: Trace, target: Path) -> tuple[int, int]:
    """Every record of the unfinished `trace` into a complete MCAP file; (messages, last time [ns])."""
    from mcap.records import Attachment, Channel, Message, Metadata, Schema

    writer = McapFileWriter(target)
    try:
        writer.start(library="forklift-cosim trace recover")
        schemas: dict[int, int] = {}  # id in the file -> id in the copy
        channels: dict[int, int] = {}
        events_channel = None
        messages, end_ns = 0, 0
        for record in trace._records():
            if isinstance(record, Schema):
                schemas[record.id] = writer.register_schema(record.name, record.encoding, record.data)
            elif isinstance(record, Channel):
                channels[record.id] = writer.register_channel(record.topic, record.message_encoding,
                                                              schemas.get(record.schema_id, 0), dict(record.metadata))
                if record.topic == EVENTS_TOPIC:
                    events_channel = channels[record.id]
            elif isinstance(record, Message) and record.channel_id in channels:
                writer.add_message(channels[record.channel_id], record.log_time, record.data, record.publish_time,
                                   record.sequence)
                messages, end_ns = messages + 1, max(end_ns, record.log_time)
            elif isinstance(record, Metadata) and record.name != "status":
                writer.add_metadata(record.name, dict(record.metadata))
            elif isinstance(record, Attachment):
                writer.add_attachment(record.create_time, record.log_time, record.name, record.media_type, record.data)
        note = (f"trace recovered from {trace.path.name}: its writer stopped without finishing (killed) after "
                f"t = {end_ns / 1e9:.6g} s; what it had not written is lost")
        if events_channel is None:  # the SDK writes a channel with its first message: /events may have none yet
            schema = writer.register_schema(foxglove.LOG_SCHEMA["title"], "jsonschema", orjson.dumps(foxglove.LOG_SCHEMA))
            events_channel = writer.register_channel(EVENTS_TOPIC, "json", schema, {})
        writer.add_message(events_channel, end_ns, orjson.dumps(foxglove.log(end_ns, "warning", "recorder", note)),
                           end_ns)
        writer.add_metadata("status", {"status": KILLED_STATUS, "end_time_ns": str(end_ns), "note": note})
        writer.finish()
    finally:
        writer.close()
    return messages, end_ns
