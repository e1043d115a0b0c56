"""FMUs built under this Python run in fmpy hosts of the other supported versions (3.11 to 3.13), in
the host's own interpreter, and give this Python's numbers (docs/python-fmus.md, "Python versions").

Each other version gets a venv made by the project's uv (.tools/bin/uv, `make sync`) with the same
numpy, scipy, fmpy and osqp versions as this one, offline from uv's cache: the difference is the
interpreter only. A version this machine lacks, or whose wheels are not in the cache, is skipped.
"""

from __future__ import annotations

import importlib.metadata
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from interop_support import BARE_ENVIRONMENT, python_of

from forklift_cosim.fmus.builder import available_specs

pytestmark = pytest.mark.slow
UV = Path(__file__).resolve().parents[2] / ".tools" / "bin" / "uv"
PACKAGES = ("numpy", "scipy", "fmpy", "osqp")
STEPS = 25
# Every FMU from its defaults, with inputs that make each law act (as in test_c_host's STIMULI).
RUN = """
import json, sys
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
stimuli = json.loads(sys.argv[2])
results = {}
for directory in sys.argv[3:]:
    description = read_model_description(directory)
    model = description.coSimulation.modelIdentifier
    variables = {v.name: v for v in description.modelVariables}
    outputs = [v.valueReference for v in description.modelVariables if v.causality == "output" and v.type == "Real"]
    step = float(description.defaultExperiment.stepSize)
    slave = FMU2Slave(guid=description.guid, unzipDirectory=directory, modelIdentifier=model, instanceName="v")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    sets = [(variables[n].valueReference, value) for n, value in stimuli.get(model, {}).items() if n in variables]
    if sets:
        slave.setReal([vr for vr, _ in sets], [value for _, value in sets])
    slave.exitInitializationMode()
    rows = []
    for n in range(int(sys.argv[1])):
        slave.doStep(n * step, step)
        rows.append(slave.getReal(outputs))
    slave.terminate()
    slave.freeInstance()
    results[model] = rows
print(json.dumps({"python": sys.version.split()[0], "results": results}))
"""
STIMULI = {
    "ForkliftPlant": {"drive_voltage": 12.0, "steer_voltage": 3.0, "valve_cmd": 0.5},
    "CurrentLoop": {"i_ref": 20.0, "i_meas": 5.0, "omega": 10.0, "v_bus": 48.0},
    "PID": {"kp": 2.0, "ki": 0.5, "ref": 1.0, "meas": 0.2},
    "ForkLoop": {"height_ref": 0.12, "height": 0.1},
    "PathLQR": {"x": 0.1, "y": 0.2, "yaw": 0.05, "v": 0.5},
    "PathMPPI": {"x": 0.1, "y": 0.2, "yaw": 0.05, "v": 0.5},
    "PathPID": {"x": 0.1, "y": 0.2, "yaw": 0.05, "v": 0.5},
    "PathMPC": {"x": 0.1, "y": 0.2, "yaw": 0.05, "v": 0.5, "time_limit": 0.0},
}


def venv_of(minor: int, directory: Path) -> Path:
    other = python_of(minor)
    if other is None:
        pytest.skip(f"no Python 3.{minor} on this machine")
    if not UV.exists():
        pytest.skip(f"{UV} is missing: run `make sync`")
    subprocess.run([str(UV), "venv", "-q", "-p", other["python"], str(directory)], check=True, timeout=120)
    python = directory / "bin" / "python"
    pins = [f"{name}=={importlib.metadata.version(name)}" for name in PACKAGES]
    done = subprocess.run([str(UV), "pip", "install", "-q", "--offline", "-p", str(python), *pins],
                          capture_output=True, text=True, timeout=300)
    if done.returncode != 0:
        pytest.skip(f"{', '.join(pins)} for Python 3.{minor} are not in uv's cache: {done.stderr.strip()[:200]}")
    return python


def results_in(python: Path, directories: list[Path]) -> dict:
    done = subprocess.run([str(python), "-c", RUN, str(STEPS), json.dumps(STIMULI), *map(str, directories)],
                          capture_output=True, text=True, timeout=600, env=BARE_ENVIRONMENT)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.splitlines()[-1])


@pytest.mark.parametrize("minor", [minor for minor in (11, 12, 13) if minor != sys.version_info.minor])
def test_fmus_built_here_run_in_another_python_version_with_the_same_numbers(fmu_dir, tmp_path, minor):
    python = venv_of(minor, tmp_path / "venv")
    directories = []
    for spec in available_specs():
        directory = tmp_path / spec.model_name
        with zipfile.ZipFile(fmu_dir / f"{spec.model_name}.fmu") as archive:
            archive.extractall(directory)
        directories.append(directory)
    here, there = results_in(Path(sys.executable), directories), results_in(python, directories)
    assert there["python"].startswith(f"3.{minor}.")
    assert sorted(there["results"]) == sorted(spec.model_name for spec in available_specs())
    for model, rows in here["results"].items():
        assert len(rows) == STEPS
        assert there["results"][model] == rows, model  # the same doubles (JSON keeps all 17 digits)
