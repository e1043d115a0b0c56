"""Fixtures of the interop tests: the C host and SSP archives, built at test time."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from interop_support import DATA, compile_host, libpython, zip_ssp


@pytest.fixture(scope="session")
def host(tmp_path_factory) -> Path:
    """tests/interop/c/fmu_host.c compiled once for the session (test_c_host, test_loader_failures)."""
    if shutil.which("gcc") is None:
        pytest.skip("gcc is not installed")
    if libpython() is None:
        pytest.skip("this Python has no shared libpython to preload (built without --enable-shared)")
    return compile_host(tmp_path_factory.mktemp("c_host"))


@pytest.fixture(scope="session")
def speed_loop_fmus(fmu_dir) -> dict[str, Path]:
    """The entries the hand-written speed_loop SSD refers to (OMSimulator-style renamed FMU files)."""
    return {"resources/0001_speed_ctrl.fmu": fmu_dir / "PID.fmu",
            "resources/CurrentLoop.fmu": fmu_dir / "CurrentLoop.fmu"}


@pytest.fixture(scope="session")
def speed_loop_ssp(tmp_path_factory, speed_loop_fmus) -> Path:
    """tests/interop/data/speed_loop, written by hand in another tool's style, zipped with our FMUs."""
    return zip_ssp(tmp_path_factory.mktemp("ssp") / "speed_loop.ssp", DATA / "speed_loop", speed_loop_fmus)
