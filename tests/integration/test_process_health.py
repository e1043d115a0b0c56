"""Processes that use our FMUs stay healthy: many instances in one process, and clean exits.

pythonfmu 0.7's export library releases its interpreter state twice at exit (an atexit-registered
shared_ptr destructor, then an ELF destructor on the dangling pointer). That use-after-free
happens at every exit, but it aborts the process only when glibc's bins happen to hold the freed
block ("corrupted double-linked list": 3 of 40 many-instance processes; 2 of 14 long PathMPPI
campaign workers of a studies run on FMUs built without the loader), so a plain "the process exits 0"
check passes most of the time either way.
Valgrind reports the invalid access at every exit, and so does tests/integration/c/delete_poison.c
(the stale decrement changes a poisoned, never reused block): with the bug these tests fail every
time. The FMU loader (fmus/loader/fmu_loader.c) is what keeps them green.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from forklift_cosim.orchestration.engine.simulators import FmiSimulator
from interop.interop_support import compile_host  # the interop tests' C host, built the same way

DELETE_POISON_SOURCE = Path(__file__).resolve().parent / "c" / "delete_poison.c"
DELETE_POISON_EXIT = 97  # delete_poison.c's exit code for a write after delete
# Uninitialised-value reports are CPython's own (no suppression file): only invalid accesses,
# invalid frees and mismatched frees count. No leak search at exit: no test asks about leaks, and
# it was a fifth of each run (the PID host: 4.6 -> 3.6 s CPU).
VALGRIND = ["valgrind", "-q", "--undef-value-errors=no", "--leak-check=no", "--error-exitcode=99", "--num-callers=20"]


def test_instantiating_does_not_drain_the_entry_modules_references(python_fmu_dir):
    def instance():
        simulator = FmiSimulator("pid", python_fmu_dir / "PID.fmu")
        simulator.configure(["ref"], ["u"])
        simulator.initialize({}, {}, 0.0)
        return simulator

    instance().terminate()
    entry = vars(sys.modules["forklift_cosim_pid_fmu"])
    before = sys.getrefcount(entry)
    for _ in range(20):
        instance().terminate()
    assert sys.getrefcount(entry) == before


@pytest.fixture(scope="module")
def c_host(tmp_path_factory) -> Path:
    if shutil.which("gcc") is None:
        pytest.skip("needs gcc")
    return compile_host(tmp_path_factory.mktemp("c_host"))


def unzipped(fmu: Path, directory: Path) -> tuple[Path, str]:
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(directory)
    return directory, read_model_description(str(fmu)).guid


# Each costs 6-8 s of CPU under valgrind: slow. The default run keeps the same host's exit under
# delete_poison (test_a_c_host_that_has_the_fmu_start_python_writes_no_deleted_memory_at_exit below,
# 0.2 s), which fails at every exit with the double release; valgrind also sees invalid reads and frees.
@pytest.mark.slow
@pytest.mark.parametrize("options", [(), ("--dlclose",)], ids=["exit", "dlclose-then-exit"])
def test_a_c_host_that_has_the_fmu_start_python_exits_without_an_invalid_access(c_host, python_fmu_dir, tmp_path, options):
    if shutil.which("valgrind") is None:
        pytest.skip("needs valgrind")
    directory, guid = unzipped(python_fmu_dir / "PID.fmu", tmp_path / "PID")
    done = subprocess.run([*VALGRIND, str(c_host), *options, str(directory), "PID", guid, "0.01", "3"],
                          env={"PYTHONMALLOC": "malloc"}, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-4000:]
    assert len(done.stdout.splitlines()) == 3


MANY_INSTANCES = Path(__file__).resolve().parents[2] / "tools" / "many_instances.py"


@pytest.mark.slow
def test_a_python_process_with_many_instances_of_every_fmu_exits_without_an_invalid_access(fmu_dir):
    # About five minutes under valgrind (numpy, scipy and seven FMUs' imports).
    if shutil.which("valgrind") is None:
        pytest.skip("needs valgrind")
    done = subprocess.run([*VALGRIND, sys.executable, str(MANY_INSTANCES), str(fmu_dir)],
                          env={"PYTHONMALLOC": "malloc", "PATH": "/usr/bin:/bin"}, capture_output=True, text=True,
                          timeout=1800)
    # ld.so's word-wise strncmp over strdup'd rpaths is a known valgrind false positive: count
    # only the reports with one of the FMU binaries in their stack.
    ours = [report for report in valgrind_reports(done.stderr) if "binaries/linux64" in report]
    assert "done" in done.stdout and not ours, "\n\n".join(ours)[-4000:]


def valgrind_reports(stderr: str) -> list[str]:
    """Valgrind's reports: runs of '==PID== ...' lines separated by a bare '==PID==' line."""
    reports, current = [], []
    for line in stderr.splitlines():
        body = re.sub(r"^==\d+==\s?", "", line)
        if body.strip():
            current.append(body)
        elif current:
            reports.append("\n".join(current))
            current = []
    return reports + (["\n".join(current)] if current else [])


# --- the exit of a campaign worker, without valgrind ---------------------------------------------

