"""FMU messages reach the engine after fmpy.simulate_fmu ran in the same process.

fmpy's native logging proxy (it formats the printf-style arguments) has one target per process, and
simulate_fmu(logger=...) (and any host code that calls addLoggerProxy on callbacks of its own) points
it at a logger that is freed when it returns. A message an FMU logs
after that went to freed memory: a segfault, or (while the memory still held the old thunk) the
message lost to the engine. The engine re-arms the proxy at every instantiation."""

from __future__ import annotations

import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent("""
    import gc, sys
    from fmpy import simulate_fmu
    from forklift_cosim.orchestration.engine.errors import SimulationError
    from forklift_cosim.orchestration.engine.simulators import FmiSimulator

    types = sys.argv[1]
    first = FmiSimulator("first", types)  # the engine's callbacks exist before simulate_fmu runs
    first.configure([], [])
    first.initialize({}, {}, 0.0)
    first.do_step(0.0, 0.1)
    for _ in range(3):  # several freed loggers, so a stale target is certain
        simulate_fmu(types, stop_time=0.3, output_interval=0.1, logger=lambda *message: None)
    gc.collect()
    simulator = FmiSimulator("faulty", types)
    simulator.configure([], [])
    simulator.initialize({}, {"fault": "error"}, 0.0)
    try:
        simulator.do_step(0.0, 0.1)
    except SimulationError as error:
        print("engine got:", error)
""")


def test_an_fmus_message_after_simulate_fmu_reaches_the_engine(c_fmus):
    done = subprocess.run([sys.executable, "-c", SCRIPT, str(c_fmus["Types"])], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    engine_line = [line for line in done.stdout.splitlines() if line.startswith("engine got:")]
    assert engine_line and "fault = error" in engine_line[0], done.stdout[-3000:]
