"""Instantiate every FMU in a directory three times through the orchestrator's simulators, then exit.

The process whose exit the heap checks watch (tools/exit_proofs.py many-instances, and
tests/integration/test_process_health.py under valgrind): it prints "done" once every instance is
freed, so a crash at exit shows as an abnormal end after "done".
Run: python tools/many_instances.py FMU_DIR
"""

import sys
from pathlib import Path

from forklift_cosim.orchestration.engine.simulators import FmiSimulator

for round_ in range(3):
    for fmu in sorted(Path(sys.argv[1]).glob("*.fmu")):
        simulator = FmiSimulator(f"{fmu.stem}{round_}", fmu)
        simulator.configure([], [])
        simulator.initialize({}, {}, 0.0)
        simulator.do_step(0.0, 0.01)
        simulator.terminate()
print("done")
