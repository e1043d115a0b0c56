"""The lock gate: `make test` stops with one line when pyproject.toml asks for what uv.lock does not hold.

Run on copies of the Makefile, pyproject.toml and uv.lock in a scratch folder, with the pinned uv that
`make` installed into .tools/ (skipped when the suite is run without it, by hand)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
UV = ROOT / ".tools" / "bin" / "uv"

pytestmark = pytest.mark.skipif(not UV.is_file(), reason="the pinned uv is installed by make (.tools/bin/uv)")


def _lock_check(folder: Path) -> subprocess.CompletedProcess[str]:
    # -o: take the given uv as current, so make does not reinstall it into the scratch folder.
    return subprocess.run(["make", "--no-print-directory", "lock-check", f"UV={UV}", "-o", str(UV)],
                          cwd=folder, capture_output=True, text=True, timeout=300)


@pytest.fixture
def project(tmp_path: Path) -> Path:
    for name in ("Makefile", "pyproject.toml", "uv.lock"):
        shutil.copy(ROOT / name, tmp_path / name)
    (tmp_path / "tools").mkdir()
    shutil.copy(ROOT / "tools" / "uv-requirements.txt", tmp_path / "tools")
    return tmp_path


def test_the_committed_lock_matches_pyproject(project):
    checked = _lock_check(project)
    assert checked.returncode == 0, checked.stderr


def test_a_dependency_added_without_relocking_stops_the_test_run_with_one_line(project):
    pyproject = project / "pyproject.toml"
    text = pyproject.read_text()
    assert '"numpy>=1.24",' in text
    pyproject.write_text(text.replace('"numpy>=1.24",', '"numpy>=1.24",\n    "tomli-w>=1.0",', 1))
    checked = _lock_check(project)
    assert checked.returncode != 0
    lines = [line for line in checked.stderr.splitlines() if line.strip() and not line.startswith("make")]
    assert len(lines) == 1, checked.stderr
    assert lines[0].startswith("error: uv.lock does not match pyproject.toml")
    assert "run 'make lock'" in lines[0]
