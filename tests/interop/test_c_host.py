"""Every FMU runs in a plain C host and gives the numbers it gives through fmpy, to the last bit.

The host (tests/interop/c/fmu_host.c) is compiled here with gcc; it dlopens the FMU's
binaries/linux64/<Model>.so with no FMI library and no Python of its own. The FMUs' binaries leave
every Python symbol undefined, so the host runs with libpython preloaded, PYTHONHOME at the
interpreter's base prefix and PYTHONPATH at a site-packages holding numpy and scipy (this venv's).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave

from forklift_cosim.fmus.builder import available_specs

HOST_SOURCE = Path(__file__).parent / "c" / "fmu_host.c"
MODELS = [spec.model_name for spec in available_specs()]
STEPS = 20
# Real parameters and inputs set in initialization mode: a working point where each law does something.
STIMULI = {
    "ForkliftPlant": {"drive_voltage": 12.0, "steer_voltage": 3.0, "valve_cmd": 0.5, "payload_mass": 600.0},
    "CurrentLoop": {"i_ref": 20.0, "i_meas": 5.0, "omega": 10.0, "v_bus": 48.0},
    "PID": {"kp": 2.0, "ki": 0.5, "kd": 0.1, "ref": 1.0, "meas": 0.2},
    "ForkLoop": {"height_ref": 0.12, "height": 0.1, "payload_mass": 300.0},
    "PathLQR": {"x": 0.1, "y": 0.2, "yaw": 0.05, "v": 0.5},
    "PathMPPI": {"x": 0.1, "y": 0.2, "yaw": 0.05, "v": 0.5},
    # time_limit 0: no wall-clock cap on OSQP, whose trips on a loaded host would make the two runs differ.
    "PathMPC": {"x": 0.1, "y": 0.2, "yaw": 0.05, "v": 0.5, "time_limit": 0.0},
}


def libpython() -> Path | None:
    """The running interpreter's shared libpython (libpython3.X.so.1.0), or None for a static build."""
    name, directory = sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LIBDIR")
    if not (name and directory and ".so" in name):
        return None
    path = Path(directory) / name
    return path if path.exists() else None


def host_environment(preload: bool = True) -> dict[str, str]:
    site_packages = dict.fromkeys([sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]])
    env = {key: value for key, value in os.environ.items() if not key.startswith("PYTHON")}
    env.update(PYTHONHOME=sys.base_prefix, PYTHONPATH=os.pathsep.join(site_packages))
    if preload:
        env["LD_PRELOAD"] = str(libpython())
    return env


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    if shutil.which("gcc") is None:
        pytest.skip("gcc is not installed")
    if libpython() is None:
        pytest.skip("this Python has no shared libpython to preload (built without --enable-shared)")
    binary = tmp_path_factory.mktemp("c_host") / "fmu_host"
    subprocess.run(["gcc", "-O1", "-Wall", "-Wextra", "-Werror", "-o", str(binary), str(HOST_SOURCE), "-ldl"],
                   check=True, capture_output=True, text=True)
    return binary


class Case:
    """One FMU, unzipped, with the value references of its stimuli and of all its Real outputs."""

    def __init__(self, fmu: Path, directory: Path):
        self.description = read_model_description(str(fmu))
        self.model = self.description.coSimulation.modelIdentifier
        with zipfile.ZipFile(fmu) as archive:
            archive.extractall(directory)
        self.directory = directory
        self.step = float(self.description.defaultExperiment.stepSize)
        variables = {v.name: v for v in self.description.modelVariables}
        stimuli = STIMULI.get(self.description.modelName, {})
        self.sets = [(variables[name].valueReference, value) for name, value in stimuli.items() if name in variables]
        outputs = [v for v in self.description.modelVariables if v.causality == "output" and v.type == "Real"]
        self.outputs = [v.valueReference for v in outputs]
        self.output_starts = [float(v.start) for v in outputs]

    def in_c_host(self, host: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
        argv = [str(host), str(self.directory), self.model, self.description.guid, repr(self.step), str(STEPS)]
        for vr, value in self.sets:
            argv += ["set", str(vr), repr(value)]
        for vr in self.outputs:
            argv += ["get", str(vr)]
        return subprocess.run(argv, env=env, capture_output=True, text=True, timeout=120)

    def through_fmpy(self) -> list[list[float]]:
        slave = FMU2Slave(guid=self.description.guid, unzipDirectory=str(self.directory), modelIdentifier=self.model,
                          instanceName="fmpy_host")
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        if self.sets:
            slave.setReal([vr for vr, _ in self.sets], [value for _, value in self.sets])
        slave.exitInitializationMode()
        rows = []
        for n in range(STEPS):
            slave.doStep(currentCommunicationPoint=n * self.step, communicationStepSize=self.step)
            rows.append([(n + 1) * self.step, *slave.getReal(self.outputs)])
        slave.terminate()
        slave.freeInstance()
        return rows


@pytest.mark.parametrize("model", MODELS)
def test_fmu_runs_in_a_plain_c_host_like_through_fmpy(host, fmu_dir, tmp_path, model):
    case = Case(fmu_dir / f"{model}.fmu", tmp_path / model)
    done = case.in_c_host(host, host_environment())
    assert done.returncode == 0, done.stderr
    in_c = [[float(text) for text in line.split()] for line in done.stdout.splitlines()]
    through_fmpy = case.through_fmpy()
    assert len(in_c) == STEPS and in_c == through_fmpy  # %.17g: the same doubles
    assert in_c[-1][1:] != case.output_starts  # the law computed something


def test_without_libpython_preloaded_the_binary_does_not_load(host, fmu_dir, tmp_path):
    case = Case(fmu_dir / "PID.fmu", tmp_path / "PID")
    done = case.in_c_host(host, host_environment(preload=False))
    assert done.returncode == 2
    assert "undefined symbol: _Py_NoneStruct" in done.stderr
