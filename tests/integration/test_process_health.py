"""Processes that use our FMUs stay healthy: many instances in one process, and clean exits.

pythonfmu 0.7's export library releases its interpreter state twice at exit (an atexit-registered
shared_ptr destructor, then an ELF destructor on the dangling pointer). That use-after-free
happens at every exit, but it aborts the process only when glibc's bins happen to hold the freed
block, so a plain "the process exits 0" check passes most of the time either way. Valgrind
reports the invalid access at every exit, so these tests run the exit under valgrind: with the
bug they fail every time. The FMU loader (fmus/loader/fmu_loader.c) is what keeps them green.
"""

from __future__ import annotations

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

HOST_SOURCE = Path(__file__).resolve().parents[1] / "interop" / "c" / "fmu_host.c"
# Uninitialised-value reports are CPython's own (no suppression file): only invalid accesses,
# invalid frees and mismatched frees count.
VALGRIND = ["valgrind", "-q", "--undef-value-errors=no", "--error-exitcode=99", "--num-callers=20"]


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


@pytest.fixture(scope="module")
def c_host(tmp_path_factory) -> Path:
    if shutil.which("gcc") is None or shutil.which("valgrind") is None:
        pytest.skip("needs gcc and valgrind")
    binary = tmp_path_factory.mktemp("c_host") / "fmu_host"
    subprocess.run(["gcc", "-O1", "-o", str(binary), str(HOST_SOURCE), "-ldl"], check=True)
    return binary


def unzipped(fmu: Path, directory: Path) -> tuple[Path, str]:
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(directory)
    return directory, read_model_description(str(fmu)).guid


@pytest.mark.parametrize("options", [(), ("--dlclose",)], ids=["exit", "dlclose-then-exit"])
def test_a_c_host_that_has_the_fmu_start_python_exits_without_an_invalid_access(c_host, fmu_dir, tmp_path, options):
    directory, guid = unzipped(fmu_dir / "PID.fmu", tmp_path / "PID")
    done = subprocess.run([*VALGRIND, str(c_host), *options, str(directory), "PID", guid, "0.01", "3"],
                          env={"PYTHONMALLOC": "malloc"}, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-4000:]
    assert len(done.stdout.splitlines()) == 3


MANY_INSTANCES = """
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
"""


@pytest.mark.slow
def test_a_python_process_with_many_instances_of_every_fmu_exits_without_an_invalid_access(fmu_dir):
    # About five minutes under valgrind (numpy, scipy and seven FMUs' imports).
    if shutil.which("valgrind") is None:
        pytest.skip("needs valgrind")
    done = subprocess.run([*VALGRIND, sys.executable, "-c", textwrap.dedent(MANY_INSTANCES), str(fmu_dir)],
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
