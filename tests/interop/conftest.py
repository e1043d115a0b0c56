"""Fixtures of the interop tests: SSP archives built at test time from the session's FMUs."""

from __future__ import annotations

from pathlib import Path

import pytest

from interop_support import DATA, zip_ssp


@pytest.fixture(scope="session")
def speed_loop_fmus(fmu_dir) -> dict[str, Path]:
    """The entries the hand-written speed_loop SSD refers to (OMSimulator-style renamed FMU files)."""
    return {"resources/0001_speed_ctrl.fmu": fmu_dir / "PID.fmu",
            "resources/CurrentLoop.fmu": fmu_dir / "CurrentLoop.fmu"}


@pytest.fixture(scope="session")
def speed_loop_ssp(tmp_path_factory, speed_loop_fmus) -> Path:
    """tests/interop/data/speed_loop, written by hand in another tool's style, zipped with our FMUs."""
    return zip_ssp(tmp_path_factory.mktemp("ssp") / "speed_loop.ssp", DATA / "speed_loop", speed_loop_fmus)
