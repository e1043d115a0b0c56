"""Reading and inspecting MCAP traces: the Trace API and the `trace info|export|diff` commands
(`trace plot` is trace/plots.py's).

A trace is what recorder.McapRecorder writes (see its docstring for the layout). Trace reads
it as a stream, chunk by chunk, so memory stays bounded however long the run was. A file
whose writer died before finishing (no summary, no footer) is read leniently: everything up
to the last complete chunk, and `info()["complete"]` is False.

numpy, pandas and pyarrow are imported inside the functions that need them, so
building the command line (and `--help`) stays instant.
"""

from __future__ import annotations

import csv
import io
import os
import re
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO, Callable, Iterable, Iterator, TypeVar

import orjson
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.data_stream import ReadDataStream
from mcap.records import Attachment, Channel, Chunk, ChunkIndex, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from forklift_cosim.orchestration.engine.errors import TraceError
from forklift_cosim.orchestration.engine.foxglove import LOG_LEVELS
from forklift_cosim.orchestration.engine.recorder import EVENTS_TOPIC, SIGNALS_TOPIC_PREFIX, STATIC_SCENE_TOPIC

if TYPE_CHECKING:
    import numpy as np


T = TypeVar("T")  # what Trace._readable returns

MCAP_MAGIC = b"\x89MCAP0\r\n"
RECORD_HEAD = struct.Struct("<BQ")  # every MCAP record: opcode, length of what follows
DEFAULT_CHUNK_ROWS = 10_000




def _read_errors() -> tuple[type[BaseException], ...]:
    import zstandard

    return (McapError, struct.error, ValueError, EOFError, zstandard.ZstdError)


def _parsed(data: bytes) -> list:
    """The records of `data`, whole records back to back (a chunk's broken up into its records)."""
    records = []
    reader = StreamReader(io.BytesIO(data), skip_magic=True).records
    try:
        while True:
            records.append(next(reader))
    except (StopIteration, EndOfFile):
        return records


def salvaged_records(stream: BinaryIO) -> Iterator[Any]:
    """The records of an MCAP file whose writer did not finish, up to its last complete one.

    Whole records are read as they are. The last one is cut off where the writer stopped: a chunk
    still being written (the Foxglove SDK streams a chunk's compressed data to the file as it goes,
    its length fields left at all ones until the chunk is full) gives the records that its zstd
    data on disk decompresses to, up to the last complete one; any other cut record is lost.
    """
    if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
        raise TraceError(f"{getattr(stream, 'name', 'trace')}: not an MCAP file (bad magic)")
    size = os.fstat(stream.fileno()).st_size
    while True:
        start = stream.tell()
        head = stream.read(RECORD_HEAD.size)
        if len(head) < RECORD_HEAD.size:
            return
        opcode, length = RECORD_HEAD.unpack(head)
        if start + RECORD_HEAD.size + length > size:  # the record the writer was in
            if opcode == Opcode.CHUNK:
                yield from _unfinished_chunk(stream.read())
            return
        try:
            records = _parsed(head + stream.read(length))
        except _read_errors():
            return  # a damaged record: what follows it cannot be trusted
        yield from records
        if any(isinstance(record, Footer) for record in records):
            return


def _unfinished_chunk(body: bytes) -> list:
    """The complete records of a chunk cut off in the middle (its header, then its compressed records)."""
    import zstandard

    fixed = struct.Struct("<QQQIi")  # message start and end time, uncompressed size and crc, compression length
    if len(body) < fixed.size:
        return []
    compression_length = fixed.unpack_from(body)[4]
    offset = fixed.size + compression_length + 8  # past the compression name and the records' length
    compression, data = body[fixed.size:fixed.size + compression_length], body[offset:]
    if compression == b"zstd":
        try:
            data = zstandard.ZstdDecompressor().decompressobj().decompress(data)
        except zstandard.ZstdError:
            return []
    elif compression:
        return []  # lz4: not what our writers write
    whole, position = 0, 0
    while position + RECORD_HEAD.size <= len(data):
        length = RECORD_HEAD.unpack_from(data, position)[1]
        if position + RECORD_HEAD.size + length > len(data):
            break
        position += RECORD_HEAD.size + length
        whole = position
    try:
        return _parsed(data[:whole])
    except _read_errors():
        return []


