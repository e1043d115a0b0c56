"""The native (C99) FMUs against their Python twins, their saved states, and their binaries.

The Python laws are the reference (docs/native_fmus.md). Each native FMU is driven with the same
parameters and inputs as its Python twin and must agree to 1e-9 relative on every output at every
step; a state saved mid-run and restored replays the rest of the run bit for bit; the cross-built
binaries export the FMI 2.0 functions and load only the platform's C runtime."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from forklift_cosim.fmus.native_build import (
    FMI2_COSIMULATION_FUNCTIONS, NATIVE_BY_NAME, NATIVE_SPECS, zig_available)
from native.binaries import elf_linkage, macho_linkage, macho_slices, pe_linkage
from native.twins import DrivenFmu, initialization_messages, relative_mismatch

TOLERANCE = 1e-9
NATIVE = sorted(NATIVE_BY_NAME)


@pytest.fixture(scope="session")
def python_twins(python_fmu_dir) -> Path:
    return python_fmu_dir


def _signal(t: np.ndarray, amplitude: float, period: float, phase: float, offset: float = 0.0) -> np.ndarray:
    """A smooth wave with steps on it: reaches the limits, changes sign, jumps (the D terms' kicks)."""
    steps = np.sign(np.sin(2 * np.pi * t / (3.1 * period) + phase))
    return offset + amplitude * (0.6 * np.sin(2 * np.pi * t / period + phase) + 0.4 * steps)


# model -> (parameter sets, step size, duration, input name -> (amplitude, period, phase, offset)). The durations:
# each native law takes every line and branch (gcov, over all its parameter sets) that twice the duration takes;
# the PID's 4 s and the current loop's 0.3 s took twice the CPU for nothing more. ForkLoop's last branch comes
# after 6 s of its 8 (its waves are slow).
CASES = {
    "PID": ([{}, {"ki": 2.0, "kd": 0.3, "u_min": -1.5, "u_max": 2.0},
             {"ki": 4.0, "kd": 0.1, "u_min": -1.0, "u_max": 1.0, "antiwindup": 2, "derivative_on": 2},
             {"ki": 3.0, "u_min": -0.5, "u_max": 0.5, "antiwindup": 3},
             {"ki": 3.0, "kd": 0.05, "u_min": -0.8, "u_max": 0.9, "antiwindup": 4, "tracking_time": 0.2}],
            1e-3, 2.0, {"ref": (1.0, 0.9, 0.0), "meas": (0.8, 1.3, 1.0), "ff": (0.2, 0.7, 2.0)}),
    "CurrentLoop": ([{}, {"pwm_delay": False}, {"bandwidth": 500.0, "backemf_feedforward": False}],
                    1e-4, 0.15, {"i_ref": (150.0, 0.05, 0.0), "i_meas": (120.0, 0.07, 1.0),
                                "omega": (200.0, 0.2, 0.5), "v_bus": (4.0, 0.1, 0.0, 46.0)}),
    "ForkLoop": ([{}, {"antiwindup": 3, "gravity_ff": False, "rate_ff": False, "dead_zone_compensation": False},
                  {"kd_up": 0.2, "kd_down": 0.1, "antiwindup": 4}],
                 1e-3, 8.0, {"height_ref": (1.2, 3.0, 0.0, 1.5), "height": (1.0, 3.4, 0.4, 1.4),
                             "payload_mass": (600.0, 5.0, 0.3, 700.0)}),
}


# ForkliftPlant (a Boolean input, a cascade's voltages) is driven by test_plant_fmu.py's recorded runs.
WAVE_DRIVEN = sorted(CASES)
# The trackers (a pose along a path) are driven by test_native_trackers.py.
assert set(WAVE_DRIVEN) | {"ForkliftPlant", "PathLQR", "PathPID"} == set(NATIVE)


def _inputs(model: str, driven: DrivenFmu) -> tuple[np.ndarray, np.ndarray]:
    _, step, duration, waves = CASES[model]
    times = np.arange(int(round(duration / step)) + 1) * step
    columns = [_signal(times[:-1], *waves[name]) for name in driven.inputs]
    return times, np.column_stack(columns)


@pytest.mark.parametrize("model", WAVE_DRIVEN)
def test_each_native_fmu_matches_its_python_twin_on_every_output(model, fmu_dir, python_twins):
    native_fmu, python_fmu = fmu_dir / f"{model}.fmu", python_twins / f"{model}.fmu"
    assert read_model_description(str(native_fmu)).generationTool.endswith("(native C99)")
    for k, parameters in enumerate(CASES[model][0]):
        runs = []
        for fmu in (native_fmu, python_fmu):
            driven = DrivenFmu(fmu, parameters, name=f"{model}{k}")
            try:
                times, inputs = _inputs(model, driven)
                runs.append(driven.run(times, inputs))
            finally:
                driven.close()
        native, python = runs
        assert native.shape == python.shape and len(native) > 100
        assert np.all(np.isfinite(native))
        assert np.ptp(native, axis=0).max() > 0, "the run never moved an output: no test"
        assert relative_mismatch(native, python) <= TOLERANCE, (model, parameters)


def test_the_model_descriptions_are_the_python_twins_plus_the_native_binary(fmu_dir, python_twins):
    for model in NATIVE:
        native = read_model_description(str(fmu_dir / f"{model}.fmu"))
        python = read_model_description(str(python_twins / f"{model}.fmu"))
        keys = ("name", "valueReference", "type", "causality", "variability", "start", "unit", "min", "max",
                "description", "initial")

        def rows(description):
            return [tuple(str(getattr(v, key, None)) for key in keys) for v in description.modelVariables]

        assert rows(native) == rows(python), model
        assert not native.coSimulation.needsExecutionTool
        assert native.coSimulation.canGetAndSetFMUstate and native.coSimulation.canSerializeFMUstate
        with zipfile.ZipFile(fmu_dir / f"{model}.fmu") as archive:
            names = set(archive.namelist())
            sources = native.buildConfigurations[0].sourceFileSets[0].sourceFiles
            listed = {f"sources/{name}" for name in sources}
            assert listed and listed <= names and "sources/model_variables.h" in names
            assert not any(name.startswith("resources/") for name in names)  # no Python, no runtime file


@pytest.mark.parametrize("model", WAVE_DRIVEN)
def test_a_state_restored_mid_run_replays_the_rest_bit_for_bit(model, fmu_dir):
    parameters = CASES[model][0][-1]
    driven = DrivenFmu(fmu_dir / f"{model}.fmu", parameters, name=model)
    try:
        first, again, from_bytes = driven.replays_from_mid_run(*_inputs(model, driven))
    finally:
        driven.close()
    assert np.ptp(first, axis=0).max() > 0
    assert first.tobytes() == again.tobytes() == from_bytes.tobytes()


def test_a_serialized_state_goes_into_a_fresh_instance(fmu_dir):
    model = "PID"
    parameters = CASES[model][0][1]
    one = DrivenFmu(fmu_dir / f"{model}.fmu", parameters, name="one")
    two = DrivenFmu(fmu_dir / f"{model}.fmu", parameters, name="two")
    try:
        times, inputs = _inputs(model, one)
        one.run(times[:1001], inputs[:1000])
        two.fmu.setFMUstate(two.fmu.deSerializeFMUstate(one.fmu.serializeFMUstate(one.fmu.getFMUstate())))
        assert one.run(times[1000:], inputs[1000:]).tobytes() == two.run(times[1000:], inputs[1000:]).tobytes()
        with pytest.raises(Exception):  # another model's bytes are refused, and the host survives
            two.fmu.deSerializeFMUstate(b"forklift-cosim native FMU state\0" + b"\0" * 64)
    finally:
        one.close()
        two.close()


# --- the binaries -------------------------------------------------------------------------------

C_RUNTIMES = {
    "linux64": lambda name: name in ("libc.so.6", "libm.so.6"),
    "win64": lambda name: name.lower() == "kernel32.dll" or name.lower().startswith("api-ms-win-crt-"),
    "darwin64": lambda name: name == "/usr/lib/libSystem.B.dylib",
}


def _binaries(fmu: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(fmu) as archive:
        return {name.split("/")[1]: archive.read(name) for name in archive.namelist()
                if name.startswith("binaries/")}


@pytest.mark.parametrize("model", NATIVE)
def test_every_binary_exports_the_fmi2_functions_and_loads_only_the_c_runtime(model, fmu_dir):
    binaries = _binaries(fmu_dir / f"{model}.fmu")
    expected = {"linux64", "win64", "darwin64"} if zig_available() else {"linux64"}
    assert set(binaries) == expected
    linkages = {"linux64": [elf_linkage(binaries["linux64"])]}
    if zig_available():
        linkages["win64"] = [pe_linkage(binaries["win64"])]
        slices = macho_slices(binaries["darwin64"])
        assert set(slices) == {"x86_64", "arm64"}  # one universal dylib for both Macs
        linkages["darwin64"] = [macho_linkage(data) for data in slices.values()]
    for platform, found in linkages.items():
        for linkage in found:
            assert set(FMI2_COSIMULATION_FUNCTIONS) <= linkage.exports, platform
            assert not [s for s in linkage.exports if s.startswith(("pid_", "law_", "model_"))], platform
            assert linkage.imports and all(C_RUNTIMES[platform](name) for name in linkage.imports), \
                (platform, linkage.imports)
            assert not any("python" in name.lower() for name in linkage.imports)


# The default suite compiles ForkliftPlant and PathPID: 7 of the 12 distinct C files (the framework, law support,
# the PID and path laws, the plant), 1.0 s of CPU; the other four models are slow (0.3-0.6 s each; their own
# files, current_loop.c, fork_loop.c, pid.c, path_lqr.c and gain_schedule.c, are compiled only there).
COMPILED_BY_DEFAULT = ("ForkliftPlant", "PathPID")


@pytest.mark.parametrize("model", [m if m in COMPILED_BY_DEFAULT else pytest.param(m, marks=pytest.mark.slow)
                                   for m in NATIVE])
def test_the_shipped_sources_alone_compile_into_the_fmu(model, fmu_dir, tmp_path):
    """What a tool does on a platform we ship no binary for: cc on sources/*.c, nothing else."""
    import shutil
    import subprocess

    compiler = shutil.which("cc")
    if compiler is None:
        pytest.skip("no C compiler (cc)")
    with zipfile.ZipFile(fmu_dir / f"{model}.fmu") as archive:
        sources = [n for n in archive.namelist() if n.startswith("sources/")]
        archive.extractall(tmp_path / model, sources)
    c_files = sorted(str(p) for p in (tmp_path / model / "sources").glob("*.c"))
    library = tmp_path / f"{model}.so"
    subprocess.run([compiler, "-std=c99", "-shared", "-fPIC", "-o", str(library), *c_files, "-lm"], check=True)
    assert set(FMI2_COSIMULATION_FUNCTIONS) <= elf_linkage(library.read_bytes()).exports


def test_the_specs_name_existing_sources():
    for spec in NATIVE_SPECS:
        for name in spec.files():
            assert (Path(__file__).resolve().parents[2] / "fmus" / "native" /
                    (f"fmi2/{name}" if name.startswith("fmi2") else name)).is_file(), name


def test_a_sequence_constant_becomes_an_array_initializer_and_its_length():
    from dataclasses import replace

    from forklift_cosim.fmus.native_build import _table_and_step, generate_header

    spec = replace(NATIVE_BY_NAME["PID"], constants=lambda: {"GRID": (0.5, 1.25), "ONE": 2.0})
    table, step = _table_and_step(spec)
    header = generate_header(spec, table, "{guid}", step)
    assert "#define GRID {0.5, 1.25}\n#define GRID_LEN 2\n#define ONE 2.0\n" in header


# A bad parameter of each model: both twins refuse it at initialization with the same one line.
BAD_PARAMETERS = {"PID": {"kp": -1.0}, "CurrentLoop": {"inductance": -0.001}, "ForkLoop": {"ki_down": float("nan")},
                  "ForkliftPlant": {"drive_inductance": float("nan")}, "PathLQR": {"stop_time": -1.0},
                  "PathPID": {"lateral_kp": -1.0}}


@pytest.mark.parametrize("model", NATIVE)
def test_a_bad_parameter_is_refused_with_the_python_twins_words(model, fmu_dir, python_twins):
    native = initialization_messages(fmu_dir / f"{model}.fmu", BAD_PARAMETERS[model])
    python = initialization_messages(python_twins / f"{model}.fmu", BAD_PARAMETERS[model])
    # fmi2Error: this instance cannot go on (the Python twin's pythonfmu says fmi2Fatal, for all instances)
    assert native[0] == 3 and python[0] in (3, 4)
    # our FMUs' own line; pythonfmu's fatal report repeats the reason on Python 3.13 (the loader keeps the
    # exception for it), so it is left out of the comparison
    ours = [m for m in python[1] if "invalid" in m and not m.startswith("Fatal py exception")]
    assert [m for m in native[1] if "invalid" in m] == ours != []


def test_law_square_is_pythons_float_power_not_a_product(tmp_path):
    """gcc folds pow(x, 2.0) into x * x, which differs from libm's pow (CPython's x ** 2) in the last bit for
    about 1 in 1200 arguments: a cascade at rated load parted from its twin by 1 ulp at 1.34 s (measured)."""
    import random
    import shutil
    import subprocess

    compiler = shutil.which("cc")
    if compiler is None:
        pytest.skip("no C compiler (cc)")
    rng = random.Random(7)
    values = [x for x in (rng.uniform(-3.0, 3.0) for _ in range(200000)) if x**2 != x * x][:50]
    assert len(values) == 50  # the case exists
    native = Path(__file__).resolve().parents[2] / "fmus" / "native"
    main = tmp_path / "square.c"
    main.write_text('#include <stdio.h>\n#include <stdlib.h>\n#include "law_support.h"\n'
                    'int main(int argc, char **argv) {\n    for (int k = 1; k < argc; k++)\n'
                    '        printf("%.17g\\n", law_square(strtod(argv[k], NULL)));\n    return 0;\n}\n')
    binary = tmp_path / "square"
    subprocess.run([compiler, "-std=c99", "-O2", "-ffp-contract=off", f"-I{native}", "-o", str(binary), str(main),
                    str(native / "law_support.c"), "-lm"], check=True)
    done = subprocess.run([str(binary), *(repr(x) for x in values)], capture_output=True, text=True, check=True)
    assert [float(line) for line in done.stdout.split()] == [x**2 for x in values]
