"""TraceWriter: the recorder's MCAP writer, with its messages' chunk kept in C (tracewrite.c).

Why: the recorder's /signals messages are most of a trace, and per message the Foxglove SDK's
writer took about 7 us and the `mcap` package's 11 us (benchmarks/recording_sdk.py), more than a
tick of the native cascade. Here `add_rows` turns a batch of recorded steps into Message records
in one C call, from one orjson call that formats all their numbers (the bytes of each message are
those orjson gives the recorder's dict); single messages (/tf, /scene, /events) cost one C call.

The file is an MCAP file as the other writers write it: header, then Schema and Channel records in
the first chunk (and repeated in the summary), zstd chunks of `chunk_size` uncompressed bytes, each
written to disk with its message indexes as soon as it is full: a full chunk is compressed and
written by the writer's own thread, on the second core, while the run goes on, and at most one waits
there. A killed process leaves readable every chunk that reached the disk; it loses the chunk being
filled and the one on the thread, if any (Ctrl-C and SIGTERM lose nothing: finish drains it first,
tests/integration/test_signals.py). Then metadata and attachments between chunks, and a summary
with statistics, chunk, attachment and metadata indexes and summary offsets. The rare records are the `mcap`
package's (mcap.records); only the messages' bytes are made here.
"""

from __future__ import annotations

import ctypes
import struct
import zlib
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any, Sequence

import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Attachment, AttachmentIndex, Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Metadata,
                          MetadataIndex, Schema, Statistics, SummaryOffset)

MAGIC = b"\x89MCAP0\r\n"
_i8, _i32, _i64, _ptr = ctypes.c_int8, ctypes.c_int32, ctypes.c_int64, ctypes.c_void_p
CHUNK_FULL = 3
_FAILURES = {1: "out of memory", 2: "a message on a channel that was never registered"}


class _Index(ctypes.Structure):
    _fields_ = [("entries", ctypes.POINTER(_i64)), ("n", _i64), ("capacity", _i64)]


class _Chunk(ctypes.Structure):
    _fields_ = [("data", ctypes.POINTER(ctypes.c_uint8)), ("size", _i64), ("capacity", _i64), ("start_time", _i64),
                ("end_time", _i64), ("n_messages", _i64), ("n_channels", _i32), ("indexes", ctypes.POINTER(_Index)),
                ("channel_counts", ctypes.POINTER(_i64)), ("message_count", _i64), ("first_time", _i64),
                ("last_time", _i64), ("cache_text", ctypes.c_void_p), ("cache_capacity", _i64), ("cache_at", _i64),
                ("cache_size", _i64)]


class RowFormat(ctypes.Structure):
    """How one component's steps become messages: its channel, its key texts, the kinds of its values."""

    _fields_ = [("channel", _i32), ("n_values", _i32), ("keys", ctypes.c_char_p), ("key_offsets", ctypes.POINTER(_i64)),
                ("kinds", ctypes.POINTER(_i8))]


def _library() -> Any | None:
    """The C library (built with the compiled master loop), or None where it cannot be built."""
    from forklift_cosim.orchestration.engine.compiled import shared_library

    library: Any = shared_library()
    if library is None:
        return None
    if not getattr(library, "_trace_writer_typed", False):
        chunk = ctypes.POINTER(_Chunk)
        library.tw_new.restype = chunk
        library.tw_free.argtypes = [chunk]
        library.tw_channels.argtypes = [chunk, _i32]
        library.tw_raw.argtypes = [chunk, ctypes.c_char_p, _i64]
        library.tw_message.argtypes = [chunk, _i32, _i64, ctypes.c_char_p, _i64]
        library.tw_rows.argtypes = [chunk, ctypes.c_char_p, _i64, ctypes.POINTER(_i64), ctypes.POINTER(_i64), _i64, _i64,
                                    _ptr, _ptr, _ptr, ctypes.POINTER(RowFormat), ctypes.c_char_p, _i64, _i64]
        library.tw_reset.argtypes = [chunk]
        library._trace_writer_typed = True
    return library


def available() -> bool:
    return _library() is not None