@dataclass
class _Index:
    """What a trace holds, from its summary section or, for an unfinished file, from one scan."""

    complete: bool
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    message_counts: dict[int, int] = field(default_factory=dict)
    start_ns: int = 0
    end_ns: int = 0
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, int] = field(default_factory=dict)  # name -> size [bytes]
    chunk_indexes: list[ChunkIndex] = field(default_factory=list)  # finished files only, in file order


class Trace:
    """One MCAP trace, opened lazily; every read opens the file anew, so reads may interleave."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if not self.path.is_file():
            raise TraceError(f"{self.path}: no such trace file")
        self._index_cache: _Index | None = None

    # --- indexing ----------------------------------------------------------------------------
    @property
    def _index(self) -> _Index:
        if self._index_cache is None:
            self._index_cache = self._summary() or self._readable(self._scan)
        return self._index_cache

    def is_complete(self) -> bool:
        """Whether its writer finished (a footer, and a summary with statistics), read without a scan of an
        unfinished file: `trace recover` then reads it once, to copy it."""
        if self._index_cache is None:
            self._index_cache = self._summary()
            if self._index_cache is None:
                return False
        return self._index_cache.complete

    def _summary(self) -> _Index | None:
        return self._readable(self._read_summary)

    def _readable(self, read: Callable[[], T]) -> T:
        """read(), a file that is no readable MCAP named as such (a TraceError)."""
        try:
            return read()
        except _read_errors() as error:
            raise TraceError(f"{self.path}: not a readable MCAP trace ({error})") from error

    def _has_footer(self) -> bool:
        with open(self.path, "rb") as stream:
            head = stream.read(len(MCAP_MAGIC))
            if head != MCAP_MAGIC:
                raise TraceError(f"{self.path}: not an MCAP file (bad magic)")
            stream.seek(0, os.SEEK_END)
            if stream.tell() < 2 * len(MCAP_MAGIC):
                return False
            stream.seek(-len(MCAP_MAGIC), os.SEEK_END)
            return stream.read() == MCAP_MAGIC

    def _read_summary(self) -> _Index | None:
        """The index of a finished file with statistics, or None."""
        if not self._has_footer():
            return None
        with open(self.path, "rb") as stream:
            reader = SeekingReader(stream)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                return None
            stats = summary.statistics
            index = _Index(
                complete=True, schemas=dict(summary.schemas), channels=dict(summary.channels),
                message_counts=dict(stats.channel_message_counts),
                start_ns=stats.message_start_time, end_ns=stats.message_end_time,
                attachments={a.name: a.data_size for a in summary.attachment_indexes},
                chunk_indexes=sorted(summary.chunk_indexes, key=lambda chunk: chunk.chunk_start_offset),
            )
            index.metadata = {record.name: dict(record.metadata) for record in reader.iter_metadata()}
        return index

    def _records(self) -> Iterator:
        """Every record of an unfinished file in file order, up to its last complete message
        (`salvaged_records`)."""
        with open(self.path, "rb") as stream:
            yield from salvaged_records(stream)

    def _scan(self) -> _Index:
        index = _Index(complete=False)
        times = []
        for record in self._records():
            if isinstance(record, Schema):
                index.schemas[record.id] = record
            elif isinstance(record, Channel):
                index.channels[record.id] = record
            elif isinstance(record, Message):
                index.message_counts[record.channel_id] = index.message_counts.get(record.channel_id, 0) + 1
                times.append(record.log_time)
            elif isinstance(record, Metadata):
                index.metadata[record.name] = dict(record.metadata)
            elif isinstance(record, Attachment):
                index.attachments[record.name] = len(record.data)
        if times:
            index.start_ns, index.end_ns = min(times), max(times)
        return index

    def messages(self, topics: Iterable[str]) -> Iterator[tuple[Channel, Message]]:
        """Messages of `topics` in file order, which is time order per channel in recorder-written traces."""
        topics = set(topics)
        index = self._index
        if not index.complete:
            for record in self._records():
                if isinstance(record, Message):
                    channel = index.channels.get(record.channel_id)
                    if channel is not None and channel.topic in topics:
                        yield channel, record
            return
        wanted = {channel_id for channel_id, channel in index.channels.items() if channel.topic in topics}
        try:
            with open(self.path, "rb") as stream:
                # Chunk by chunk in file order: one decompressed chunk in memory at a time. (mcap's
                # iter_messages either heaps every message by log time, a third of the read cost,
                # or, unordered, queues every chunk before yielding the first message.)
                for chunk_index in index.chunk_indexes:
                    if chunk_index.message_index_offsets and wanted.isdisjoint(chunk_index.message_index_offsets):
                        continue
                    stream.seek(chunk_index.chunk_start_offset + 1 + 8)  # past opcode and record length
                    for record in breakup_chunk(Chunk.read(ReadDataStream(stream))):
                        if isinstance(record, Message) and record.channel_id in wanted:
                            yield index.channels[record.channel_id], record
        except _read_errors() as error:
            raise TraceError(f"{self.path}: corrupt MCAP data ({error})") from error

    # --- contents ----------------------------------------------------------------------------
    def metadata(self) -> dict[str, dict[str, str]]:
        """Metadata records by name: "run", "parameters", and "status" once the run has finished."""
        return {name: dict(values) for name, values in self._index.metadata.items()}

    def attachments(self) -> dict[str, bytes]:
        """Attachment name -> content, e.g. {"system.toml": b"..."}."""
        if not self._index.complete:
            return {record.name: record.data for record in self._records() if isinstance(record, Attachment)}
        with open(self.path, "rb") as stream:
            return {record.name: record.data for record in SeekingReader(stream).iter_attachments()}

    def components(self) -> list[str]:
        """Names of the components whose signals are recorded, in the system's order."""
        channels = [c for c in self._index.channels.values() if c.topic.startswith(SIGNALS_TOPIC_PREFIX)]
        order = {c.id: int(c.metadata["index"]) if c.metadata.get("index", "").isdigit() else position
                 for position, c in enumerate(channels)}
        return [c.topic[len(SIGNALS_TOPIC_PREFIX):] for c in sorted(channels, key=lambda c: order[c.id])]

    def _signal_channel(self, component: str) -> Channel:
        for channel in self._index.channels.values():
            if channel.topic == SIGNALS_TOPIC_PREFIX + component:
                return channel
        raise TraceError(f"{self.path}: no component '{component}'; recorded: {', '.join(self.components()) or 'none'}")

    def _signal_properties(self, component: str) -> dict[str, dict]:
        schema = self._index.schemas.get(self._signal_channel(component).schema_id)
        if schema is None or schema.encoding != "jsonschema":
            raise TraceError(f"{self.path}: /signals/{component} has no JSON schema")
        return orjson.loads(schema.data)["properties"]

    def variables(self, component: str) -> list[str]:
        """The component's recorded columns: "t" [s], then its inputs, then its outputs."""
        return list(self._signal_properties(component))

    def units(self, component: str) -> dict[str, str]:
        """Variable name -> unit ('' when none), from the channel's schema."""
        return {name: spec.get("unit", "") for name, spec in self._signal_properties(component).items()}

    def types(self, component: str) -> dict[str, str]:
        """Variable name -> FMI type (Real, Integer, Boolean, String, Enumeration), from the channel's schema
        (its "fmi_type"; for a trace written without one, from the JSON type)."""
        return {name: spec.get("fmi_type") or _FMI_TYPE_OF_JSON.get(spec.get("type", ""), "Real")
                for name, spec in self._signal_properties(component).items()}

    def _rows(self, components: Iterable[str]) -> Iterator[tuple[str, list]]:
        """(component, row of values in variables() order, None where missing) for every message."""
        keys = {SIGNALS_TOPIC_PREFIX + c: (c, tuple(self.variables(c))) for c in components}
        loads = orjson.loads
        for channel, message in self.messages(keys):
            component, names = keys[channel.topic]
            values = loads(message.data)
            # The recorder writes the keys in schema order; other writers may not.
            yield component, list(values.values()) if tuple(values) == names else [values.get(n) for n in names]

    def iter_signals(self, component: str, chunk_size: int = DEFAULT_CHUNK_ROWS) -> Iterator[dict]:
        """Yield {variable: array} blocks of at most `chunk_size` steps each, in file order (see signals())."""
        names, types = self.variables(component), self.types(component)
        rows = []
        for _, row in self._rows([component]):
            rows.append(row)
            if len(rows) == chunk_size:
                yield _columns(names, rows, types)
                rows = []
        if rows:
            yield _columns(names, rows, types)

    def signals(self, component: str) -> dict:
        """{variable: array} of the whole run, "t" in s: float64 (null, a non-finite Real, is NaN; Integers,
        Enumerations and Booleans as their numbers), and an object array of str for a String."""
        return self.all_signals([component])[component]

    def all_signals(self, components: Iterable[str] | None = None) -> dict[str, dict]:
        """{component: {variable: array}} for several components, in one pass over the file."""
        components = list(self.components() if components is None else components)
        rows: dict[str, list] = {c: [] for c in components}
        for component, row in self._rows(components):
            rows[component].append(row)
        return {c: _time_ordered(_columns(self.variables(c), rows[c], self.types(c))) for c in components}

    def dataframe(self, component: str) -> Any:
        """The component's signals as a pandas DataFrame with a "t" column [s]."""
        import pandas

        return pandas.DataFrame(self.signals(component))

    def events(self) -> list[dict]:
        """/events messages: {"t" [s], "t_ns", "level" ("info", "warning", ...), "source", "message"}."""
        events = []
        for _, message in self.messages([EVENTS_TOPIC]):
            log = orjson.loads(message.data)
            level = log.get("level", 0)
            events.append({
                "t": message.log_time / 1e9,
                "t_ns": message.log_time,
                "level": LOG_LEVELS[level].lower() if 0 <= level < len(LOG_LEVELS) else "unknown",
                "source": log.get("name", ""),
                "message": log.get("message", ""),
            })
        return events

    def scene_path(self) -> list[list[float]] | None:
        """The reference path [[x, y], ...] drawn in /scene/static, or None."""
        for _, message in self.messages([STATIC_SCENE_TOPIC]):
            for entity in orjson.loads(message.data).get("entities", []):
                if entity.get("id") == "path" and entity.get("lines"):
                    return [[p["x"], p["y"]] for p in entity["lines"][0]["points"]]
        return None

    def info(self) -> dict:
        """A summary: completeness, status, times, channels with message counts and rates, metadata, attachments."""
        index = self._index
        duration = (index.end_ns - index.start_ns) / 1e9
        status = index.metadata.get("status", {}).get("status", "unknown") if index.complete else "incomplete"
        channels = []
        for channel_id, channel in index.channels.items():
            schema = index.schemas.get(channel.schema_id)
            count = index.message_counts.get(channel_id, 0)
            channels.append({
                "topic": channel.topic,
                "schema": schema.name if schema else "",
                "message_encoding": channel.message_encoding,
                "messages": count,
                "rate_hz": count / duration if duration > 0 else 0.0,
                "metadata": dict(channel.metadata),
            })
        return {
            "path": str(self.path),
            "complete": index.complete,
            "status": status,
            "start_s": index.start_ns / 1e9,
            "end_s": index.end_ns / 1e9,
            "duration_s": duration,
            "messages": sum(index.message_counts.values()),
            "channels": channels,
            "metadata": self.metadata(),
            "attachments": dict(index.attachments),
        }


