"""pythonfmu 0.7's reference bug is compensated: many instances in one process, and a clean exit."""

from __future__ import annotations

import subprocess
import sys
import textwrap

from forklift_cosim.orchestration.engine.simulators import FmiSimulator


def test_instantiating_does_not_drain_the_entry_modules_references(fmu_dir):
    def instance():
        simulator = FmiSimulator("pid", fmu_dir / "PID.fmu")
        simulator.configure(["ref"], ["u"])
        simulator.initialize({}, {}, 0.0)
        return simulator

    instance().terminate()
    entry = vars(sys.modules["forklift_cosim_pid_fmu"])
    before = sys.getrefcount(entry)
    for _ in range(20):
        instance().terminate()
    assert sys.getrefcount(entry) == before


def test_a_process_with_many_instances_of_every_fmu_exits_cleanly(fmu_dir):
    script = textwrap.dedent(f"""
        from pathlib import Path
        from forklift_cosim.orchestration.engine.simulators import FmiSimulator
        for round_ in range(3):
            for fmu in sorted(Path({str(fmu_dir)!r}).glob("*.fmu")):
                simulator = FmiSimulator(f"{{fmu.stem}}{{round_}}", fmu)
                simulator.configure([], [])
                simulator.initialize({{}}, {{}}, 0.0)
                simulator.do_step(0.0, 0.01)
                simulator.terminate()
        print("done")
    """)
    for _ in range(3):  # the corruption this guards against showed in most, not all, exits
        result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
        assert result.returncode == 0 and "done" in result.stdout, result.stderr[-2000:]
