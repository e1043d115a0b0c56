"""The FMU loader never takes its C host down: every way of not finding a usable Python ends in one
FMI log message, fmi2Instantiate returns NULL, and the host goes on (it prints "fmi2Instantiate
failed" and exits 1 itself).

The host is tests/interop/c/fmu_host.c, compiled here. "Moved" FMUs have a runtime record whose
libpython, home and site directories do not exist, as on a user's machine. The other Pythons (3.10,
3.12, the system's) are this machine's own, found under pyenv or on the PATH; a test that needs one
this machine lacks is skipped.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest
from interop_support import BARE_ENVIRONMENT, Case, libpython, python_of

RECORD = "forklift_cosim_runtime.txt"
BUILT = f"{sys.version_info.major}.{sys.version_info.minor}"
ELSEWHERE = "/nonexistent/build-machine"


def needs_python(minor: int) -> dict[str, str]:
    found = python_of(minor)
    if found is None:
        pytest.skip(f"no Python 3.{minor} with a shared libpython on this machine")
    return found


def system_libpython() -> str:
    """The dynamic linker's libpython of the build's version (Debian: /usr/lib/<triplet>/...), if any."""
    # ldconfig sits in /sbin, which a user's (or CI's) PATH may lack
    ldconfig = shutil.which("ldconfig") or shutil.which("ldconfig", path="/sbin:/usr/sbin")
    if ldconfig is None:
        pytest.skip("no ldconfig to ask the dynamic linker")
    listed = subprocess.run([ldconfig, "-p"], capture_output=True, text=True).stdout
    for line in listed.splitlines():
        if f"libpython{BUILT}.so.1.0 " in line and "=>" in line:
            return line.split("=>")[1].strip()
    pytest.skip(f"the dynamic linker knows no libpython{BUILT}.so.1.0")


def unpack(fmus: dict[str, Path], tmp_path: Path, model: str = "PID") -> Case:
    return Case(fmus[model], tmp_path / model)


def rewrite_record(case: Case, **changes: str) -> None:
    record = case.directory / "resources" / RECORD
    lines = [line for line in record.read_text().splitlines() if line.partition("=")[0] not in changes]
    record.write_text("\n".join(lines + [f"{key}={value}" for key, value in changes.items()]) + "\n")


def moved(case: Case) -> Case:
    """As on another machine: nothing the build recorded exists here."""
    rewrite_record(case, libpython=f"{ELSEWHERE}/lib/libpython{BUILT}.so.1.0", home=ELSEWHERE,
                   path=f"{ELSEWHERE}/lib/python{BUILT}/site-packages")
    return case


def refused(done: subprocess.CompletedProcess) -> str:
    """The one message of a refused fmi2Instantiate, after checking that the host lived on."""
    assert done.returncode == 1, (done.returncode, done.stderr)  # not killed, not exit(1) inside Python
    assert done.stderr.rstrip().endswith("fmu_host: fmi2Instantiate failed"), done.stderr
    assert "Fatal Python error" not in done.stderr and "Traceback" not in done.stderr
    messages = [line for line in done.stderr.splitlines() if line.startswith("[c_host ")]
    assert len(messages) == 1, done.stderr
    return messages[0]


def run(case: Case, host: Path, steps: int = 3, **environment: str) -> subprocess.CompletedProcess:
    return case.in_c_host(host, {**BARE_ENVIRONMENT, **environment}, steps=steps)


# --- libpython -----------------------------------------------------------------------------------

def test_a_libpython_named_by_the_variable_that_does_not_load(host, python_fmus, tmp_path):
    message = refused(run(unpack(python_fmus, tmp_path), host, FORKLIFT_COSIM_LIBPYTHON="/nonexistent/libpython3.so"))
    assert "PID FMU: cannot load the libpython /nonexistent/libpython3.so named by FORKLIFT_COSIM_LIBPYTHON" in message
    assert f"set it to a shared libpython{BUILT}" in message


def test_a_library_that_is_not_a_libpython(host, python_fmus, tmp_path):
    other = "/lib/x86_64-linux-gnu/libz.so.1"
    if not Path(other).exists():
        pytest.skip(f"{other} is not on this machine")
    message = refused(run(unpack(python_fmus, tmp_path), host, FORKLIFT_COSIM_LIBPYTHON=other))
    assert f"{other}, named by FORKLIFT_COSIM_LIBPYTHON, is not a libpython" in message


def test_no_libpython_of_the_builds_version_anywhere(host, python_fmus, tmp_path):
    # Built with a Python this machine does not have: the recorded file is gone and the dynamic
    # linker knows no libpython3.99.so.1.0.
    case = moved(unpack(python_fmus, tmp_path))
    rewrite_record(case, python="3.99")
    message = refused(run(case, host))
    assert "no libpython 3.99 found: looked at" in message
    assert f"{ELSEWHERE}/lib/libpython{BUILT}.so.1.0 (recorded at build; it does not exist)" in message
    assert "libpython3.99.so.1.0 through the dynamic linker" in message
    assert "set FORKLIFT_COSIM_LIBPYTHON" in message


def test_a_libpython_of_another_minor_version_is_refused_naming_both(host, python_fmus, tmp_path):
    other = needs_python(12 if BUILT != "3.12" else 13)
    version = other["libpython"].rsplit("libpython", 1)[1].removesuffix(".so.1.0")
    message = refused(run(unpack(python_fmus, tmp_path), host, FORKLIFT_COSIM_LIBPYTHON=other["libpython"]))
    assert f"is Python {version}, but this FMU was built with Python {BUILT}" in message
    assert "or FORKLIFT_COSIM_PYTHONPATH to site directories of this Python" in message


def test_a_python_older_than_the_code_needs_is_refused(host, python_fmus, tmp_path):
    old = needs_python(10)
    message = refused(run(unpack(python_fmus, tmp_path), host, FORKLIFT_COSIM_LIBPYTHON=old["libpython"],
                          FORKLIFT_COSIM_PYTHONPATH=""))
    assert f"is Python 3.10, but this FMU was built with Python {BUILT} and its code needs 3.11 or newer" in message


# --- home ----------------------------------------------------------------------------------------

def test_a_home_that_does_not_exist(host, python_fmus, tmp_path):
    message = refused(run(unpack(python_fmus, tmp_path), host, FORKLIFT_COSIM_PYTHONHOME="/nonexistent/home"))
    assert "/nonexistent/home named by FORKLIFT_COSIM_PYTHONHOME does not hold the standard library" in message
    assert f"no /nonexistent/home/lib/python{BUILT}/encodings (it does not exist)" in message


def test_a_home_without_the_standard_library(host, python_fmus, tmp_path):
    empty = tmp_path / "empty_home"
    empty.mkdir()
    message = refused(run(unpack(python_fmus, tmp_path), host, FORKLIFT_COSIM_PYTHONHOME=str(empty)))
    assert f"no {empty}/lib/python{BUILT}/encodings;" in message
    assert "set FORKLIFT_COSIM_PYTHONHOME to that Python's prefix (its sys.base_prefix)" in message


def test_a_home_of_another_version_says_what_it_holds(host, python_fmus, tmp_path):
    other = needs_python(12 if BUILT != "3.12" else 13)
    minor = other["libpython"].rsplit("libpython", 1)[1].removesuffix(".so.1.0")
    message = refused(run(unpack(python_fmus, tmp_path), host, FORKLIFT_COSIM_PYTHONHOME=other["home"]))
    assert f"(it holds lib/python{minor})" in message


# --- site directories, and the case: only the libpython named, on another machine ----------

def test_the_system_libpython_alone_finds_its_home_and_names_the_missing_site_directory(host, python_fmus, tmp_path):
    # Before the checks, Py_Initialize exited the host here ("No module named 'encodings'").
    message = refused(run(moved(unpack(python_fmus, tmp_path)), host, FORKLIFT_COSIM_LIBPYTHON=system_libpython()))
    assert f"the site directory {ELSEWHERE}/lib/python{BUILT}/site-packages (recorded at build) does not exist" in message
    assert "set FORKLIFT_COSIM_PYTHONPATH" in message and "or to an empty value" in message


def test_the_dynamic_linker_and_the_libpythons_own_prefix_when_nothing_recorded_exists(host, python_fmus, tmp_path):
    # The discovery order's last steps: libpython3.X.so.1.0 through the dynamic linker, its prefix as
    # the home; with FORKLIFT_COSIM_PYTHONPATH empty only the home's own site-packages. The PID
    # imports nothing beyond the standard library (its resources/requirements.txt lists nothing).
    system_libpython()
    case = moved(unpack(python_fmus, tmp_path))
    expected = run(unpack(python_fmus, tmp_path / "as_built"), host)
    assert expected.returncode == 0, expected.stderr
    done = run(case, host, FORKLIFT_COSIM_PYTHONPATH="")
    assert done.returncode == 0, done.stderr
    assert done.stdout == expected.stdout and done.stdout.count("\n") == 3


def test_a_site_directory_named_by_the_variable_that_does_not_exist(host, python_fmus, tmp_path):
    site = sysconfig.get_paths()["purelib"]
    message = refused(run(unpack(python_fmus, tmp_path), host, FORKLIFT_COSIM_PYTHONPATH=f"{site}:/nonexistent/site"))
    assert "the site directory /nonexistent/site (FORKLIFT_COSIM_PYTHONPATH) does not exist" in message


def test_every_variable_set_runs_a_moved_fmu(host, python_fmus, tmp_path):
    # CurrentLoop's Python FMU imports numpy, from the site directories given (PathLQR's scipy cost twice the CPU)
    case = moved(unpack(python_fmus, tmp_path, "CurrentLoop"))
    site = os.pathsep.join(dict.fromkeys([sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]]))
    done = run(case, host, FORKLIFT_COSIM_LIBPYTHON=str(libpython()), FORKLIFT_COSIM_PYTHONHOME=sys.base_prefix,
               FORKLIFT_COSIM_PYTHONPATH=site)
    assert done.returncode == 0, done.stderr
    assert done.stdout.count("\n") == 3


# --- another Python version, and a missing module ------------------------------------------------

def test_an_fmu_runs_on_another_minor_version_given_its_site_directories(host, python_fmus, tmp_path):
    # The decision (docs/python-fmus.md): another minor version runs when the host names site
    # directories for it; the numbers are the build's. Here the PID, which needs no package.
    other = needs_python(12 if BUILT != "3.12" else 13)
    expected = run(unpack(python_fmus, tmp_path / "as_built"), host, steps=5)
    done = run(moved(unpack(python_fmus, tmp_path)), host, steps=5, FORKLIFT_COSIM_LIBPYTHON=other["libpython"],
               FORKLIFT_COSIM_PYTHONPATH="")
    assert expected.returncode == 0 and done.returncode == 0, done.stderr
    assert done.stdout == expected.stdout


def test_a_missing_module_is_one_line_with_the_pip_command(host, python_fmus, tmp_path):
    other = needs_python(12 if BUILT != "3.12" else 13)
    case = moved(unpack(python_fmus, tmp_path, "PathMPC"))
    message = refused(run(case, host, FORKLIFT_COSIM_LIBPYTHON=other["libpython"], FORKLIFT_COSIM_PYTHONPATH=""))
    version = other["libpython"].rsplit("libpython", 1)[1].removesuffix(".so.1.0")
    assert f"PathMPC FMU: the Python module 'numpy' is missing in {other['python']} (Python {version}." in message
    assert f"install it with: {other['python']} -m pip install 'numpy>=" in message
    assert "findClass" not in message


# --- the FMU's own files ---------------------------------------------------------------------------

def test_a_missing_runtime_record(host, python_fmus, tmp_path):
    case = unpack(python_fmus, tmp_path)
    (case.directory / "resources" / RECORD).unlink()
    message = refused(run(case, host))
    assert f"cannot read {case.directory}/resources/{RECORD}: the FMU was not built by forklift-cosim" in message


def test_a_missing_pythonfmu_runtime(host, python_fmus, tmp_path):
    case = unpack(python_fmus, tmp_path)
    (case.directory / "binaries" / "linux64" / "pythonfmu-export.so").unlink()
    message = refused(run(case, host))
    assert "cannot load the FMU runtime" in message and "binaries/linux64/ is incomplete" in message


# --- a Python host (fmpy) without a module an FMU needs ---------------------------------------------

FMPY_WITHOUT = """
import site, sys
sys.path[:] = [p for p in sys.path if "site-packages" not in p]
site.addsitedir(sys.argv[1])
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
description = read_model_description(sys.argv[2])
slave = FMU2Slave(guid=description.guid, unzipDirectory=sys.argv[2], modelIdentifier="PathMPC", instanceName="mpc")
try:
    slave.instantiate()
except Exception as error:
    print("host:", error)
"""


def test_a_python_host_without_osqp_gets_one_line_naming_the_fmus_requirement(python_fmus, tmp_path):
    # The site-packages of this venv less osqp, which only PathMPC imports.
    farm = tmp_path / "site"
    farm.mkdir()
    for entry in Path(sysconfig.get_paths()["purelib"]).iterdir():
        if not entry.name.startswith("osqp"):
            (farm / entry.name).symlink_to(entry)
    case = unpack(python_fmus, tmp_path, "PathMPC")
    done = subprocess.run([sys.executable, "-c", FMPY_WITHOUT, str(farm), str(case.directory)], capture_output=True,
                          text=True, timeout=120, env={**os.environ, **BARE_ENVIRONMENT})
    assert done.returncode == 0, done.stderr
    lines = (done.stdout + done.stderr).strip().splitlines()
    version = ".".join(map(str, sys.version_info[:3]))
    assert lines == [
        f"[ERROR] fmi2Instantiate: PathMPC FMU: the Python module 'osqp' is missing in {sys.executable} (Python "
        f"{version}); install it with: {sys.executable} -m pip install 'osqp>=1.0'",
        "host: Failed to instantiate model",
    ], lines