_FMI_TYPE_OF_JSON = {"number": "Real", "integer": "Integer", "boolean": "Boolean", "string": "String"}


def _columns(names: list[str], rows: list[list], types: dict[str, str] | None = None) -> dict:
    """Rows as columns: float64 (None -> NaN), a String an object array of str (never parsed as numbers).

    `types` (variable -> FMI type) says which are Strings; without it, a column that numpy cannot
    read as floats stays an object array.
    """
    import numpy as np

    text = {name for name, fmi_type in (types or {}).items() if fmi_type == "String"}
    if not text:
        try:
            table = np.array(rows, dtype=float).reshape(len(rows), len(names))
            return {name: table[:, column].copy() for column, name in enumerate(names)}
        except (TypeError, ValueError):  # a text value in a column typed otherwise (another writer)
            pass
    columns = {}
    for column, name in enumerate(names):
        values = [row[column] for row in rows]
        if name in text:
            columns[name] = np.array(["" if value is None else str(value) for value in values], dtype=object)
            continue
        try:
            columns[name] = np.array(values, dtype=float)
        except (TypeError, ValueError):
            columns[name] = np.array(values, dtype=object)
    return columns


def _time_ordered(columns: dict) -> dict:
    """Sort the rows by "t" (stable) unless they already are in order."""
    import numpy as np

    t = columns["t"]
    if np.all(t[1:] >= t[:-1]):
        return columns
    order = np.argsort(t, kind="stable")
    return {name: values[order] for name, values in columns.items()}


