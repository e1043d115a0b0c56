"""Meta-test of the layers (docs/architecture.md, "Layers"): the engine knows no forklift.

Every module of the generic engine (orchestration/engine, trace/, interop/) is parsed, and every
module it imports is resolved to its full name: `import`, `from ... import` (relative ones too,
also inside functions) and importlib.import_module / importlib.resources.files with a constant
name. None may be the forklift application's (orchestration.forklift), the campaign runner or
the command line above the engine, or the forklift's laws, physics and FMUs (plant, controllers,
fmus).
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = "forklift_cosim"
ENGINE = ("orchestration/engine", "orchestration/trace", "orchestration/interop")
FORBIDDEN = tuple(f"{PACKAGE}.{name}" for name in (
    "plant", "controllers", "fmus", "orchestration.forklift", "orchestration.campaign", "orchestration.cli"))
# Calls whose first argument names a module they import.
IMPORTING_CALLS = {"import_module", "files", "__import__"}


def module_name(path: Path) -> str:
    """forklift_cosim.orchestration.engine.master for orchestration/engine/master.py."""
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join((PACKAGE, *(parts[:-1] if parts[-1] == "__init__" else parts)))


def imported_modules(path: Path) -> list[tuple[int, str]]:
    """(line, full module name) of everything `path` imports."""
    module = module_name(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                name = ".".join([*base, node.module] if node.module else base)
            else:
                name = node.module or ""
            found.append((node.lineno, name))
            found += [(node.lineno, f"{name}.{alias.name}") for alias in node.names]  # from pkg import module
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant) \
                and isinstance(node.args[0].value, str):
            function = node.func
            called = function.attr if isinstance(function, ast.Attribute) else getattr(function, "id", "")
            if called in IMPORTING_CALLS:
                found.append((node.lineno, node.args[0].value))
    return found


def forbidden(name: str) -> bool:
    return any(name == prefix or name.startswith(prefix + ".") for prefix in FORBIDDEN)


ENGINE_FILES = sorted(path for folder in ENGINE for path in (ROOT / folder).rglob("*.py"))


def test_the_engine_has_modules_to_check():
    assert len(ENGINE_FILES) > 15
    assert "forklift_cosim.orchestration.engine.master" in map(module_name, ENGINE_FILES)


@pytest.mark.parametrize("path", ENGINE_FILES, ids=lambda path: str(path.relative_to(ROOT)))
def test_engine_modules_import_nothing_of_the_forklift(path):
    bad = [f"{path.relative_to(ROOT)}:{line}: {name}" for line, name in imported_modules(path) if forbidden(name)]
    assert not bad, "the engine imports the application's modules:\n" + "\n".join(bad)


@pytest.mark.parametrize("source, caught", [
    ("from forklift_cosim.plant.params import PlantParams", True),
    ("import forklift_cosim.controllers.pid as pid", True),
    ("from forklift_cosim.orchestration import forklift", True),
    ("from ..forklift.roles import MODELS", True),
    ("def f():\n    from ...fmus import base", True),
    ("resources.files('forklift_cosim.orchestration.forklift')", True),
    ("importlib.import_module('forklift_cosim.fmus.plant')", True),
    ("from ..trace.reader import Trace", False),
    ("from .observer import Observer", False),
    ("import forklift_cosim_plant", False),
])
def test_the_check_sees_every_kind_of_import(tmp_path, monkeypatch, source, caught):
    folder = tmp_path / "orchestration" / "engine"
    folder.mkdir(parents=True)
    path = folder / "probe.py"
    path.write_text(source + "\n")
    monkeypatch.setattr(__import__(__name__), "ROOT", tmp_path)
    assert any(forbidden(name) for _, name in imported_modules(path)) is caught


def test_the_type_checkers_tree_maps_every_package_like_the_wheel(tmp_path):
    """tools/typecheck.py stages each package where pyproject's package-dir puts it, and nothing else."""
    import tomllib

    sys.path.insert(0, str(ROOT / "tools"))
    try:
        import typecheck
    finally:
        sys.path.remove(str(ROOT / "tools"))
    package_dir = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]
    typecheck.stage(tmp_path)
    for package, folder in package_dir.items():
        staged = tmp_path.joinpath(*package.split("."), "__init__.py")
        assert staged.resolve() == (ROOT / folder / "__init__.py").resolve(), package
    for child in (tmp_path / PACKAGE).iterdir():
        assert child.name == "__init__.py" or f"{PACKAGE}.{child.name}" in package_dir, f"stray entry {child}"
