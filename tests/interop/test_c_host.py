"""Every FMU runs in a plain C host and gives the numbers it gives through fmpy, to the last bit.

The host (tests/interop/c/fmu_host.c) is compiled here with gcc; it dlopens the FMU's
binaries/linux64/<Model>.so (RTLD_LOCAL, or RTLD_GLOBAL) with no FMI library and no Python of its
own, in a bare environment (no LD_PRELOAD, PYTHONHOME or PYTHONPATH; only one BLAS thread), and exits
normally, running every exit handler. The FMU's loader starts Python from what the build recorded.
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


# Like `env -i`, but for one BLAS thread (as in every test process, tests/conftest.py): nothing the
# loader reads, and PathMPC's gain schedule takes a tenth of the time.
BARE_ENVIRONMENT: dict[str, str] = {"OPENBLAS_NUM_THREADS": "1"}


def libpython() -> Path | None:
    """The running interpreter's shared libpython (libpython3.X.so.1.0), or None for a static build."""
    name, directory = sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LIBDIR")
    if not (name and directory and ".so" in name):
        return None
    path = Path(directory) / name
    return path if path.exists() else None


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
        self.output_starts = [None if v.start is None else float(v.start) for v in outputs]  # None: calculated

    def in_c_host(self, host: Path, env: dict[str, str], options=(), guid: str | None = None,
                  steps: int = STEPS) -> subprocess.CompletedProcess:
        argv = [str(host), *options, str(self.directory), self.model, guid or self.description.guid,
                repr(self.step), str(steps)]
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
        self.initial_outputs = slave.getReal(self.outputs)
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
    done = case.in_c_host(host, BARE_ENVIRONMENT)
    assert done.returncode == 0, done.stderr
    in_c = [[float(text) for text in line.split()] for line in done.stdout.splitlines()]
    through_fmpy = case.through_fmpy()
    assert len(in_c) == STEPS and in_c == through_fmpy  # %.17g: the same doubles
    assert in_c[-1][1:] != case.initial_outputs  # the law computed something in the steps


@pytest.mark.parametrize("options", [("--global",), ("--dlclose",), ("--global", "--dlclose")])
def test_loaded_globally_or_unloaded_before_exit(host, fmu_dir, tmp_path, options):
    # PathMPPI imports scipy; before the loader, its interpreter's finalization at exit crashed.
    case = Case(fmu_dir / "PathMPPI.fmu", tmp_path / "PathMPPI")
    done = case.in_c_host(host, BARE_ENVIRONMENT, options, steps=2)
    assert done.returncode == 0, done.stderr
    assert len(done.stdout.splitlines()) == 2


def test_a_wrong_guid_is_refused_with_a_reason(host, python_fmu_dir, tmp_path):
    case = Case(python_fmu_dir / "PID.fmu", tmp_path / "PID")
    done = case.in_c_host(host, BARE_ENVIRONMENT, guid="{00000000-0000-4000-8000-000000000000}")
    assert done.returncode == 1
    assert "fmi2Instantiate: GUID {00000000-0000-4000-8000-000000000000} does not match" in done.stderr
    assert case.description.guid in done.stderr


def test_a_missing_libpython_is_named(host, python_fmu_dir, tmp_path):
    case = Case(python_fmu_dir / "PID.fmu", tmp_path / "PID")
    done = case.in_c_host(host, {**BARE_ENVIRONMENT, "FORKLIFT_COSIM_LIBPYTHON": "/nonexistent/libpython3.so"})
    assert done.returncode == 1
    assert "cannot load libpython /nonexistent/libpython3.so" in done.stderr
    assert "FORKLIFT_COSIM_LIBPYTHON" in done.stderr


def test_the_recorded_runtime_can_be_overridden(host, fmu_dir, tmp_path):
    # What another machine does: name its own libpython, home and site-packages.
    case = Case(fmu_dir / "PathLQR.fmu", tmp_path / "PathLQR")
    record = case.directory / "resources" / "forklift_cosim_runtime.txt"
    kept = [line for line in record.read_text().splitlines() if line.startswith(("guid=", "types="))]
    record.write_text("\n".join(kept) + "\n")  # as if built elsewhere: nothing of this machine's Python
    site = os.pathsep.join(dict.fromkeys([sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]]))
    done = case.in_c_host(host, BARE_ENVIRONMENT)
    assert done.returncode == 1 and "no libpython was recorded" in done.stderr
    done = case.in_c_host(host, {**BARE_ENVIRONMENT, "FORKLIFT_COSIM_LIBPYTHON": str(libpython()),
                                 "FORKLIFT_COSIM_PYTHONHOME": sys.base_prefix, "FORKLIFT_COSIM_PYTHONPATH": site})
    assert done.returncode == 0, done.stderr
    assert len(done.stdout.splitlines()) == STEPS


def test_a_python_host_runs_the_fmu_in_its_own_interpreter(fmu_dir, tmp_path):
    # The loader finds the host's interpreter running and maps no libpython of its own: pointed at
    # a copy under another name, it would map a second one.
    if libpython() is None:
        pytest.skip("this Python has no shared libpython")
    other = tmp_path / "libpython-other.so"
    shutil.copy(libpython(), other)
    script = (
        "import sys\n"
        "from fmpy import simulate_fmu\n"
        "simulate_fmu(sys.argv[1], stop_time=0.06, output_interval=0.02)\n"
        "maps = {line.split()[-1] for line in open('/proc/self/maps') if 'libpython' in line}\n"
        "print(len(maps))\n"
    )
    done = subprocess.run([sys.executable, "-c", script, str(fmu_dir / "PathLQR.fmu")], capture_output=True,
                          text=True, timeout=120, env={**os.environ, "FORKLIFT_COSIM_LIBPYTHON": str(other)})
    assert done.returncode == 0, done.stderr[-2000:]
    assert int(done.stdout.split()[-1]) == 1
