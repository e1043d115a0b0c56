"""Packaging: the wheel a user installs asks for the runtime dependencies only, in ranges the lock
satisfies; it installs into a fresh venv and works from outside the source tree (build, run, the
shipped campaigns as package data)."""

from __future__ import annotations

import subprocess
import sys
import tomllib
import zipfile
from email.parser import Parser
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[2]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
BACKEND = tomllib.loads((ROOT / "pyproject.toml").read_text())["build-system"]["build-backend"]


def _locked_versions() -> dict[str, list[str]]:
    """Every package of uv.lock: name -> its locked versions (one per Python-version fork)."""
    versions: dict[str, list[str]] = {}
    for package in tomllib.loads((ROOT / "uv.lock").read_text())["package"]:
        versions.setdefault(canonicalize_name(package["name"]), []).append(package["version"])
    return versions


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The wheel, from the build backend's PEP 517 build_wheel hook, as a frontend (pip, build)
    calls it without build isolation: pip's own start was two thirds of `pip wheel`'s 2.9 s of CPU."""
    dist = tmp_path_factory.mktemp("dist")
    hook = f"import sys, importlib; importlib.import_module({BACKEND!r}).build_wheel(sys.argv[1])"
    subprocess.run([sys.executable, "-c", hook, str(dist)], check=True, capture_output=True, cwd=ROOT)
    [built] = dist.glob("forklift_cosim-*.whl")
    return built


def test_the_wheel_asks_for_the_runtime_dependencies_only_and_the_tools_in_extras(wheel):
    with zipfile.ZipFile(wheel) as archive:
        [name] = [n for n in archive.namelist() if n.endswith(".dist-info/METADATA")]
        metadata = Parser().parsestr(archive.read(name).decode())
    required = [Requirement(r) for r in metadata.get_all("Requires-Dist")]
    runtime = {str(r) for r in required if r.marker is None}
    assert runtime == {str(Requirement(r)) for r in PYPROJECT["dependencies"]}
    extras = set(metadata.get_all("Provides-Extra"))
    assert extras == set(PYPROJECT["optional-dependencies"])
    in_extras = {canonicalize_name(r.name) for r in required if r.marker is not None}
    for tool in ("mypy", "pytest", "pytest-xdist"):  # development tools never reach a user's runtime
        assert tool in in_extras and tool not in {canonicalize_name(Requirement(r).name) for r in runtime}


def test_every_locked_version_satisfies_the_declared_range():
    locked = _locked_versions()
    declared = [*PYPROJECT["dependencies"], *(r for extra in PYPROJECT["optional-dependencies"].values()
                                              for r in extra)]
    for text in declared:
        requirement = Requirement(text)
        versions = locked.get(canonicalize_name(requirement.name))
        assert versions, f"{requirement.name} is declared but not locked: run 'make lock'"
        for version in versions:
            assert requirement.specifier.contains(version, prereleases=True), (text, version)


@pytest.mark.slow
def test_the_wheel_installs_with_its_dependencies_and_builds_and_runs_outside_the_source_tree(tmp_path, wheel):
    """A user's install: a fresh venv, the wheel and what it asks for (from the package index), no repo."""
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    python = venv / "bin" / "python"
    subprocess.run([str(python), "-m", "pip", "install", "--quiet", "--disable-pip-version-check", str(wheel)],
                   check=True, timeout=900)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    where = subprocess.run([str(python), "-c", "import forklift_cosim.orchestration as o; print(o.__file__)"],
                           cwd=elsewhere, check=True, capture_output=True, text=True).stdout
    assert str(ROOT) not in where, where
    command = venv / "bin" / "forklift-cosim"
    env = {"PATH": f"{venv / 'bin'}:/usr/bin:/bin", "HOME": str(tmp_path / "home")}
    built = subprocess.run([str(command), "build", "--out", "fmus"], cwd=elsewhere, env=env,
                           capture_output=True, text=True, timeout=600)
    assert built.returncode == 0, built.stderr
    assert (elsewhere / "fmus" / "ForkliftPlant.fmu").is_file()
    run = subprocess.run([str(command), "run", "--stop-time", "1", "--quiet", "--fmu-dir", "fmus"], cwd=elsewhere,
                         env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert "status: ok" in run.stdout and (elsewhere / "runs" / "forklift" / "trace.mcap").is_file()
    listed = subprocess.run([str(command), "campaign", "--list", "smoke"], cwd=elsewhere, env=env,
                            capture_output=True, text=True, timeout=300)
    assert listed.returncode == 0, listed.stderr
    assert "runs" in listed.stderr and listed.stdout.strip()
    assert not (elsewhere / "build").exists()  # --list builds nothing, and nothing into the working folder