@pytest.fixture(scope="module")
def delete_poison(tmp_path_factory) -> Path:
    """tests/integration/c/delete_poison.c compiled: LD_PRELOAD it to fail a process (exit 97) that
    writes into deleted C++ memory, exit handlers and library destructors included."""
    if shutil.which("gcc") is None:
        pytest.skip("needs gcc")
    library = tmp_path_factory.mktemp("delete_poison") / "delete_poison.so"
    subprocess.run(["gcc", "-shared", "-fPIC", "-O1", "-Wall", "-o", str(library), str(DELETE_POISON_SOURCE),
                    "-lpthread"], check=True)
    return library


@pytest.mark.parametrize("options", [(), ("--dlclose",)], ids=["exit", "dlclose-then-exit"])
def test_a_c_host_that_has_the_fmu_start_python_writes_no_deleted_memory_at_exit(c_host, delete_poison, python_fmu_dir,
                                                                                  tmp_path, options):
    # The loader starts Python in a host that has none; pythonfmu's library alone cannot load there
    # (libpython's symbols are missing), so the control without the loader is the Python process's below.
    directory, guid = unzipped(python_fmu_dir / "PID.fmu", tmp_path / "PID")
    done = subprocess.run([str(c_host), *options, str(directory), "PID", guid, "0.01", "3"],
                          env={"LD_PRELOAD": str(delete_poison)}, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-4000:]  # with the double release: 97, "written after delete"
    assert len(done.stdout.splitlines()) == 3


# The failing case of the last studies run (c12_mppi moving_0.3: PathMPPI, 2 kHz electrical layer,
# 1.2 m/s start), cut to 0.2 s: the double release is at exit, whatever the run's length.
MPPI_WORKER = """
[campaign]
name = "exit"
[[scenarios]]
name = "c12_mppi"
stop_time = 0.2
path = "s_curve"
tracker = "mppi"
seed = 1
rates = { plant = 2000, steer_current = 2000, drive_current = 2000 }
set = { "tracker.temperature" = 0.3, "tracker.approach_distance" = 0.3, "plant.v0" = 1.2 }
"""


# python -c, the fallback where no launcher forks (not Linux, or it did not start), is slow (2 s of
# CPU: a second interpreter's imports): its exit is the interpreter's normal one, as the forked
# worker's (default), and test_the_exit_check_fails_every_time_without_the_loader guards a python -c
# process's exit with the loader.
@pytest.mark.parametrize("forked", [pytest.param(False, marks=pytest.mark.slow), True],
                         ids=["python-c", "forked-by-the-launcher"])
def test_a_campaign_worker_running_pathmppi_writes_no_deleted_memory_at_exit(delete_poison, fmu_dir, tmp_path,
                                                                              monkeypatch, forked):
    from forklift_cosim.orchestration import campaign as cp
    from forklift_cosim.orchestration.campaign.supervisor import start_launcher
    from forklift_cosim.orchestration.campaign.supervisor import execute_run, worker_environment

    source = tmp_path / "exit.toml"
    source.write_text(MPPI_WORKER)
    campaign, runs = cp.prepare(source, fmu_dir=fmu_dir, warn=pytest.fail, build=False)
    (task,) = cp.make_tasks(campaign, runs, tmp_path / "runs", fmu_dir)
    monkeypatch.setenv("LD_PRELOAD", str(delete_poison))  # the worker process inherits it (or the launcher)
    launcher = start_launcher(worker_environment()) if forked else None
    assert launcher is not None or not forked
    try:
        record = execute_run(task, launcher)
    finally:
        if launcher is not None:
            launcher.close()
    assert record["status"] == "ok", record["error"]  # with the bug: crashed, exited with code 97
    if launcher is not None:  # the run's worker was forked, not started as a process of its own
        assert launcher.started == 1


ONE_INSTANCE = """
    import sys
    from pathlib import Path
    from forklift_cosim.orchestration.engine.simulators import FmiSimulator
    simulator = FmiSimulator("pid", Path(sys.argv[1]))
    simulator.configure([], [])
    simulator.initialize({}, {}, 0.0)
    simulator.do_step(0.0, 0.01)
    simulator.terminate()
    print("done")
"""


@pytest.mark.slow  # ~1.4 s of CPU: the control that the default exit checks above can fail; it guards the test, not the FMU
def test_the_exit_check_fails_every_time_without_the_loader(delete_poison, python_fmu_dir, tmp_path):
    """The control: the same PID FMU with pythonfmu 0.7's own library as its binary (no loader)."""
    import pythonfmu

    if not pythonfmu.__version__.startswith("0.7."):
        pytest.skip(f"the double release at exit is pythonfmu 0.7's; this is {pythonfmu.__version__}")
    bare = tmp_path / "PID.fmu"
    with zipfile.ZipFile(python_fmu_dir / "PID.fmu") as original, zipfile.ZipFile(bare, "w") as copy:
        for item in original.infolist():
            name = "binaries/linux64/pythonfmu-export.so" if item.filename == "binaries/linux64/PID.so" else item.filename
            copy.writestr(item, original.read(name))
    script = textwrap.dedent(ONE_INSTANCE)
    for fmu, code in ((python_fmu_dir / "PID.fmu", 0), (bare, DELETE_POISON_EXIT), (bare, DELETE_POISON_EXIT)):
        done = subprocess.run([sys.executable, "-c", script, str(fmu)], capture_output=True, text=True, timeout=120,
                              env={**os.environ, "LD_PRELOAD": str(delete_poison)})
        assert "done" in done.stdout and done.returncode == code, (fmu, done.returncode, done.stderr[-2000:])
    assert "a 128-byte block was written at offset 8 after delete" in done.stderr  # pythonfmu's control block
