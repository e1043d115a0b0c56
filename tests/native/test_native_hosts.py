"""The native FMUs where no Python is: copies far from the build, an empty environment, a bare C host
(tests/native/c/system_host.c, RTLD_LOCAL) running a system of them in one process, which never maps
libpython; the same system through fmpy gives the same doubles."""

from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave

from forklift_cosim.fmus.native_build import NATIVE_BY_NAME

HOST_SOURCE = Path(__file__).parent / "c" / "system_host.c"
_ROOT = Path(__file__).resolve().parents[2]
# the FMI 2.0 headers and the C hosts' shared header (tests/c/fmi2_host.h)
HOST_INCLUDES = ("-I", str(_ROOT / "fmus" / "native" / "fmi2"), "-I", str(_ROOT / "tests" / "c"))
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
    subprocess.run([compiler, "-O1", "-Wall", "-Wextra", "-Werror", *HOST_INCLUDES, "-o", str(binary), str(HOST_SOURCE),
                    "-ldl"], check=True, capture_output=True, text=True)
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
    """A system's FMUs with their descriptions, as arguments for the host and for fmpy: (model, every base
    steps, sets (Real, Enumeration item or String values), gets) per FMU and the wires, as SYSTEM and WIRES."""

    def __init__(self, unzipped: dict[str, Path], system=SYSTEM, wires=WIRES, base_step: float = BASE_STEP,
                 steps: int = STEPS):
        self.unzipped, self.system, self.wires, self.base_step, self.steps = unzipped, system, wires, base_step, steps
        self.descriptions = [read_model_description(str(unzipped[model])) for model, *_ in system]
        self.variables = [{v.name: v for v in d.modelVariables} for d in self.descriptions]
        self.vr = [{name: v.valueReference for name, v in variables.items()} for variables in self.variables]

    def _typed(self, k: int, name: str, value) -> tuple[str, object]:
        """("set" | "seti" | "sets", the FMI value) of a set: an Enumeration's item name becomes its value."""
        variable = self.variables[k][name]
        if variable.type == "String":
            return "sets", str(value)
        if variable.type == "Enumeration":
            items = [item.name for item in variable.declaredType.items]
            return "seti", items.index(value) + 1 if isinstance(value, str) else int(value)
        if variable.type != "Real":
            raise ValueError(f"{name}: the host sets Real, Enumeration and String values, not {variable.type}")
        return "set", float(value)

    def host_arguments(self) -> list[str]:
        argv = [repr(self.base_step), str(self.steps)]
        for k, (model, every, sets, gets) in enumerate(self.system):
            argv += ["fmu", str(self.unzipped[model]), model, self.descriptions[k].guid, str(every)]
            for name, value in sets.items():
                kind, typed = self._typed(k, name, value)
                argv += [kind, str(self.vr[k][name]), typed if kind == "sets" else repr(typed)]
            for name in gets:
                argv += ["get", str(self.vr[k][name])]
        for source, output, target, input_ in self.wires:
            argv += ["connect", str(source), str(self.vr[source][output]), str(target), str(self.vr[target][input_])]
        return argv

    def through_fmpy(self) -> list[list[float]]:
        slaves = []
        for k, (model, _every, sets, _gets) in enumerate(self.system):
            slave = FMU2Slave(guid=self.descriptions[k].guid, unzipDirectory=str(self.unzipped[model]),
                              modelIdentifier=model, instanceName=f"fmu{k}")
            slave.instantiate()
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            for name, value in sets.items():
                kind, typed = self._typed(k, name, value)
                setter = {"set": slave.setReal, "seti": slave.setInteger, "sets": slave.setString}[kind]
                setter([self.vr[k][name]], [typed])
            slave.exitInitializationMode()
            slaves.append(slave)
        try:
            return self._steps(slaves)
        finally:
            for slave in slaves:
                slave.terminate()
                slave.freeInstance()

    def _steps(self, slaves: list) -> list[list[float]]:
        """The host's loop through the libraries fmpy loaded, called directly with arrays made once and each
        status checked: fmpy's per-call wrapper cost ten times the native FMUs' own steps (measured)."""
        def refs(names: tuple[str, ...] | list[str], k: int) -> ctypes.Array:
            return (ctypes.c_uint * len(names))(*(self.vr[k][name] for name in names))

        value = (ctypes.c_double * 1)()
        feeds = [[(slaves[source].dll.fmi2GetReal, slaves[source].component, refs([output], source),
                   slaves[k].dll.fmi2SetReal, refs([input_], k))
                  for source, output, target, input_ in self.wires if target == k] for k in range(len(slaves))]
        reads = [(slave.dll.fmi2GetReal, slave.component, refs(gets, k), (ctypes.c_double * len(gets))())
                 for k, (slave, (_model, _every, _sets, gets)) in enumerate(zip(slaves, self.system))]
        rows = []
        for n in range(self.steps):
            for k, (_model, every, _sets, _gets) in enumerate(self.system):
                if n % every:
                    continue
                component = slaves[k].component
                for get, source, output, set_, input_ in feeds[k]:
                    assert get(source, output, 1, value) == 0 and set_(component, input_, 1, value) == 0
                assert slaves[k].dll.fmi2DoStep(component, n * self.base_step, every * self.base_step, 1) == 0
            row = [(n + 1) * self.base_step]
            for get, component, vrs, values in reads:
                assert get(component, vrs, len(vrs), values) == 0
                row += values
            rows.append(row)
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


