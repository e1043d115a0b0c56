"""Unfinished traces (a writer that stopped without finish(), as after SIGKILL): read up to their last
complete message, the cut chunk included, and `trace recover` writes them as complete traces.
The real SIGKILL of a run: tests/integration/test_kill_recovery.py."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.stream_reader import StreamReader

from forklift_cosim.orchestration.cli import main
from forklift_cosim.orchestration.engine import recorder, trace_writer
from forklift_cosim.orchestration.engine.files import leftover_partials
from forklift_cosim.orchestration.engine.sdk_writer import sdk_available
from forklift_cosim.orchestration.engine.trace_writer import available as trace_writer_available
from forklift_cosim.orchestration.trace.compare import diff
from forklift_cosim.orchestration.trace.reader import Trace, TraceError
from forklift_cosim.orchestration.trace.recover import recover
from recorded import in_a_dying_child, write_typed  # tests/recorded.py

STEPS = 1000  # in 16 KiB chunks (~120 messages): 880 messages in whole chunks read back, the cut one lost
# The SDK streams the chunk in progress through an 8 kB buffer: for part of it to be on disk, its
# compressed data must pass that: 256 kB chunks of ~1120 messages, the run cut 1757 messages into its
# third (measured: 1108 of them read back; 6000 steps, cut 1536 into the fifth, read back 1103 and cost
# ~0.5 CPU-s more; 3000, cut 757 in, none).
SDK_STEPS, SDK_CHUNK = 4_000, 1 << 18
WRITERS = ["trace", "sdk", "mcap"]  # engine.trace_writer.TraceWriter, sdk_writer.SdkWriter, recorder.McapFileWriter
FACTORIES = {"trace": "trace_writer.TraceWriter", "sdk": "sdk_writer.SdkWriter", "mcap": "recorder.McapFileWriter"}


@pytest.fixture(scope="module")
def made(tmp_path_factory) -> dict[str, Path]:
    """writer -> the folder of its unfinished trace, made once per module."""
    return {writer: tmp_path_factory.mktemp(writer) for writer in WRITERS}


@pytest.fixture
def unfinished(made, tmp_path):
    """unfinished(writer): a copy in tmp_path of the writer's unfinished trace and its lock."""
    def copy(writer: str) -> Path:
        if writer == "trace" and not trace_writer_available():
            pytest.skip("no C compiler: TraceWriter is not built here")
        if writer == "sdk" and not sdk_available():
            pytest.skip("foxglove-sdk is not installed (the live extra)")
        if not any(made[writer].iterdir()):
            write_unfinished(made[writer], writer)
        for path in made[writer].iterdir():
            shutil.copy(path, tmp_path / path.name)
        (partial,) = tmp_path.glob("t.mcap.*.partial")
        return partial

    return copy


def write_unfinished(tmp_path: Path, writer: str) -> None:
    """A typed trace whose process ended without finish() or clean-up (os._exit)."""
    if writer != "sdk":
        def write() -> None:
            factory = {"trace": trace_writer.TraceWriter, "mcap": recorder.McapFileWriter}[writer]
            write_typed(tmp_path / "t.mcap", steps=STEPS, finish=None, alive=[], chunk_size=1 << 14,
                        writer_factory=factory)
            (tmp_path / "t.mcap.lock").write_text(str(os.getpid()))  # what OutputLock leaves

        assert in_a_dying_child(write) == 0
        return
    # A new interpreter: a worker that ran the SDK's live server holds SDK threads, whose locks a fork
    # may copy held.
    steps, chunk = SDK_STEPS, SDK_CHUNK
    code = f"""
import os, sys
sys.path.insert(0, {str(Path(__file__).parents[1])!r})
import recorded as typed
from forklift_cosim.orchestration.engine import recorder, sdk_writer, trace_writer
alive = []
typed.write_typed({str(tmp_path / "t.mcap")!r}, steps={steps}, finish=None, alive=alive, chunk_size={chunk},
                  writer_factory={FACTORIES[writer]})
open({str(tmp_path / "t.mcap.lock")!r}, "w").write(str(os.getpid()))  # what OutputLock leaves
os._exit(0)
"""
    subprocess.run([sys.executable, "-c", code], check=True)


