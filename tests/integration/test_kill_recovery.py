"""A real SIGKILL of `forklift-cosim run`: its .partial trace is not left behind silently, `trace info`
says how to recover it, and `trace recover` writes it as a complete trace up to its last complete
message, which `trace diff` compares with a whole run of the same system.

The system is the foreign Types FMU's (every FMI type, tests/fmus_c) at 1 kHz for 1000 s, recorded at
every step, so that the trace grows by chunks within seconds; the run is killed once its .partial
holds a few of them and the start of the next.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

from forklift_cosim.orchestration.cli import main
from forklift_cosim.orchestration.trace.compare import diff
from forklift_cosim.orchestration.trace.reader import Trace
from test_generic_fmus import TWO_TYPES, system_file

KILL_AT_BYTES = 256 << 10  # on disk: several compressed 1 MiB chunks and the start of the next
FAST = TWO_TYPES.replace("stop_time = 0.5", "stop_time = 1000.0").replace("period = 0.1", "period = 0.001") \
    + "\n[recording]\nrecord_period = 0.001\n"  # every step: 2000 messages per simulated second


def wait_for(predicate, what: str, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


def test_a_killed_runs_trace_is_recovered_and_not_left_behind_silently(tmp_path, c_fmus, capsys):
    system = system_file(tmp_path, c_fmus, FAST.format(extra=""))
    out = tmp_path / "trace.mcap"
    run = subprocess.Popen([sys.executable, "-m", "forklift_cosim.orchestration.cli.commands", "run", str(system),
                            "--out", str(out), "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        partial = tmp_path / f"trace.mcap.{run.pid}.partial"
        wait_for(lambda: partial.exists() and partial.stat().st_size > KILL_AT_BYTES or run.poll() is not None,
                 "the trace to grow")
        assert run.poll() is None, run.stderr.read().decode()
        os.kill(run.pid, signal.SIGKILL)
        assert run.wait(timeout=60) == -signal.SIGKILL
    finally:
        if run.poll() is None:
            run.kill()
        run.stderr.close()
    assert partial.exists() and not out.exists() and (tmp_path / "trace.mcap.lock").exists()

    assert main(["trace", "info", str(partial)]) == 0
    info_text = capsys.readouterr().out
    assert "INCOMPLETE" in info_text and f"forklift-cosim trace recover {partial}" in info_text
    salvaged = Trace(partial).info()
    assert salvaged["messages"] > 1000 and salvaged["end_s"] > 1.0

    # the next run to the same trace says what the killed one left (and leaves it there)
    short = system_file(tmp_path, c_fmus, FAST.format(extra="").replace("stop_time = 1000.0",
                                                                        f"stop_time = {salvaged['end_s'] + 0.5}"),
                        name="short")
    assert main(["run", str(short), "--out", str(out), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert f"warning: {partial}: the unfinished trace of a run that was killed (process {run.pid} is gone); " \
           f"`forklift-cosim trace recover {partial}` writes it" in err, err
    assert partial.exists()

    # out exists now: recover refuses to overwrite it, and writes where it is told
    assert main(["trace", "recover", str(partial)]) == 2
    assert "exists; give another --out" in capsys.readouterr().err
    recovered = tmp_path / "killed.mcap"
    assert main(["trace", "recover", str(partial), "--out", str(recovered)]) == 0
    assert f"removed {partial}" in capsys.readouterr().out
    assert not partial.exists() and list(tmp_path.glob("*.partial")) == []
    info = Trace(recovered).info()
    assert info["complete"] and info["status"] == "killed" and info["messages"] >= salvaged["messages"]

    # the killed run is the whole run as far as it went: every signal, every type
    result = diff(out, recovered)
    assert not result.exceeded and {d.fmi_type for d in result.signals} == {
        "Real", "Integer", "Enumeration", "Boolean", "String"}, result.text()
    assert all("spans" in problem for problem in result.problems) and result.problems, result.problems