# --- info -----------------------------------------------------------------------------------
def info_text(path: str | Path) -> str:
    """A human-readable summary of a trace."""
    trace = Trace(path)
    info = trace.info()
    run = info["metadata"].get("run", {})
    if info["complete"]:
        head = f"{info['path']}: complete, status {info['status']}"
    else:
        head = (f"{info['path']}: INCOMPLETE: its writer did not finish (killed?); read up to its last complete "
                f"message, t = {info['end_s']:.6g} s. `forklift-cosim trace recover {info['path']}` writes it "
                "as a complete trace")
    lines = [
        head,
        f"system {run.get('system', '?')}, {info['start_s']:.3f} .. {info['end_s']:.3f} s "
        f"({info['duration_s']:.3f} s), {info['messages']} messages",
    ]
    for name, values in info["metadata"].items():
        if name == "parameters":  # dozens per plant: count them, Trace.metadata() has them all
            lines.append(f"metadata parameters: {len(values)} values of {len({k.partition('.')[0] for k in values})} components")
            continue
        lines.append(f"metadata {name}:")
        lines += [f"  {key} = {value}" for key, value in values.items()]
    if info["attachments"]:
        lines.append("attachments: " + ", ".join(f"{name} ({size} B)" for name, size in info["attachments"].items()))
    lines.append("channels:")
    width = max((len(c["topic"]) for c in info["channels"]), default=0)
    for c in info["channels"]:
        lines.append(f"  {c['topic']:<{width}}  {c['messages']:>8} msgs  {c['rate_hz']:8.2f} Hz  {c['schema']}")
    events = trace.events()
    notable = [e for e in events if e["level"] not in ("info", "debug")]
    lines.append(f"events: {len(events)} ({len(notable)} warnings or errors)")
    lines += [f"  {e['t']:10.4f} s  {e['level']:<7}  {e['source']}: {e['message']}" for e in notable[:20]]
    return "\n".join(lines)