# What the cascade test reads after each base step: the truck's pose and speed, the tracker's commands.
CASCADE_GETS = {"plant": ("x", "y", "v"), "tracker": ("steer_ref", "speed_ref", "lateral_error", "progress")}


def default_cascade() -> tuple[tuple, tuple, float]:
    """`forklift-cosim run`'s default system, every component native (the default tracker, PathLQR, too), as
    the host runs it: each at its own rate, Gauss-Seidel in the system's order, its parameters and constant
    inputs set at initialization."""
    from forklift_cosim.orchestration.forklift.app import prepare_system
    from forklift_cosim.orchestration.engine.system import NS_PER_S

    cascade = prepare_system("forklift")
    assert {c.fmu for c in cascade.components} <= set(NATIVE_BY_NAME), "the default cascade is not all native"
    base_ns = math.gcd(*(c.period_ns for c in cascade.components))
    index = {c.name: k for k, c in enumerate(cascade.components)}
    system = []
    for c in cascade.components:
        constants = {name: value for name, value in c.inputs.items() if not isinstance(value, bool)}
        assert all(value is False for value in c.inputs.values() if isinstance(value, bool)), c.inputs  # the starts
        system.append((c.fmu, c.period_ns // base_ns, {**c.parameters, **constants}, CASCADE_GETS.get(c.name, ())))
    wires = tuple((index[w.source], w.source_var, index[w.target], w.target_var) for w in cascade.connections)
    return system, wires, base_ns / NS_PER_S


def test_a_bare_c_host_runs_the_default_cascade_all_native_with_no_python(host, fmu_dir, tmp_path):
    """Issue 24: a system made only of native FMUs (the default cascade) runs in a bare C host with an empty
    environment, from copies far from the build, and never maps libpython; fmpy gives the same doubles."""
    system, wires, base_step = default_cascade()
    unzipped = far_copies(fmu_dir, tmp_path / "far")
    long_run = Wired(unzipped, system, wires, base_step, 40000)  # 4 s at 10 kHz
    done = subprocess.run([str(host), "--no-python", *long_run.host_arguments()], env={}, cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "libpython mappings: 0" in done.stderr
    lines = done.stdout.splitlines()
    assert len(lines) == 40000
    # the rows read: the last, and the first 5000 against fmpy (parsing all 40000 cost more than the host's run)
    rows = [[float(x) for x in line.split()] for line in lines[:5000] + lines[-1:]]
    names = [name for _model, _every, _sets, gets in system for name in gets]
    last = dict(zip(names, rows[-1][1:]))
    assert last["v"] > 0.5 and last["speed_ref"] > 0.5 and last["progress"] > 0.05, last  # it drives the path
    assert abs(last["lateral_error"]) < 0.05 and last["x"] > 1.0, last
    short = Wired(unzipped, system, wires, base_step, 5000)
    assert rows[:5000] == short.through_fmpy()  # %.17g: the same doubles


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
