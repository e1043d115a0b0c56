"""Each FMU's resources/requirements.txt is what its code imports (fmus/requirements.py), and the FMUs
carry no binary that was never run (pythonfmu's win64 DLL)."""

from __future__ import annotations

import importlib.metadata
import json
import re
import subprocess
import sys
import zipfile
from functools import cache

import pytest

from forklift_cosim.fmus.builder import available_specs
from forklift_cosim.fmus.requirements import module_providers, requirements_text, third_party_imports

SPECS = {spec.model_name: spec for spec in available_specs()}
# One import scan per module for this module's tests (PathMPC's is compared in two)
requirements_of = cache(requirements_text)
LOADED = """
import importlib, json, sys
at_start = {name.partition(".")[0] for name in sys.modules}  # the interpreter's and site's (.pth files)
importlib.import_module(sys.argv[1])
print(json.dumps(sorted({name.partition(".")[0] for name in sys.modules} - at_start)))
"""


def distributions(modules) -> set[str]:
    providers = module_providers()
    return {providers[name][0].lower() for name in modules if name in providers}


def with_dependencies(names: set[str]) -> set[str]:
    """The distributions and everything they require (their non-extra Requires-Dist), transitively."""
    found, pending = set(), list(names)
    while pending:
        name = pending.pop()
        if name in found:
            continue
        found.add(name)
        for requirement in importlib.metadata.requires(name) or []:
            if "extra ==" not in requirement:
                pending.append(re.match(r"[A-Za-z0-9._-]+", requirement).group(0).lower())
    return found


def listed(text: str) -> set[str]:
    return {re.match(r"[A-Za-z0-9._-]+", line).group(0).lower() for line in text.splitlines()
            if line.strip() and not line.startswith("#")}


@pytest.mark.parametrize("model", sorted(SPECS))
@pytest.mark.slow  # a fresh interpreter per FMU, importing scipy: ~10 s each on the shared machine
def test_the_requirements_are_what_importing_the_fmus_code_loads(model):
    module = f"forklift_cosim.fmus.{SPECS[model].module}"
    done = subprocess.run([sys.executable, "-c", LOADED, module], capture_output=True, text=True, timeout=120,
                          check=True)
    loaded = distributions(set(json.loads(done.stdout)) - {"forklift_cosim", "pythonfmu"})
    required = listed(requirements_of(module))
    assert required <= loaded  # nothing listed that the code does not import
    assert loaded <= with_dependencies(required)  # everything it imports is listed or comes with what is


def test_the_requirements_differ_by_fmu():
    assert third_party_imports("forklift_cosim.fmus.path_mpc") == {"numpy", "osqp", "scipy"}
    assert third_party_imports("forklift_cosim.fmus.plant") == set()
    assert third_party_imports("forklift_cosim.fmus.pid") == set()
    line = next(line for line in requirements_of("forklift_cosim.fmus.path_mpc").splitlines() if "osqp" in line)
    assert line == f"{next(r for r in importlib.metadata.requires('forklift-cosim') if r.startswith('osqp'))}" \
                   "  # imports osqp"


@pytest.mark.parametrize("model", sorted(SPECS))
def test_each_python_fmu_carries_only_linux_binaries_and_a_requirements_file(python_fmus, model):
    with zipfile.ZipFile(python_fmus[model]) as archive:
        assert archive.read("resources/requirements.txt").decode().startswith("# What this FMU's code imports")
        binaries = sorted(name for name in archive.namelist() if name.startswith("binaries/"))
    assert binaries == [f"binaries/linux64/{model}.so", "binaries/linux64/pythonfmu-export.so"]


# Each FMU's requirements.txt is requirements_text of its module, whose import scan costs 0.05-0.25 s of CPU:
# the default suite compares the three kinds (no package, numpy, numpy with osqp and scipy), the others slow.
COMPARED_BY_DEFAULT = ("CurrentLoop", "PID", "PathMPC")


@pytest.mark.parametrize("model", [m if m in COMPARED_BY_DEFAULT else pytest.param(m, marks=pytest.mark.slow)
                                   for m in sorted(SPECS)])
def test_each_python_fmu_carries_its_requirements(python_fmus, model):
    with zipfile.ZipFile(python_fmus[model]) as archive:
        text = archive.read("resources/requirements.txt").decode()
    assert text == requirements_of(f"forklift_cosim.fmus.{SPECS[model].module}")