# --- export ---------------------------------------------------------------------------------
def export(path: str | Path, out_dir: str | Path, fmt: str = "csv", chunk_size: int = DEFAULT_CHUNK_ROWS) -> list[Path]:
    """Write one `<component>.csv` (or `.parquet`) per component into `out_dir`; returns the files.

    Columns: t [s], then the inputs and outputs. Parquet fields carry their unit as field
    metadata. Streams in blocks of `chunk_size` rows, so memory stays bounded.
    """
    if fmt not in ("csv", "parquet"):
        raise TraceError(f"unknown export format '{fmt}': csv or parquet")
    trace = Trace(path)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise TraceError(f"{out_dir}: is a file, not a directory")
    components = trace.components()
    if not components:
        raise TraceError(f"{trace.path}: no signals recorded; nothing to export")
    for component in components:  # the names come from the file: none may leave out_dir
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]{0,63}", component):
            raise TraceError(f"{trace.path}: component name {component!r} is not identifier-like; not exported")
    out_dir.mkdir(parents=True, exist_ok=True)
    writers = {c: (_CsvSink if fmt == "csv" else _ParquetSink)(out_dir / f"{c}.{fmt}", trace.variables(c), trace.units(c),
                                                               trace.types(c))
               for c in components}
    buffers: dict[str, list] = {c: [] for c in writers}
    try:
        for component, row in trace._rows(writers):
            buffer = buffers[component]
            buffer.append(row)
            if len(buffer) == chunk_size:
                writers[component].write(buffer)
                buffer.clear()
        for component, buffer in buffers.items():
            if buffer:
                writers[component].write(buffer)
    finally:
        for sink in writers.values():
            sink.close()
    return [sink.path for sink in writers.values()]


