"""Packaging: the wheel installs into a fresh venv and works from outside the source tree,
with the shipped campaigns read as package data."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_the_wheel_runs_and_lists_a_shipped_campaign_outside_the_source_tree(tmp_path, fmu_dir):
    dist = tmp_path / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps",
                    "--wheel-dir", str(dist), str(ROOT)], check=True, capture_output=True, cwd=tmp_path)
    [wheel] = dist.glob("forklift_cosim-*.whl")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    python = venv / "bin" / "python"
    # The dependencies come from the test interpreter's site-packages (a plain path in a .pth: its own
    # .pth files, among them an editable install's finder, are not run); the package only from the wheel.
    import sysconfig

    purelib = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                             check=True, capture_output=True, text=True).stdout.strip()
    (Path(purelib) / "test_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([str(python), "-m", "pip", "install", "--quiet", "--no-deps", "--force-reinstall", str(wheel)],
                   check=True)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    command = venv / "bin" / "forklift-cosim"
    where = subprocess.run([str(python), "-c", "import forklift_cosim.orchestration as o; print(o.__file__)"],
                           cwd=elsewhere, check=True, capture_output=True, text=True).stdout
    assert str(ROOT) not in where, where
    env = {"PATH": f"{venv / 'bin'}:/usr/bin:/bin", "FORKLIFT_COSIM_FMU_DIR": str(fmu_dir)}
    run = subprocess.run([str(command), "run", "--stop-time", "1", "--quiet"], cwd=elsewhere, env=env,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert "status: ok" in run.stdout and (elsewhere / "runs" / "forklift" / "trace.mcap").is_file()
    listed = subprocess.run([str(command), "campaign", "--list", "smoke"], cwd=elsewhere, env=env,
                            capture_output=True, text=True, timeout=300)
    assert listed.returncode == 0, listed.stderr
    assert "runs" in listed.stderr and listed.stdout.strip()