def messages_in_whole_chunks(path: Path) -> int:
    """What a reader that stops at the first cut record (the mcap package's) gets out of the file."""
    count, records = 0, StreamReader(open(path, "rb")).records
    try:
        for record in records:
            count += type(record).__name__ == "Message"
    except Exception:  # the cut record
        pass
    return count


@pytest.mark.parametrize("writer", WRITERS)
def test_an_unfinished_trace_reads_to_its_last_complete_message(unfinished, writer):
    partial = unfinished(writer)
    info = Trace(partial).info()
    assert not info["complete"] and info["status"] == "incomplete"
    signals = Trace(partial).signals("switch")
    assert 0 < len(signals["t"]) < (SDK_STEPS if writer == "sdk" else STEPS)
    assert list(signals["t"]) == [k * 10_000_000 / 1e9 for k in range(1, len(signals["t"]) + 1)]  # no gap, in order
    if writer == "sdk":  # it streams the chunk in progress to the file: part of it is read back too
        assert info["messages"] > messages_in_whole_chunks(partial) + 10
    else:  # TraceWriter and the mcap package's writer keep the chunk in progress in memory: lost with the process
        assert info["messages"] == messages_in_whole_chunks(partial)


@pytest.mark.parametrize("writer", WRITERS)
def test_recover_writes_a_complete_trace_that_says_it_was_killed(unfinished, tmp_path, writer, capsys):
    partial = unfinished(writer)
    assert leftover_partials(tmp_path / "t.mcap") == [partial]
    assert main(["trace", "info", str(partial)]) == 0
    out = capsys.readouterr().out
    assert "INCOMPLETE: its writer did not finish (killed?); read up to its last complete message, t = " in out
    assert f"`forklift-cosim trace recover {partial}` writes it as a complete trace" in out
    before = Trace(partial).signals("switch")
    recovered = recover(partial, keep=True)
    assert recovered.path == tmp_path / "t.mcap" and recovered.removed == ()
    trace = Trace(recovered.path)
    info = trace.info()
    assert info["complete"] and info["status"] == "killed"
    assert info["metadata"]["run"]["system"] == "typed" and trace.types("switch")["label"] == "String"
    assert trace.events()[-1]["level"] == "warning" and "stopped without finishing (killed)" in trace.events()[-1][
        "message"]
    assert recovered.end_s == pytest.approx(before["t"][-1])
    assert diff(partial, recovered.path).ok  # every signal, every type, as read from the .partial
    assert list(trace.signals("switch")["label"]) == list(before["label"])


def test_recover_removes_the_partial_and_the_dead_lock_and_never_overwrites(unfinished, tmp_path, capsys):
    partial = unfinished("mcap")
    target = tmp_path / "t.mcap"
    target.write_bytes(b"a later run's trace")
    assert main(["trace", "recover", str(partial)]) == 2
    assert f"{target}: exists; give another --out" in capsys.readouterr().err
    assert main(["trace", "recover", str(partial), "--out", str(tmp_path / "killed.mcap")]) == 0
    out = capsys.readouterr().out
    assert f"wrote {tmp_path / 'killed.mcap'}: " in out and "status killed" in out
    assert f"removed {partial}" in out and f"removed {tmp_path / 't.mcap.lock'}" in out
    assert not partial.exists() and not (tmp_path / "t.mcap.lock").exists() and leftover_partials(target) == []
    with pytest.raises(TraceError, match="the trace is complete; there is nothing to recover"):
        recover(tmp_path / "killed.mcap")


def test_a_live_writers_partial_is_no_leftover(tmp_path):
    live = tmp_path / f"t.mcap.{Path('/proc/self').resolve().name}.partial"  # this process: alive
    live.write_bytes(b"")
    (tmp_path / "t.mcap.99999999.partial").write_bytes(b"")  # no such process
    (tmp_path / "t.mcap.x.partial").write_bytes(b"")  # not a partial_path name
    assert leftover_partials(tmp_path / "t.mcap") == [tmp_path / "t.mcap.99999999.partial"]