class _CsvSink:
    def __init__(self, path: Path, names: list[str], units: dict[str, str], types: dict[str, str]):
        self.path = path
        self._file = open(path, "w", newline="")
        self._csv = csv.writer(self._file)
        self._csv.writerow(names)

    def write(self, rows: list[list]) -> None:
        self._csv.writerows([["nan" if value is None else value for value in row] for row in rows])

    def close(self) -> None:
        self._file.close()


class _ParquetSink:
    """Each column in its FMI type's Arrow type (Real float64, Integer and Enumeration int64, Boolean bool,
    String string), with its unit as field metadata."""

    def __init__(self, path: Path, names: list[str], units: dict[str, str], types: dict[str, str]):
        try:
            import pyarrow
            import pyarrow.parquet
        except ImportError as error:
            raise TraceError("parquet export needs pyarrow: pip install pyarrow") from error
        self.path = path
        self._pyarrow = pyarrow
        arrow_types = {"Integer": pyarrow.int64(), "Enumeration": pyarrow.int64(), "Boolean": pyarrow.bool_(),
                       "String": pyarrow.string()}
        self._schema = pyarrow.schema([pyarrow.field(n, arrow_types.get(types.get(n, "Real"), pyarrow.float64()),
                                                     metadata={"unit": units.get(n, "")}) for n in names])
        self._writer = pyarrow.parquet.ParquetWriter(path, self._schema)

    def write(self, rows: list[list]) -> None:
        columns = [_arrow_array(self._pyarrow, [row[column] for row in rows], field.type)
                   for column, field in enumerate(self._schema)]
        self._writer.write_table(self._pyarrow.Table.from_arrays(columns, schema=self._schema))

    def close(self) -> None:
        self._writer.close()


def _arrow_array(pyarrow: Any, values: list[Any], arrow_type: Any) -> Any:
    """One column as an Arrow array, built from its buffers: pyarrow.array() imports pandas, when it is
    installed, to ask whether the values are a pandas object (~1.5 s of an export's 2, measured).
    A null Real is NaN, as signals() reads it; other nulls are nulls."""
    import numpy as np

    count, buffer = len(values), pyarrow.py_buffer
    if arrow_type == pyarrow.float64():
        data = np.array([float("nan") if value is None else value for value in values], dtype=np.float64)
        return pyarrow.Array.from_buffers(arrow_type, count, [None, buffer(data)])
    valid = np.array([value is not None for value in values], dtype=bool)
    validity = None if valid.all() else buffer(np.packbits(valid, bitorder="little"))
    if arrow_type == pyarrow.string():
        encoded = [b"" if value is None else value.encode() for value in values]
        offsets = np.zeros(count + 1, dtype=np.int32)
        np.cumsum([len(text) for text in encoded], out=offsets[1:])
        return pyarrow.Array.from_buffers(arrow_type, count, [validity, buffer(offsets), buffer(b"".join(encoded))])
    if arrow_type == pyarrow.bool_():
        bits = np.packbits(np.array([bool(value) for value in values], dtype=bool), bitorder="little")
        return pyarrow.Array.from_buffers(arrow_type, count, [validity, buffer(bits)])
    data = np.array([0 if value is None else value for value in values], dtype=np.int64)
    return pyarrow.Array.from_buffers(arrow_type, count, [validity, buffer(data)])
