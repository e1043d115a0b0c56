"""TraceWriter (engine/trace_writer.py, tracewrite.c): rows written in C are the bytes orjson gives the
recorder's dict for every kind of value, and the file reads back as an MCAP file with its summary."""

from __future__ import annotations

import math

import numpy as np
import orjson
import pytest
from mcap.reader import make_reader

from forklift_cosim.orchestration.engine import trace_writer
from forklift_cosim.orchestration.engine.trace_writer import RowFormat, TraceWriter, row_format

pytestmark = pytest.mark.skipif(not trace_writer.available(), reason="no C compiler: TraceWriter is not built here")

TEXTS = ["", 'say "hi"\\', "tab\there\nnew\x01\x1f\x7f", "é ü 中 \u2028", "{\"path\": [[0.1, -2e-7]]}"]
REALS = [0.0, -0.0, 1.0, 0.1, 1e-5, 2.5e-7, 1e16, 1.2345678901234568e20, 5e-324, -1.7976931348623157e308,
         math.nan, math.inf, -math.inf, 123456.789]


def test_rows_are_the_json_orjson_writes_for_every_kind(tmp_path):
    names, kinds = ("r", "i", "b", "s", "pad_me"), [0, 1, 2, 3, 0]
    texts = b"".join(text.encode() + b"\0" for text in TEXTS)
    offsets = np.cumsum([0] + [len(text.encode()) + 1 for text in TEXTS])[:-1]
    rows, expected = [], []
    for n, real in enumerate(REALS):
        integer, boolean, string = (-1) ** n * n * 1000003, n % 2 == 1, (n // 2) % len(TEXTS)  # pairs: the cache
        t_ns = (n + 1) * 10_000_000
        rows.append([t_ns / 1e9, real, float(integer), float(boolean), float(offsets[string]), 0.5, 0.0])  # + padding
        expected.append(orjson.dumps({"t": t_ns / 1e9, "r": real, "i": integer, "b": boolean, "s": TEXTS[string],
                                      "pad_me": 0.5}))
    table = np.array(rows)
    path = tmp_path / "t.mcap"
    writer = TraceWriter(path, chunk_size=256)  # several chunks: the writer stops and writes each when full
    writer.start(library="test")
    channel = writer.register_channel("/signals/x", "json", writer.register_schema("x", "jsonschema", b"{}"))
    formats = (RowFormat * 1)()
    formats[0], keep = row_format(channel, names, kinds)
    times = np.array([(n + 1) * 10_000_000 for n in range(len(rows))], dtype=np.int64)
    text = orjson.dumps(table.reshape(-1), option=orjson.OPT_SERIALIZE_NUMPY)
    cursor = [0]
    writer.add_rows(text, table.shape[1], np.zeros(len(rows), np.int32), np.full(len(rows), channel, np.int32), times,
                    formats, 0, 5, cursor, texts)
    writer.add_message(channel, 55_000_000, b'{"t":0.055}', 55_000_000)  # between two calls, as the scene goes
    writer.add_rows(text, table.shape[1], np.zeros(len(rows), np.int32), np.full(len(rows), channel, np.int32), times,
                    formats, 5, len(rows), cursor, texts)
    writer.add_metadata("status", {"status": "ok"})
    writer.finish()
    writer.close()
    expected.insert(5, b'{"t":0.055}')
    with open(path, "rb") as file:
        reader = make_reader(file)
        got = [message.data for _, _, message in reader.iter_messages(log_time_order=False)]
        summary = reader.get_summary()
        assert [m.metadata for m in reader.iter_metadata()] == [{"status": "ok"}]
    assert got == expected
    assert summary.statistics.message_count == len(expected) and summary.statistics.chunk_count > 3
    assert summary.statistics.message_end_time == times[-1] and summary.statistics.channel_message_counts == {
        channel: len(expected)}
