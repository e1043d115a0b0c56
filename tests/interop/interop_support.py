"""Helpers of the interop tests (a module of its own: `conftest` is not importable by name)."""

from __future__ import annotations

import glob
import os
import shutil
import subprocess
import sysconfig
import zipfile
from functools import cache
from pathlib import Path

from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave

DATA = Path(__file__).parent / "data"
HOST_SOURCE = Path(__file__).parent / "c" / "fmu_host.c"
_ROOT = Path(__file__).resolve().parents[2]
# the FMI 2.0 headers and the C hosts' shared header (tests/c/fmi2_host.h)
HOST_INCLUDES = ("-I", str(_ROOT / "fmus" / "native" / "fmi2"), "-I", str(_ROOT / "tests" / "c"))
STEPS = 20


def zip_ssp(out: Path, ssd_dir: Path, fmus: dict[str, Path], ssd_text: str | None = None) -> Path:
    """An .ssp of `ssd_dir`'s files (SystemStructure.ssd, resources/*.ssv) plus FMUs at the given entry names."""
    with zipfile.ZipFile(out, "w") as archive:
        for path in sorted(ssd_dir.rglob("*")):
            if path.is_file():
                name = path.relative_to(ssd_dir).as_posix()
                if name == "SystemStructure.ssd" and ssd_text is not None:
                    archive.writestr(name, ssd_text)
                else:
                    archive.write(path, name)
        for entry, fmu in fmus.items():
            archive.write(fmu, entry)
    return out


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


def compile_host(directory: Path) -> Path:
    """tests/interop/c/fmu_host.c, compiled with gcc into directory/fmu_host."""
    binary = directory / "fmu_host"
    subprocess.run(["gcc", "-O1", "-Wall", "-Wextra", "-Werror", *HOST_INCLUDES, "-o", str(binary), str(HOST_SOURCE),
                    "-ldl"], check=True, capture_output=True, text=True)
    return binary


class Case:
    """One FMU, unzipped, with the value references of its stimuli and of all its Real outputs."""

    def __init__(self, fmu: Path, directory: Path, stimuli: dict[str, dict[str, float]] | None = None):
        self.description = read_model_description(str(fmu))
        self.model = self.description.coSimulation.modelIdentifier
        with zipfile.ZipFile(fmu) as archive:
            archive.extractall(directory)
        self.directory = directory
        self.step = float(self.description.defaultExperiment.stepSize)
        variables = {v.name: v for v in self.description.modelVariables}
        stimuli = (stimuli or {}).get(self.description.modelName, {})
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

    def through_fmpy(self, steps: int = STEPS) -> list[list[float]]:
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
        for n in range(steps):
            slave.doStep(currentCommunicationPoint=n * self.step, communicationStepSize=self.step)
            rows.append([(n + 1) * self.step, *slave.getReal(self.outputs)])
        slave.terminate()
        slave.freeInstance()
        return rows


@cache
def python_of(minor: int) -> dict[str, str] | None:
    """Another Python 3.minor of this machine: its executable, shared libpython and home, or None."""
    root = os.environ.get("PYENV_ROOT", str(Path.home() / ".pyenv"))
    candidates = sorted(glob.glob(f"{root}/versions/3.{minor}.*/bin/python3.{minor}"))
    candidates += [found for found in [shutil.which(f"python3.{minor}")] if found]
    script = ("import sys, sysconfig as s; print(sys.executable); print(sys.base_prefix); "
              "print(s.get_config_var('LIBDIR') + '/' + (s.get_config_var('INSTSONAME') or ''))")
    for candidate in candidates:
        done = subprocess.run([candidate, "-c", script], capture_output=True, text=True, timeout=60)
        lines = done.stdout.split("\n")
        if done.returncode == 0 and len(lines) >= 3 and lines[2].endswith(".so.1.0") and Path(lines[2]).exists():
            return {"python": lines[0], "home": lines[1], "libpython": lines[2]}
    return None
