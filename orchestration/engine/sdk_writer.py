"""The Foxglove SDK's MCAP writer behind the subset of `mcap.writer.Writer` that the recorder calls.

Why: the SDK (foxglove-sdk, a Rust core) writes the same MCAP faster than the pure-Python
`mcap` writer (benchmarks/recording_sdk.py), and its channels live in a Context that can
also feed a live WebSocket server (live.py): one log call reaches the trace and Foxglove.

The file is the same: zstd chunks of `chunk_size` uncompressed bytes, each written to disk
when full (so a killed process leaves its complete chunks readable), message indexes, chunk
indexes and statistics in the summary. log_time = publish_time as given.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any


def sdk_available() -> bool:
    try:
        import foxglove  # noqa: F401
    except ImportError:
        return False
    return True


class SdkWriter:
    """register_schema / register_channel / add_message / add_metadata / add_attachment / finish.

    `context` is the foxglove.Context the channels are created in (a new one by default).
    Without a `path` there is no file: the channels reach only the context's other sinks
    (the live server, live.py), and metadata and attachments are dropped.
    """

    def __init__(self, path: str | Path | None, chunk_size: int = 1 << 20, context: Any = None):
        import foxglove
        from foxglove.mcap import MCAPCompression, MCAPWriteOptions

        self._foxglove = foxglove
        self.context = context if context is not None else foxglove.Context()
        # One compression thread: the simulation already keeps the other core busy.
        options = MCAPWriteOptions(compression=MCAPCompression.Zstd, chunk_size=chunk_size, compression_threads=0)
        self._writer = None if path is None else foxglove.open_mcap(
            Path(path), allow_overwrite=True, context=self.context, writer_options=options)
        self._schemas: list = []
        self._channels: list = []
        self.loggers: list = []  # channel id -> its log(bytes, log_time) function

    def start(self, profile: str = "", library: str = "") -> None:
        """The SDK writes the header itself (its own library string)."""

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        self._schemas.append(self._foxglove.Schema(name=name, encoding=encoding, data=bytes(data)))
        return len(self._schemas)  # MCAP schema ids start at 1

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str] | None = None) -> int:
        channel = self._foxglove.Channel(topic, schema=self._schemas[schema_id - 1], message_encoding=message_encoding,
                                         context=self.context, metadata=dict(metadata or {}))
        self._channels.append(channel)
        self.loggers.append(channel.base.log)
        return len(self._channels) - 1

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0) -> None:
        self.loggers[channel_id](data, log_time)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        if self._writer is not None:
            self._writer.write_metadata(name, dict(data))

    def add_attachment(self, create_time: int, log_time: int, name: str, media_type: str, data: bytes) -> None:
        if self._writer is not None:
            self._writer.attach(log_time=log_time, create_time=create_time, name=name, media_type=media_type, data=bytes(data))

    def flush(self) -> None:
        """Header, metadata and attachments are on disk as soon as written."""

    def finish(self) -> None:
        """Write the summary and close the file; the channels leave every sink."""
        try:
            if self._writer is not None:
                self._writer.close()
        finally:
            for channel in self._channels:
                channel.close()

    def close(self) -> None:
        """After finish(), or after a failure: nothing left open but what finish() closes."""
        if self._writer is not None:
            self._writer.close()
