"""The CPU a forked campaign worker costs, with the launcher's gc.freeze() and without it.

The launcher (orchestration/campaign/launcher.py) imports numpy, scipy, fmpy and the engine, then
forks a worker per run. Without gc.freeze() each worker's collections walk the launcher's objects
and copy the pages they touch; with it they leave them alone. The same short runs (the straight
path, 0.3 s simulated, three payloads) are run by two launchers in turn, one of them with
gc.freeze made a no-op; the workers' CPU is what each launcher reaped (/proc: cutime + cstime).
The machine is shared, so the two are run in turn --rounds times and each figure is the best round.
The metrics must be identical (metrics_identical).

Prints one JSON object. Run: .venv/bin/python benchmarks/launcher_fork.py [--rounds N]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

from _common import fmu_dir as built_fmu_dir

from forklift_cosim.orchestration import campaign as cp
from forklift_cosim.orchestration.campaign import supervisor
from forklift_cosim.orchestration.engine.simulators import FmuArchive

CAMPAIGN = """
[campaign]
name = "fork"
[defaults]
stop_time = 0.3
path = "straight"
[[scenarios]]
name = "p"
grid = { payload = [0.0, 500.0, 1000.0] }
"""
WITHOUT_FREEZE = "import gc; gc.freeze = lambda: None; " + supervisor.LAUNCHER_COMMAND


def reaped_cpu_s(pid: int) -> float:
    """The CPU seconds of the children a process has reaped (its forked workers)."""
    with open(f"/proc/{pid}/stat") as stat:
        fields = stat.read().rsplit(")", 1)[1].split()
    return (int(fields[13]) + int(fields[14])) / os.sysconf("SC_CLK_TCK")


def workers_cpu(tasks: list, command: str) -> tuple[float, dict]:
    """(CPU seconds per forked worker, the runs' metrics) for the tasks run one by one."""
    supervisor.LAUNCHER_COMMAND = command  # read by Launcher() as it starts the process
    launcher = supervisor.start_launcher(supervisor.worker_environment())
    assert launcher is not None, "no launcher on this platform"
    try:
        before = reaped_cpu_s(launcher.process.pid)
        records = {task.run_id: supervisor.execute_run(task, launcher) for task in tasks}
        spent = reaped_cpu_s(launcher.process.pid) - before
    finally:
        launcher.close()
    return spent / len(tasks), {run_id: record["metrics"] for run_id, record in records.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3, help="rounds of the two launchers (default 3)")
    args = parser.parse_args()
    fmu_dir = built_fmu_dir().resolve()
    load_before = os.getloadavg()[0]
    modes = {"freeze": supervisor.LAUNCHER_COMMAND, "no_freeze": WITHOUT_FREEZE}
    per_run: dict[str, list[float]] = {mode: [] for mode in modes}
    metrics = []
    with tempfile.TemporaryDirectory() as tmp:
        source = Path(tmp) / "fork.toml"
        source.write_text(CAMPAIGN)
        campaign, runs = cp.prepare(source, fmu_dir=fmu_dir)
        FmuArchive.clear_cache()
        for round_index in range(args.rounds):
            for mode, command in modes.items():
                tasks = cp.make_tasks(campaign, runs, Path(tmp) / f"{mode}{round_index}", fmu_dir)
                seconds, found = workers_cpu(tasks, command)
                per_run[mode].append(seconds)
                metrics.append(found)
    best = {mode: min(values) for mode, values in per_run.items()}
    print(json.dumps({
        "runs_per_round": len(runs),
        "cpus": len(os.sched_getaffinity(0)),
        "load_average_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
        "worker_cpu_s_freeze": round(best["freeze"], 3),
        "worker_cpu_s_no_freeze": round(best["no_freeze"], 3),
        "saved_per_worker": round(1 - best["freeze"] / best["no_freeze"], 2),
        "rounds_worker_cpu_s": {mode: [round(v, 3) for v in values] for mode, values in per_run.items()},
        "metrics_identical": all(m == metrics[0] for m in metrics),
    }, indent=2))


if __name__ == "__main__":
    main()