def row_format(channel: int, keys: Sequence[str], kinds: Sequence[int]) -> tuple[RowFormat, list]:
    """The RowFormat of messages {"t": ..., keys[0]: ..., ...} on `channel` (kinds: 0 Real, 1 Integer,
    2 Boolean, 3 String), and the ctypes objects it points into (keep them while it is used)."""
    import orjson

    texts = [b'{"t":'] + [b"," + orjson.dumps(key) + b":" for key in keys]
    offsets = [0]
    for text in texts:
        offsets.append(offsets[-1] + len(text))
    joined = b"".join(texts)
    key_offsets = (_i64 * len(offsets))(*offsets)
    kind_array = (_i8 * max(1, len(kinds)))(*kinds)
    return RowFormat(channel, len(keys), joined, key_offsets, kind_array), [joined, key_offsets, kind_array]


class TraceWriter:
    """register_schema / register_channel / add_message / add_rows / add_metadata / add_attachment /
    flush / finish / close, on a file it owns."""

    def __init__(self, path: str | Path, chunk_size: int = 1 << 20, compression_level: int = 1):
        library = _library()
        if library is None:
            raise RuntimeError("TraceWriter needs the C library of the compiled master loop (no C compiler here)")
        self._lib = library
        self._chunk = library.tw_new()
        if not self._chunk:
            raise MemoryError("TraceWriter: no memory for a chunk")
        self._state = self._chunk.contents  # the C struct, read in place
        self._file = open(path, "wb")
        self.chunk_size = chunk_size
        self._compressor = zstandard.ZstdCompressor(level=compression_level)
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._offset = 0
        self._thread: ThreadPoolExecutor | None = None  # compresses and writes the full chunks
        self._pending: Future | None = None

    # --- records outside the messages -----------------------------------------------------------
    def _write(self, data: bytes) -> None:
        self._file.write(data)
        self._offset += len(data)

    @staticmethod
    def _record(record: Any) -> bytes:
        builder = RecordBuilder()
        record.write(builder)
        return builder.end()

    def start(self, profile: str = "", library: str = "") -> None:
        self._write(MAGIC + self._record(Header(profile=profile, library=library)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=bytes(data))
        self._schemas.append(schema)
        self._raw(self._record(schema))
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str] | None = None) -> int:
        channel = Channel(id=len(self._channels) + 1, topic=topic, message_encoding=message_encoding,
                          schema_id=schema_id, metadata=dict(metadata or {}))
        self._channels.append(channel)
        self._check(self._lib.tw_channels(self._chunk, channel.id + 1))
        self._raw(self._record(channel))
        return channel.id

    def _raw(self, data: bytes) -> None:
        self._check(self._lib.tw_raw(self._chunk, data, len(data)))
        self._flush_if_full()

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._drain()
        record = self._record(Metadata(name=name, metadata=dict(data)))
        self._metadata_indexes.append(MetadataIndex(offset=self._offset, length=len(record), name=name))
        self._write(record)

    def add_attachment(self, create_time: int, log_time: int, name: str, media_type: str, data: bytes) -> None:
        self._drain()
        record = self._record(Attachment(create_time=create_time, log_time=log_time, name=name, media_type=media_type,
                                         data=bytes(data)))
        self._attachment_indexes.append(AttachmentIndex(
            offset=self._offset, length=len(record), create_time=create_time, log_time=log_time, data_size=len(data),
            name=name, media_type=media_type))
        self._write(record)

    # --- messages ---------------------------------------------------------------------------------
    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0) -> None:
        """One message (publish_time is log_time, sequence 0: the recorder's, as every message here)."""
        self._check(self._lib.tw_message(self._chunk, channel_id, log_time, data, len(data)))
        self._flush_if_full()

    def add_rows(self, text: bytes, row_tokens: int, positions: Any, channels: Any, log_times: Any,
                 formats: Any, start: int, stop: int, cursor: list[int], texts: bytes = b"") -> None:
        """Messages of rows [start, stop) of a batch (tracewrite.c's tw_rows): `text` is orjson's flat array
        of every row's numbers, `row_tokens` a row's count of them, `positions`/`channels`/`log_times`
        int32/int32/int64 numpy arrays per row, `formats` a RowFormat array by position, `texts` the
        String values (a String's number is its offset there, NUL-ended). `cursor` ([byte offset]) says
        where row `start` begins in text and is moved to where `stop` begins."""
        at, row = _i64(cursor[0]), _i64(start)
        while True:
            status = self._lib.tw_rows(self._chunk, text, len(text), ctypes.byref(at), ctypes.byref(row), stop, row_tokens,
                                       positions.ctypes.data, channels.ctypes.data, log_times.ctypes.data, formats,
                                       texts, len(texts), self.chunk_size)
            if status != CHUNK_FULL:
                self._check(status)
                break
            self._write_chunk()
        cursor[0] = at.value

    def _check(self, status: int) -> None:
        if status:
            raise RuntimeError(f"TraceWriter: {_FAILURES.get(status, f'status {status}')}")

    def _flush_if_full(self) -> None:
        if self._state.size >= self.chunk_size:
            self._write_chunk()

    def _write_chunk(self) -> None:
        """The chunk in progress and its message indexes, copied; compressed and written by the writer's
        thread (zstd and the file release the GIL: the second core, while this one steps on); then an
        empty chunk. One chunk at most waits to be written."""
        chunk = self._state
        if chunk.size == 0:
            return
        data = ctypes.string_at(chunk.data, chunk.size)
        indexes = [(channel, ctypes.string_at(chunk.indexes[channel].entries, 16 * chunk.indexes[channel].n))
                   for channel in range(chunk.n_channels) if chunk.indexes[channel].n]
        times = (chunk.start_time, chunk.end_time)
        self._lib.tw_reset(self._chunk)
        self._drain()
        if self._thread is None:
            self._thread = ThreadPoolExecutor(max_workers=1, thread_name_prefix="trace-chunks")
        self._pending = self._thread.submit(self._write_chunk_records, data, indexes, times)

    def _drain(self) -> None:
        """Wait for the chunk being written (its failure raises here)."""
        pending, self._pending = self._pending, None
        if pending is not None:
            pending.result()

    def _write_chunk_records(self, data: bytes, indexes: list[tuple[int, bytes]], times: tuple[int, int]) -> None:
        start = self._offset
        compressed = self._compressor.compress(data)
        record = self._record(Chunk(compression="zstd", data=compressed, message_start_time=times[0],
                                    message_end_time=times[1], uncompressed_crc=zlib.crc32(data),
                                    uncompressed_size=len(data)))
        self._write(record)
        index_start, offsets = self._offset, {}
        for channel, entries in indexes:
            offsets[channel] = self._offset
            self._write(struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + len(entries), channel, len(entries)) + entries)
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=times[0], message_end_time=times[1], chunk_start_offset=start, chunk_length=len(record),
            message_index_offsets=offsets, message_index_length=self._offset - index_start, compression="zstd",
            compressed_size=len(compressed), uncompressed_size=len(data)))
        self._file.flush()

    def flush(self) -> None:
        self._drain()
        self._file.flush()

    # --- the end ----------------------------------------------------------------------------------
    def finish(self) -> None:
        """The last chunk, the summary and the footer."""
        self._write_chunk()
        self._drain()
        self._write(self._record(DataEnd(data_section_crc=0)))
        chunk = self._state
        counts = {channel.id: chunk.channel_counts[channel.id] for channel in self._channels
                  if chunk.channel_counts[channel.id]}
        statistics = Statistics(
            message_count=chunk.message_count, schema_count=len(self._schemas), channel_count=len(self._channels),
            attachment_count=len(self._attachment_indexes), metadata_count=len(self._metadata_indexes),
            chunk_count=len(self._chunk_indexes), message_start_time=chunk.first_time if chunk.message_count else 0,
            message_end_time=chunk.last_time if chunk.message_count else 0, channel_message_counts=counts)
        groups: list[tuple[int, Sequence[Any]]] = [(Opcode.SCHEMA, self._schemas), (Opcode.CHANNEL, self._channels), (Opcode.STATISTICS, [statistics]),
                  (Opcode.CHUNK_INDEX, self._chunk_indexes), (Opcode.ATTACHMENT_INDEX, self._attachment_indexes),
                  (Opcode.METADATA_INDEX, self._metadata_indexes)]
        summary_start = self._offset
        summary, offsets = b"", []
        for opcode, records in groups:
            data = b"".join(self._record(record) for record in records)
            if data:
                offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + len(summary),
                                             group_length=len(data)))
                summary += data
        summary_offset_start = summary_start + len(summary)
        summary += b"".join(self._record(offset) for offset in offsets)
        footer_head = struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start)
        crc = zlib.crc32(footer_head, zlib.crc32(summary))
        self._write(summary)
        self._write(self._record(Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
                                        summary_crc=crc)) + MAGIC)

    def close(self) -> None:
        try:
            self._drain()
        except OSError:
            pass  # a chunk that could not be written: finish (which drains first) has raised it
        finally:
            if self._thread is not None:
                self._thread.shutdown()
                self._thread = None
        if not self._file.closed:
            self._file.close()
        if self._chunk:
            self._lib.tw_free(self._chunk)
            self._chunk = None
