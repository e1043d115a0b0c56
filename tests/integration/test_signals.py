"""SIGINT and SIGTERM end a run as "interrupted", exit 130, with a complete trace, at any moment,
including inside the FMUs' own (Python) code: the signal is deferred during FMI calls and acted on
between ticks (orchestration/engine/signals.py)."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from forklift_cosim.orchestration.cli import main
from forklift_cosim.orchestration.engine import signals
from forklift_cosim.orchestration.trace.reader import Trace

# Two FMUs at 10 kHz. fmu_dir's are native (C); python_fmu_dir's are their pythonfmu twins, with
# most of the wall time inside their Python doStep, where a signal must be deferred.
SYSTEM = """
name = "sig"
stop_time = 1000.0
connections = ["ctrl.u -> loop.i_ref"]
[components.ctrl]
fmu = "PID"
rate_hz = 10000
[components.ctrl.inputs]
ref = 1.0
[components.loop]
fmu = "CurrentLoop"
rate_hz = 10000
"""
# Moments drawn per test: the default run draws the first of the slow run's (the same seed), which
# draws more for what is rare (the slow cases cost 3 s and 5 s of CPU; their default case guards the same).
TRIES = (20, pytest.param(50, marks=pytest.mark.slow))
WRITER_TRIES = (3, pytest.param(8, marks=pytest.mark.slow))  # each a run of 0.3-0.8 s at 10 kHz


@pytest.fixture
def system(tmp_path) -> Path:
    path = tmp_path / "sig.toml"
    path.write_text(SYSTEM)
    return path


def check_trace(path: Path) -> None:
    if path.exists():  # no trace when the signal came before the run began
        info = Trace(path).info()
        assert info["complete"] and info["status"] == "interrupted", info["status"]


@pytest.mark.parametrize("tries", TRIES)
def test_signals_at_random_moments_always_end_as_interrupted(tmp_path, python_fmu_dir, system, capsys, tries):
    # The Python FMUs: with the native ones a signal lands in the compiled master loop, not in the
    # FMUs' Python code, and this test passed with signals.deferred() broken (checked; it fails with these).
    fmu_dir = python_fmu_dir
    rng = random.Random(13)
    main(["run", str(system), "--fmu-dir", str(fmu_dir), "--no-trace", "--quiet", "--stop-time", "0.001"])
    for attempt in range(tries):
        trace = tmp_path / f"t{attempt}.mcap"
        signum = rng.choice([signal.SIGINT, signal.SIGTERM])
        timer = threading.Timer(rng.uniform(0.0, 0.12), os.kill, (os.getpid(), signum))
        with signals.installed():  # a signal before main() installs its own handlers lands here
            try:
                timer.start()
                code = main(["run", str(system), "--fmu-dir", str(fmu_dir), "--out", str(trace), "--quiet"])
            except KeyboardInterrupt:
                code = 130  # it came before the command began (Python's own startup window)
            finally:
                timer.join()  # the signal has been delivered and handled when this returns
        out, err = capsys.readouterr()
        assert code == 130, (attempt, signum, out, err)
        assert "Fatal" not in out + err and "Traceback" not in out + err
        check_trace(trace)
        assert signals.PENDING[0] is None
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler   # restored


# SIGINT is slow (1 s of CPU): both signals take the same handler (signals._handler), which
# test_signals_at_random_moments_always_end_as_interrupted checks for each; SIGTERM, what `kill` and a
# campaign stopping its workers send, checks the process's exit and its temp files by default.
@pytest.mark.parametrize("signum", [pytest.param(signal.SIGINT, marks=pytest.mark.slow), signal.SIGTERM],
                         ids=["2", "15"])
def test_a_signalled_process_exits_130_and_leaves_no_temp_files(tmp_path, fmu_dir, system, signum):
    temp = tmp_path / "tmp"
    temp.mkdir()
    trace = tmp_path / "t.mcap"
    process = subprocess.Popen([sys.executable, "-m", "forklift_cosim.orchestration.cli.commands", "run", str(system),
                                "--fmu-dir", str(fmu_dir), "--out", str(trace), "--quiet"],
                               env={**os.environ, "TMPDIR": str(temp)}, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not list(tmp_path.glob("t.mcap.*.partial")) and time.monotonic() < deadline:   # the run has begun
        time.sleep(0.05)
    assert time.monotonic() < deadline, "the run did not start"
    time.sleep(0.2)
    process.send_signal(signum)
    out, err = process.communicate(timeout=60)
    assert process.returncode == 130, (out, err)
    assert "status: interrupted" in out and f"by {signal.Signals(signum).name}" in out
    check_trace(trace)
    assert list(temp.iterdir()) == []     # the unpacked FMUs are removed


@pytest.mark.filterwarnings("error::pytest.PytestUnraisableExceptionWarning")  # and it prints no traceback
def test_a_signal_whose_raise_lands_in_a_finalizer_still_stops_the_run():
    # Python runs the handler wherever the main thread is; a KeyboardInterrupt raised in a __del__ is
    # dropped, and was printed as unraisable (seen under 3.13: a ZipFile.__del__ while loading, run "ok").
    class Finalized:
        def __del__(self):
            signals._handler(signal.SIGINT, None)

    with signals.installed():
        Finalized()
        assert signals.PENDING[0] == signal.SIGINT  # noted: the master stops at its first tick
        with pytest.raises(KeyboardInterrupt):
            with signals.deferred():
                pass
    assert signals.PENDING[0] is None and signals.STOP.value == 0


@pytest.mark.parametrize("tries", WRITER_TRIES)
def test_a_signal_while_the_trace_writer_s_thread_holds_a_chunk_still_ends_complete(tmp_path, fmu_dir, system,
                                                                                     capsys, monkeypatch, tries):
    """The TraceWriter compresses and writes each full chunk on its own thread: with 4 kB chunks (about
    250 a second here) a signal at any moment finds one there, and the trace must still end complete,
    marked interrupted, with every chunk the run filled."""
    from mcap.reader import make_reader

    from forklift_cosim.orchestration.engine import recorder, trace_writer

    if not trace_writer.available():
        pytest.skip("the TraceWriter's C library does not build here")
    monkeypatch.setattr(recorder, "default_writer_factory",
                        lambda: lambda path, chunk_size: trace_writer.TraceWriter(path, chunk_size=4096))
    rng = random.Random(5)
    for attempt in range(tries):
        trace = tmp_path / f"t{attempt}.mcap"
        timer = threading.Timer(rng.uniform(0.3, 0.8), os.kill, (os.getpid(), signal.SIGINT))
        with signals.installed():
            try:
                timer.start()
                code = main(["run", str(system), "--fmu-dir", str(fmu_dir), "--out", str(trace), "--quiet"])
            finally:
                timer.join()
        out, err = capsys.readouterr()
        assert code == 130 and "Traceback" not in out + err, (attempt, out, err)
        check_trace(trace)
        with trace.open("rb") as file:
            summary = make_reader(file).get_summary()
        assert summary is not None and len(summary.chunk_indexes) > 10, attempt  # the thread was busy
