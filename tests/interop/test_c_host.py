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
from pathlib import Path

import pytest
from interop_support import BARE_ENVIRONMENT, STEPS, Case, libpython

from forklift_cosim.fmus.builder import available_specs

MODELS = [spec.model_name for spec in available_specs()]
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


def _through_a_c_host_like_through_fmpy(host: Path, fmu_dir: Path, tmp_path: Path, model: str, options=()) -> None:
    case = Case(fmu_dir / f"{model}.fmu", tmp_path / model, STIMULI)
    done = case.in_c_host(host, BARE_ENVIRONMENT, options)
    assert done.returncode == 0, done.stderr
    in_c = [[float(text) for text in line.split()] for line in done.stdout.splitlines()]
    through_fmpy = case.through_fmpy()
    assert len(in_c) == STEPS and in_c == through_fmpy  # %.17g: the same doubles
    assert in_c[-1][1:] != case.initial_outputs  # the law computed something in the steps


# The Python FMUs (PathMPC, PathMPPI) are slow here: a host process each that starts Python and imports scipy (and
# osqp), 1.5-2 s of CPU. By default PathMPPI runs against fmpy in this host loaded globally and unloaded (below),
# and a Python FMU's plain load (RTLD_LOCAL, no dlclose) runs in test_loader_failures (CurrentLoop, importing
# numpy: test_every_variable_set_runs_a_moved_fmu). PathMPC's osqp in a C host is only in the slow run.
PYTHON_FMUS = ("PathMPC", "PathMPPI")


@pytest.mark.parametrize("model", [pytest.param(m, marks=pytest.mark.slow) if m in PYTHON_FMUS else m for m in MODELS])
def test_fmu_runs_in_a_plain_c_host_like_through_fmpy(host, fmu_dir, tmp_path, model):
    _through_a_c_host_like_through_fmpy(host, fmu_dir, tmp_path, model)


# The default suite runs both options at once; each alone is slow (another PathMPPI process, ~1.5 s of CPU).
@pytest.mark.parametrize("options", [pytest.param(("--global",), marks=pytest.mark.slow),
                                     pytest.param(("--dlclose",), marks=pytest.mark.slow), ("--global", "--dlclose")])
def test_loaded_globally_or_unloaded_before_exit(host, fmu_dir, tmp_path, options):
    # PathMPPI imports scipy; before the loader, its interpreter's finalization at exit crashed.
    _through_a_c_host_like_through_fmpy(host, fmu_dir, tmp_path, "PathMPPI", options)


def test_a_wrong_guid_is_refused_with_a_reason(host, python_fmu_dir, tmp_path):
    case = Case(python_fmu_dir / "PID.fmu", tmp_path / "PID")
    done = case.in_c_host(host, BARE_ENVIRONMENT, guid="{00000000-0000-4000-8000-000000000000}")
    assert done.returncode == 1
    assert "fmi2Instantiate: GUID {00000000-0000-4000-8000-000000000000} does not match" in done.stderr
    assert case.description.guid in done.stderr


def test_a_python_host_runs_the_fmu_in_its_own_interpreter(python_fmus, tmp_path):
    # The loader finds the host's interpreter running and maps no libpython of its own: pointed at
    # a copy under another name, it would map a second one.
    if libpython() is None:
        pytest.skip("this Python has no shared libpython")
    other = tmp_path / "libpython-other.so"
    shutil.copy(libpython(), other)
    # Counted before and after: an interpreter linked statically (Debian's /usr/bin/python3) maps none.
    script = (
        "import sys\n"
        "from fmpy import simulate_fmu\n"
        "def maps(): return {line.split()[-1] for line in open('/proc/self/maps') if 'libpython' in line}\n"
        "before = maps()\n"
        "simulate_fmu(sys.argv[1], stop_time=0.06, output_interval=0.02)\n"
        "print(len(maps() - before))\n"
    )
    # PID: the cheapest Python FMU to import (PathLQR's scipy cost the host 2 s of CPU, PID's 0.5 s; measured)
    done = subprocess.run([sys.executable, "-c", script, str(python_fmus["PID"])], capture_output=True,
                          text=True, timeout=120, env={**os.environ, "FORKLIFT_COSIM_LIBPYTHON": str(other)})
    assert done.returncode == 0, done.stderr[-2000:]
    assert int(done.stdout.split()[-1]) == 0  # no libpython of its own
