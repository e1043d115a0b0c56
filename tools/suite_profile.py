"""Where the test suite's time goes, measured so that a loaded machine distorts it least.

As a pytest plugin (`-p suite_profile`, with tools/ on PYTHONPATH) it records for every test its
wall time and the CPU time it cost: the test process's own (time.process_time) and that of its child
processes (CLI runs, campaign launchers and the workers they fork, C hosts): the ones it reaped
(getrusage(RUSAGE_CHILDREN)) and the live ones with what they reaped (/proc), for setup, call and
teardown together, and the collection time of each process. Each process
(the controller and every xdist worker) writes one JSON file into $FORKLIFT_COSIM_SUITE_PROFILE.

    FORKLIFT_COSIM_SUITE_PROFILE=build/profile PYTHONPATH=tools .venv/bin/python -m pytest -p suite_profile
    .venv/bin/python tools/suite_profile.py build/profile [--top 40]     # the summary, as JSON

CPU seconds are what the machine's load inflates least: wall time on a machine shared by others
grows with their load, CPU time only with cache and scheduling effects. Compare two trees by their
sums, measured side by side.
"""

from __future__ import annotations

import json
import os
import resource
import sys
import time
from collections import defaultdict
from pathlib import Path

ENV = "FORKLIFT_COSIM_SUITE_PROFILE"


_TICK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def _children_of(pid: int) -> list[int]:
    """The live children of a process, from each of its threads' /proc children list (Linux)."""
    found: list[int] = []
    try:
        threads = os.listdir(f"/proc/{pid}/task")
    except OSError:  # it ended meanwhile
        return found
    for thread in threads:
        try:
            with open(f"/proc/{pid}/task/{thread}/children") as children:
                found += [int(child) for child in children.read().split()]
        except OSError:
            continue
    return found


def _descendants_cpu() -> float:
    """CPU seconds of this process's live descendants, each with the children it reaped (Linux /proc):
    a campaign's launcher outlives a test, and the workers it forks are its children, not ours. Walked
    down the children lists from this process (a scan of all of /proc cost ~4 ms a test)."""
    total, pending = 0.0, _children_of(os.getpid())
    while pending:
        pid = pending.pop()
        try:
            with open(f"/proc/{pid}/stat") as stat:
                fields = stat.read().rsplit(")", 1)[1].split()
        except OSError:  # it ended meanwhile
            continue
        total += sum(int(value) for value in fields[11:15]) / _TICK  # utime stime cutime cstime
        pending += _children_of(pid)
    return total


def _cpu() -> tuple[float, float]:
    """(this process's CPU, its descendants': the reaped ones and the live ones) in seconds."""
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    live = _descendants_cpu() if sys.platform.startswith("linux") else 0.0
    return time.process_time(), children.ru_utime + children.ru_stime + live


class _Recorder:
    def __init__(self, out: Path):
        self.out = out
        self.tests: dict[str, dict[str, float]] = defaultdict(lambda: {"wall": 0.0, "cpu": 0.0, "children_cpu": 0.0})
        self.collection: dict[str, float] = {}
        self._started: dict[str, tuple[float, float, float]] = {}

    def begin(self, key: str) -> None:
        self._started[key] = (time.perf_counter(), *_cpu())

    def end(self, key: str) -> tuple[float, float, float]:
        wall0, cpu0, child0 = self._started.pop(key)
        cpu1, child1 = _cpu()
        return time.perf_counter() - wall0, cpu1 - cpu0, child1 - child0

    # --- pytest hooks -----------------------------------------------------------------------------
    def pytest_collection(self, session):
        self.begin("collection")

    def pytest_collection_finish(self, session):
        wall, cpu, children = self.end("collection")
        self.collection = {"wall": wall, "cpu": cpu, "children_cpu": children, "tests": len(session.items)}
        self.out.mkdir(parents=True, exist_ok=True)
        worker = os.environ.get("PYTEST_XDIST_WORKER", "controller")
        (self.out / f"{worker}.collection.json").write_text(json.dumps(self.collection))

    def pytest_runtest_setup(self, item):
        self.begin(item.nodeid)

    def pytest_runtest_logfinish(self, nodeid, location):
        if nodeid in self._started:
            wall, cpu, children = self.end(nodeid)
            record = self.tests[nodeid]
            record["wall"] += wall
            record["cpu"] += cpu
            record["children_cpu"] += children
            # one line per test as it ends, so an interrupted run still tells where its time went
            self.out.mkdir(parents=True, exist_ok=True)
            worker = os.environ.get("PYTEST_XDIST_WORKER", "controller")
            with open(self.out / f"{worker}.jsonl", "a") as lines:
                lines.write(json.dumps({"test": nodeid, "wall": wall, "cpu": cpu, "children_cpu": children}) + "\n")

    def pytest_sessionfinish(self, session):
        self.out.mkdir(parents=True, exist_ok=True)
        worker = os.environ.get("PYTEST_XDIST_WORKER", "controller")
        started = getattr(self, "_process_start", None)
        (self.out / f"{worker}.json").write_text(json.dumps({
            "worker": worker, "collection": self.collection, "tests": self.tests,
            "process_cpu": time.process_time(), "process_wall": time.perf_counter() - started if started else None,
        }, indent=1))


def pytest_configure(config):
    out = os.environ.get(ENV)
    if out:
        recorder = _Recorder(Path(out))
        recorder._process_start = time.perf_counter()
        config.pluginmanager.register(recorder, "suite_profile_recorder")


def summary(folder: Path, top: int) -> dict:
    tests: dict[str, dict[str, float]] = {}
    collection = []
    for path in sorted(p for p in folder.glob("*.json") if not p.name.endswith(".collection.json")):
        data = json.loads(path.read_text())
        if data["collection"]:
            collection.append({"worker": data["worker"], **data["collection"]})
        tests.update(data["tests"])
    if not collection:
        collection = [{"worker": path.name.split(".")[0], **json.loads(path.read_text())}
                      for path in sorted(folder.glob("*.collection.json"))]
    if not tests:  # an interrupted run: the tests that ended
        for path in sorted(folder.glob("*.jsonl")):
            for line in path.read_text().splitlines():
                record = json.loads(line)
                tests[record.pop("test")] = record
    modules: dict[str, dict[str, float]] = defaultdict(lambda: {"tests": 0, "wall": 0.0, "cpu": 0.0, "children_cpu": 0.0})
    for nodeid, record in tests.items():
        module = modules[nodeid.split("::")[0]]
        module["tests"] += 1
        for key in ("wall", "cpu", "children_cpu"):
            module[key] += record[key]

    def total(record):
        return record["cpu"] + record["children_cpu"]

    def rounded(record):
        return {key: round(value, 2) if isinstance(value, float) else value for key, value in record.items()}

    return {
        "tests": len(tests),
        "sum_wall_s": round(sum(r["wall"] for r in tests.values()), 1),
        "sum_cpu_s": round(sum(r["cpu"] for r in tests.values()), 1),
        "sum_children_cpu_s": round(sum(r["children_cpu"] for r in tests.values()), 1),
        "collection": [rounded(c) for c in collection],
        "modules_by_cpu": {name: rounded(record) for name, record in
                           sorted(modules.items(), key=lambda item: -total(item[1]))[:top]},
        "tests_by_cpu": {name: rounded(record) for name, record in
                         sorted(tests.items(), key=lambda item: -total(item[1]))[:top]},
    }


if __name__ == "__main__":
    args = sys.argv[1:]
    count = int(args[args.index("--top") + 1]) if "--top" in args else 40
    print(json.dumps(summary(Path(args[0]), count), indent=1))
