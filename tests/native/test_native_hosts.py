"""The native FMUs where no Python is: copies far from the build, an empty environment, a bare C host
(tests/native/c/system_host.c, RTLD_LOCAL) running a system of them in one process, which never maps
libpython; the same system through fmpy gives the same doubles."""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave

from forklift_cosim.fmus.native_build import NATIVE_BY_NAME

HOST_SOURCE = Path(__file__).parent / "c" / "system_host.c"
BASE_STEP, STEPS = 1e-4, 3000
# (model, every base steps, Real sets, gets); then the wiring (from, output, to, input). A working point
# where each law acts: the PID drives the current loop's reference and the fork loop's height reference.
SYSTEM = (
    ("PID", 10, {"kp": 2.0, "ki": 0.5, "kd": 0.01, "ref": 1.0, "u_min": -40.0, "u_max": 40.0}, ("u", "i_term")),
    ("CurrentLoop", 1, {"i_meas": 5.0, "omega": 10.0, "v_bus": 48.0}, ("voltage",)),
    ("ForkLoop", 10, {"height": 0.5, "payload_mass": 300.0}, ("valve_cmd", "height_error")),
)
WIRES = ((0, "u", 1, "i_ref"), (1, "voltage", 0, "meas"), (0, "i_term", 2, "height_ref"))


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    compiler = shutil.which("cc")
    if compiler is None:
        pytest.skip("no C compiler (cc)")
    binary = tmp_path_factory.mktemp("system_host") / "system_host"
    subprocess.run([compiler, "-O1", "-Wall", "-Wextra", "-Werror", "-o", str(binary), str(HOST_SOURCE), "-ldl"],
                   check=True, capture_output=True, text=True)
    return binary


def far_copies(fmu_dir: Path, directory: Path) -> dict[str, Path]:
    """Each native FMU copied and unzipped into directory (nothing of the build's tree is reachable)."""
    unzipped = {}
    directory.mkdir(parents=True)
    for model in NATIVE_BY_NAME:
        copy = directory / f"{model}.fmu"
        shutil.copyfile(fmu_dir / f"{model}.fmu", copy)
        with zipfile.ZipFile(copy) as archive:
            archive.extractall(directory / model)
        unzipped[model] = directory / model
    return unzipped


class Wired:
    """SYSTEM's FMUs with their descriptions, as arguments for the host and for fmpy."""

    def __init__(self, unzipped: dict[str, Path]):
        self.unzipped = unzipped
        self.descriptions = [read_model_description(str(unzipped[model])) for model, *_ in SYSTEM]
        self.vr = [{v.name: v.valueReference for v in d.modelVariables} for d in self.descriptions]

    def host_arguments(self) -> list[str]:
        argv = [repr(BASE_STEP), str(STEPS)]
        for k, (model, every, sets, gets) in enumerate(SYSTEM):
            argv += ["fmu", str(self.unzipped[model]), model, self.descriptions[k].guid, str(every)]
            for name, value in sets.items():
                argv += ["set", str(self.vr[k][name]), repr(value)]
            for name in gets:
                argv += ["get", str(self.vr[k][name])]
        for source, output, target, input_ in WIRES:
            argv += ["connect", str(source), str(self.vr[source][output]), str(target), str(self.vr[target][input_])]
        return argv

    def through_fmpy(self) -> list[list[float]]:
        slaves = []
        for k, (model, _every, sets, _gets) in enumerate(SYSTEM):
            slave = FMU2Slave(guid=self.descriptions[k].guid, unzipDirectory=str(self.unzipped[model]),
                              modelIdentifier=model, instanceName=f"fmu{k}")
            slave.instantiate()
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            slave.setReal([self.vr[k][n] for n in sets], list(sets.values()))
            slave.exitInitializationMode()
            slaves.append(slave)
        rows = []
        for n in range(STEPS):
            for k, (_model, every, _sets, _gets) in enumerate(SYSTEM):
                if n % every:
                    continue
                for source, output, target, input_ in WIRES:
                    if target == k:
                        value = slaves[source].getReal([self.vr[source][output]])
                        slaves[k].setReal([self.vr[k][input_]], value)
                slaves[k].doStep(n * BASE_STEP, every * BASE_STEP)
            row = [(n + 1) * BASE_STEP]
            for k, (_model, _every, _sets, gets) in enumerate(SYSTEM):
                row += slaves[k].getReal([self.vr[k][name] for name in gets])
            rows.append(row)
        for slave in slaves:
            slave.terminate()
            slave.freeInstance()
        return rows


def test_a_bare_c_host_runs_a_system_of_native_fmus_with_no_environment_and_no_python(host, fmu_dir, tmp_path):
    wired = Wired(far_copies(fmu_dir, tmp_path / "far"))
    done = subprocess.run([str(host), "--no-python", *wired.host_arguments()], env={}, cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "libpython mappings: 0" in done.stderr
    in_c = [[float(x) for x in line.split()] for line in done.stdout.splitlines()]
    assert len(in_c) == STEPS and in_c == wired.through_fmpy()  # %.17g: the same doubles
    assert len({tuple(row[1:]) for row in in_c}) > STEPS // 20  # the system moved


def test_the_host_sees_libpython_when_an_fmu_maps_it(host, python_fmu_dir, tmp_path):
    """The check can fail: the PID's Python twin maps libpython into the host."""
    python_pid = python_fmu_dir / "PID.fmu"
    with zipfile.ZipFile(python_pid) as archive:
        archive.extractall(tmp_path / "PID")
    guid = read_model_description(str(python_pid)).guid
    done = subprocess.run([str(host), "--no-python", repr(1e-3), "3", "fmu", str(tmp_path / "PID"), "PID", guid, "1"],
                          env={"OPENBLAS_NUM_THREADS": "1"}, capture_output=True, text=True, timeout=120)
    assert done.returncode == 3, done.stderr
    assert "libpython mappings: 0" not in done.stderr


def test_fmucheck_finds_nothing_in_copies_far_from_the_build_with_no_environment(fmu_dir, tmp_path):
    """fmuCheck (FORKLIFT_COSIM_FMUCHECK; not shipped: build it from its public sources) through
    tools/fmucheck.py, which runs it with an empty environment."""
    import json
    import os
    import sys

    fmucheck = os.environ.get("FORKLIFT_COSIM_FMUCHECK")
    if not fmucheck:
        pytest.skip("FORKLIFT_COSIM_FMUCHECK is not set (the path of an fmuCheck binary)")
    far = tmp_path / "far"
    far.mkdir()
    for model in NATIVE_BY_NAME:
        shutil.copyfile(fmu_dir / f"{model}.fmu", far / f"{model}.fmu")
    tool = Path(__file__).resolve().parents[2] / "tools" / "fmucheck.py"
    done = subprocess.run([sys.executable, str(tool), fmucheck, "--fmu-dir", str(far)], capture_output=True,
                          text=True, timeout=600)
    results = json.loads(done.stdout)
    assert {r["fmu"] for r in results} == set(NATIVE_BY_NAME)
    for r in results:
        assert (r["checker_warnings"], r["checker_errors"], r["fmu_warnings_and_errors"]) == (0, 0, 0), r
        assert r["exit"] == "exit 0" and r["simulation_completed"] and r["last_row_at_stop_time"], r
    assert done.returncode == 0, done.stderr
