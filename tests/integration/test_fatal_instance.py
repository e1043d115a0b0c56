"""An instance whose call failed fatally (a Python exception reached pythonfmu) is refused from then on,
and freeing it frees nothing twice.

pythonfmu 0.7 releases the slave's class, instance and log queue when an exception reaches it, keeps
the pointers, and releases them again in fmi2FreeInstance: the log queue, still an attribute of the
slave, is freed while in use, and the heap is corrupted later ("corrupted double-linked list", the
PathMPPI aborts). Here PathMPPI's initialization fails on an unknown path, as a study's bad point does.
The slow test runs the host under valgrind, which names each use of a freed block, so it cannot pass
by luck (the loader without the fix: 8 reads of freed lists in Python's garbage collector at exit).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

HOST = """
import sys
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave

directory, rounds = sys.argv[1], int(sys.argv[2])
description = read_model_description(directory)
vr = {v.name: v.valueReference for v in description.modelVariables}
messages = []
log = lambda env, name, status, category, message: messages.append(message.decode())
refusals = 0
for k in range(rounds):
    slave = FMU2Slave(guid=description.guid, unzipDirectory=directory, modelIdentifier="PathMPPI",
                      instanceName=f"i{k}")
    slave.instantiate(loggingOn=False)
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.setInteger([vr["batch_size"]], [50])  # small rollouts: the test is about the instance
    bad = k % 2 == 0
    if bad:
        slave.setString([vr["path"]], ["no_such_path"])
    try:
        slave.exitInitializationMode()
    except Exception:
        assert bad
        for call in (lambda: slave.doStep(0.0, 0.02), lambda: slave.getReal([vr["steer_ref"]]), slave.terminate,
                     slave.reset):
            try:
                call()
            except Exception as refused:
                refusals += 1
    else:
        for n in range(3):
            slave.doStep(n * 0.02, 0.02)
        slave.terminate()
    slave.freeInstance()
print("refusals", refusals)
"""


def unpacked(fmu_dir: Path, tmp_path: Path) -> Path:
    directory = tmp_path / "PathMPPI"
    with zipfile.ZipFile(fmu_dir / "PathMPPI.fmu") as archive:
        archive.extractall(directory)
    return directory


def run_host(directory: Path, rounds: int, prefix: list[str] = (), **environment: str) -> subprocess.CompletedProcess:
    return subprocess.run([*prefix, sys.executable, "-c", HOST, str(directory), str(rounds)], capture_output=True,
                          text=True, timeout=1500, env={**os.environ, "OPENBLAS_NUM_THREADS": "1", **environment})


def test_calls_after_a_fatal_failure_are_refused_and_the_host_exits_cleanly(fmu_dir, tmp_path):
    # 4 rounds, as under valgrind (12 cost 0.7 s more of CPU): the refusals are counted exactly; the
    # heap corruption before the fix aborted only after ~40 rounds, and the slow valgrind test sees
    # its every use of a freed block.
    done = run_host(unpacked(fmu_dir, tmp_path), rounds=4)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.split()[-2:] == ["refusals", str(2 * 4)]
    assert "fmi2DoStep: this instance is unusable since fmi2ExitInitializationMode failed (fmi2Fatal)" in done.stdout


@pytest.mark.slow
def test_no_freed_memory_is_used_after_fatal_failures_under_valgrind(fmu_dir, tmp_path):
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.skip("valgrind is not installed")
    # PYTHONMALLOC=malloc: every Python object is a malloc block valgrind tracks.
    done = run_host(unpacked(fmu_dir, tmp_path), rounds=4, prefix=[valgrind, "--error-limit=no", "--num-callers=20"],
                    PYTHONMALLOC="malloc")
    assert done.returncode == 0, done.stderr[-3000:]
    assert "refusals 8" in done.stdout
    freed = [block for block in done.stderr.split("\n==") if "free'd" in block]
    assert freed == [], "\n".join(freed[:40])
