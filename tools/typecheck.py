"""Type-check the package under its import names: mypy on forklift_cosim.*.

The source folders (plant/, controllers/, fmus/, orchestration/, campaigns/) are mapped into the
forklift_cosim namespace by pyproject.toml's [tool.setuptools.package-dir]; mypy cannot follow such a
map. So this stages the map as links (copies where the file system has no symlinks) under
build/typecheck/ from that one table, runs mypy on it with pyproject.toml's [tool.mypy] settings, and
prints mypy's report with each staged path turned back into the source file's own path.

    python tools/typecheck.py [mypy options]
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "forklift_cosim"
STAGE = ROOT / "build" / "typecheck"


def package_roots() -> dict[str, str]:
    """The map's roots: each mapped package whose folder is not just its parent's folder + its name."""
    mapping: dict[str, str] = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]
    roots = {}
    for package, folder in mapping.items():
        parent, _, name = package.rpartition(".")
        if parent in mapping and Path(folder) == Path(mapping[parent]) / name:
            continue  # inside a mapped folder already
        roots[package] = folder
    return roots


def stage(into: Path = STAGE) -> dict[str, str]:
    """Lay the map out under `into`; return {staged path prefix: source path prefix} for the report."""
    shutil.rmtree(into, ignore_errors=True)
    rewrites = {}
    for package, folder in sorted(package_roots().items()):
        target = into.joinpath(*package.split("."))
        source = ROOT / folder
        target.parent.mkdir(parents=True, exist_ok=True)
        if package == PACKAGE:  # the namespace's own folder: its files, beside the mapped subpackages
            target.mkdir(exist_ok=True)
            for entry in source.glob("*.py"):
                _link(entry, target / entry.name)
        else:
            _link(source, target)
        rewrites[os.path.relpath(target, ROOT) + os.sep] = str(Path(folder)) + os.sep
    return rewrites


def _link(source: Path, target: Path) -> None:
    try:
        target.symlink_to(os.path.relpath(source, target.parent), target_is_directory=source.is_dir())
    except OSError:  # no symlinks here (Windows without the privilege): a copy serves one check
        (shutil.copytree if source.is_dir() else shutil.copy2)(source, target)


def main(argv: list[str]) -> int:
    rewrites = stage()
    command = [sys.executable, "-m", "mypy", "--config-file", str(ROOT / "pyproject.toml"), *argv]
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
    for stream, text in ((sys.stdout, done.stdout), (sys.stderr, done.stderr)):
        for staged, source in sorted(rewrites.items(), key=lambda item: -len(item[0])):
            text = text.replace(staged, source)
        stream.write(text)
    return done.returncode


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
