"""Meta-test of the layers (docs/architecture.md, "Layers"): every import points down the chain

    plant < controllers < fmus < engine < trace, interop < forklift (the application) < campaign < cli

Every module of the package is parsed and every module it imports is resolved to its full name:
`import`, `from ... import` (relative ones too), at the top, inside functions and under
TYPE_CHECKING alike, and the module names it gives importlib.import_module, importlib.resources.files
or __import__ or writes in a string (a list of modules to preload, a `python -c` command). A module
may import its own layer and the layers below it; never a layer above, nor a sibling of its rank
(trace and interop know nothing of each other). The shipped campaigns (campaigns/, package data)
import nothing of the package. benchmarks/, tools/ and tests/ sit outside the chain: they may
import any layer, and no layer imports them.

Within the package the imports form no loop, counting the ones inside functions: a loop would be
two modules that belong together, or code that sits in the wrong one. And no module takes another's
private name (`from m import _helper`, `m._helper`): what a second module needs is public.
"""

from __future__ import annotations

import ast
import functools
import re
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = "forklift_cosim"
# Bottom to top. Each rank holds one or more sibling layers: (layer, its packages).
RANKS: tuple[tuple[tuple[str, tuple[str, ...]], ...], ...] = (
    (("plant", ("plant",)), ("campaigns", ("campaigns",))),
    (("controllers", ("controllers",)),),
    (("fmus", ("fmus",)),),
    (("engine", ("orchestration.engine",)),),
    (("trace", ("orchestration.trace",)), ("interop", ("orchestration.interop",))),
    (("forklift", ("orchestration.forklift",)),),
    (("campaign", ("orchestration.campaign",)),),
    (("cli", ("orchestration.cli",)),),
)
# The namespace packages themselves (forklift_cosim/__init__.py: __version__) are below everything.
ROOTS = (PACKAGE, f"{PACKAGE}.orchestration")
# Outside the chain: scripts and tests (tests/fakes.py, tests/interop/interop_support.py on sys.path).
OUTSIDE = ("benchmarks", "tools", "tests", "fakes", "conftest", "interop_support")
IMPORTING_CALLS = {"import_module", "files", "__import__"}  # calls whose first argument names a module
MODULE_IN_TEXT = re.compile(rf"\b{PACKAGE}(?:\.[A-Za-z_][A-Za-z0-9_]*)+")

RANK = {layer: rank for rank, layers in enumerate(RANKS) for layer, _ in layers}
PREFIXES = sorted(((f"{PACKAGE}.{package}", layer) for layers in RANKS for layer, packages in layers
                   for package in packages), key=lambda item: -len(item[0]))


def folders() -> dict[str, Path]:
    """Package -> its folder, from pyproject's package-dir (the map the wheel is built from)."""
    package_dir = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]
    return {package: ROOT / folder for package, folder in package_dir.items()}


def package_modules() -> dict[str, Path]:
    """Every module of the package by its import name, e.g. forklift_cosim.orchestration.engine.master."""
    modules = {}
    for package, folder in folders().items():
        for path in folder.glob("*.py"):
            modules[package if path.name == "__init__.py" else f"{package}.{path.stem}"] = path
    return modules


MODULES = package_modules()


def layer_of(name: str) -> str | None:
    """The layer of a module (or of a name in it), 'root' for the namespace packages, None outside the package."""
    if name in ROOTS:
        return "root"
    return next((layer for prefix, layer in PREFIXES if name == prefix or name.startswith(prefix + ".")), None)


@functools.cache  # each module is parsed and walked once per process: every check below reads the same nodes
def nodes_of(source: str) -> tuple[ast.AST, ...]:
    """Every node of `source`'s syntax tree, in ast.walk's order (parents before their children)."""
    return tuple(ast.walk(ast.parse(source)))


def _docstrings(nodes: tuple[ast.AST, ...]) -> set[int]:
    found = set()
    for node in nodes:
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                found.add(id(first.value))
    return found


@functools.cache  # the layer test and the loop check share it
def imported_names(module: str, source: str, is_package: bool = False) -> tuple[tuple[int, str], ...]:
    """(line, full name) of everything `module` imports, wherever in the module the import stands.

    `from a.b import c` gives both a.b and a.b.c (c may be a module). Relative imports are resolved
    against `module`'s package.
    """
    package = module if is_package else module.rpartition(".")[0]
    nodes = nodes_of(source)
    docstrings = _docstrings(nodes)
    found: list[tuple[int, str]] = []
    for node in nodes:
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = parts[:len(parts) - node.level + 1]
                name = ".".join([*base, node.module] if node.module else base)
            else:
                name = node.module or ""
            found.append((node.lineno, name))
            found += [(node.lineno, f"{name}.{alias.name}") for alias in node.names if alias.name != "*"]
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant) \
                and isinstance(node.args[0].value, str):
            function = node.func
            called = function.attr if isinstance(function, ast.Attribute) else getattr(function, "id", "")
            if called in IMPORTING_CALLS:
                found.append((node.lineno, node.args[0].value))
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings:
            found += [(node.lineno, match) for match in MODULE_IN_TEXT.findall(node.value)]
    return tuple(found)


def upward_imports(module: str, source: str, is_package: bool = False) -> list[str]:
    """'line: name (layer)' for each import of `module` that does not point down the chain."""
    own = layer_of(module)
    assert own is not None, f"{module} is in no layer"
    bad: dict[tuple[int, str], str] = {}
    for line, name in imported_names(module, source, is_package):
        if any(name.startswith(f"{shown}.") for at, shown in bad if at == line):
            continue  # `from a.b import c`: a.b is named already
        if name.split(".")[0] in OUTSIDE:
            bad[line, name] = "outside the package"
            continue
        layer = layer_of(name)
        if layer is None or layer == "root" or layer == own:
            continue
        if own in ("root", "campaigns") or RANK[layer] >= RANK[own]:
            bad[line, name] = layer
    return [f"{line}: {name} ({layer})" for (line, name), layer in bad.items()]


@functools.cache
def private_names_taken(source: str) -> tuple[str, ...]:
    """'line: module._name' for each private name of a package module that `source` imports or reads."""
    nodes = nodes_of(source)
    taken, modules = [], set()
    for node in nodes:
        if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").startswith(PACKAGE)):
            for alias in node.names:
                if alias.name.startswith("_") and not alias.name.startswith("__"):
                    taken.append(f"{node.lineno}: {node.module or '.'}.{alias.name}")
                modules.add(alias.asname or alias.name)  # a module, maybe: its attributes are checked below
        elif isinstance(node, ast.Import):
            modules |= {alias.asname for alias in node.names if alias.asname and alias.name.startswith(PACKAGE)}
    for node in nodes:
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in modules \
                and node.attr.startswith("_") and not node.attr.startswith("__"):
            taken.append(f"{node.lineno}: {node.value.id}.{node.attr}")
    return tuple(taken)


def import_graph() -> dict[str, set[str]]:
    """Module -> the package's modules it imports."""
    graph = {}
    for module, path in MODULES.items():
        is_package = path.name == "__init__.py"
        targets = set()
        for line, name in imported_names(module, path.read_text(), is_package):
            if name in MODULES and name != module:
                targets.add((line, name))
        # `from p import m` yields p and p.m on the same line: the edge goes to p.m when it is a module
        by_line: dict[int, set[str]] = {}
        for line, name in targets:
            by_line.setdefault(line, set()).add(name)
        edges = set()
        for names in by_line.values():
            edges |= {n for n in names if not any(other.startswith(n + ".") for other in names)}
        graph[module] = edges
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        for target in graph.get(node, ()):
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


# --- the package ------------------------------------------------------------------------------------

def test_every_module_sits_in_a_layer_and_every_layer_has_modules():
    assert len(MODULES) > 80
    assert [m for m in MODULES if layer_of(m) is None] == []
    populated = {layer_of(m) for m in MODULES}
    assert set(RANK) <= populated, f"empty layers: {set(RANK) - populated}"


# One test for all modules, its message naming every offender: a case per module cost pytest's own
# per-test work 117 times over for the same path (measured: 2.5 of the module's 4.8 CPU-s).
def test_imports_point_down_the_chain():
    failures = []
    for module, path in sorted(MODULES.items()):
        bad = upward_imports(module, path.read_text(), path.name == "__init__.py")
        shown = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
        if bad:
            failures.append(f"{shown} ({layer_of(module)}) imports upwards:\n" + "\n".join(bad))
    assert not failures, "\n".join(failures)


def test_no_module_takes_another_modules_private_names():
    failures = [f"{module} uses private names of other modules:\n" + "\n".join(taken)
                for module, path in sorted(MODULES.items()) if (taken := private_names_taken(path.read_text()))]
    assert not failures, "\n".join(failures)


def test_the_imports_form_no_loop():
    loops = cycles(import_graph())
    assert not loops, "modules that import each other (counting imports inside functions):\n" + "\n".join(
        " <-> ".join(name.removeprefix(PACKAGE + ".") for name in loop) for loop in loops)


# --- the check itself: it must fail on what it is meant to catch --------------------------------------

ENGINE = f"{PACKAGE}.orchestration.engine.probe"
TRACE = f"{PACKAGE}.orchestration.trace.probe"
CAMPAIGN = f"{PACKAGE}.orchestration.campaign.probe"
PLANT = f"{PACKAGE}.plant.probe"


@pytest.mark.parametrize("module, source, caught", [
    (ENGINE, "from forklift_cosim.plant.params import PlantParams", False),  # plant is below the engine
    (ENGINE, "from forklift_cosim.orchestration.forklift.roles import MODELS", True),
    (ENGINE, "import forklift_cosim.orchestration.interop.ssp as ssp", True),
    (ENGINE, "from forklift_cosim.orchestration import forklift", True),
    (ENGINE, "from ..interop.ssp import load_ssp", True),
    (ENGINE, "def load(path):\n    from ..interop.ssp import load_ssp\n    return load_ssp(path)", True),
    (ENGINE, "class A:\n    def f(self):\n        import forklift_cosim.orchestration.cli.commands", True),
    (ENGINE, "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from ..trace.reader import Trace", True),
    (ENGINE, "resources.files('forklift_cosim.orchestration.forklift')", True),
    (ENGINE, "importlib.import_module('forklift_cosim.orchestration.campaign.worker')", True),
    (ENGINE, "PRELOAD = ('numpy', 'forklift_cosim.orchestration.forklift.app')", True),
    (ENGINE, "COMMAND = 'from forklift_cosim.orchestration.cli import main; main()'", True),
    (ENGINE, "def f():\n    '''Unlike forklift_cosim.orchestration.forklift.app, ...'''", False),  # a docstring
    (ENGINE, "from .observer import Observer", False),
    (ENGINE, "from forklift_cosim import __version__", False),
    (ENGINE, "import forklift_cosim_plant", False),  # not the package
    (ENGINE, "import fakes", True),  # tests/ is outside the chain
    (TRACE, "from ..interop.osp import export_osp", True),  # siblings
    (TRACE, "from ..engine.recorder import EVENTS_TOPIC", False),
    (CAMPAIGN, "from forklift_cosim.orchestration.cli.commands import main", True),
    (CAMPAIGN, "from forklift_cosim.orchestration.engine.exit_codes import ExitCode", False),
    (CAMPAIGN, "def f():\n    from ..cli import commands", True),
    (CAMPAIGN, "from ..forklift.app import load_system", False),
    (PLANT, "from forklift_cosim.controllers.pid import PID", True),
    (PLANT, "from . import params", False),
    (f"{PACKAGE}.campaigns", "from forklift_cosim.plant.params import PlantParams", True),
])
def test_the_check_sees_every_kind_of_import(module, source, caught):
    assert bool(upward_imports(module, source)) is caught


@pytest.mark.parametrize("source, caught", [
    ("from forklift_cosim.orchestration.campaign.worker import RunTask, _live", True),
    ("def f():\n    from .compiled import _TYPE_CODES", True),
    ("from . import worker\nworker._stopping.clear()", True),
    ("import forklift_cosim.orchestration.engine.compiled as compiled\ncompiled._TYPE_CODES", True),
    ("from .compiled import TYPE_CODES\nfrom . import worker\nworker.campaign_stopping.clear()", False),
    ("from __future__ import annotations", False),
    ("import numpy as np\nnp._NoValue", False),  # not the package's
    ("def f(self):\n    return self._cache", False),
])
def test_the_private_name_check_sees_both_ways_of_taking_one(source, caught):
    assert bool(private_names_taken(source)) is caught


def test_an_upward_import_inside_a_function_fails_the_layer_test(tmp_path):
    """The real test, fed a module of the engine whose only upward import stands inside a function."""
    source = ("def load(path):\n"
              "    from forklift_cosim.orchestration.forklift.app import load_system  # upward\n"
              "    return load_system(path)\n")
    with pytest.raises(AssertionError, match=r"probe\.py \(engine\) imports upwards:\s+2: forklift_cosim\.orchestration\.forklift\.app \(forklift\)"):
        MODULES[ENGINE] = tmp_path / "probe.py"
        MODULES[ENGINE].write_text(source)
        try:
            test_imports_point_down_the_chain()
        finally:
            del MODULES[ENGINE]


def test_the_loop_check_sees_a_loop_closed_inside_a_function():
    graph = {"a": {"b"}, "b": {"c"}, "c": set(), "d": set()}
    assert cycles(graph) == []
    graph["c"].add("a")  # c's `def f(): from . import a`
    assert cycles(graph) == [["a", "b", "c"]]


def test_the_loop_graph_counts_imports_inside_functions(tmp_path):
    a, b = f"{PACKAGE}.orchestration.engine.probe_a", f"{PACKAGE}.orchestration.engine.probe_b"
    (tmp_path / "probe_a.py").write_text("from .probe_b import B\n")
    (tmp_path / "probe_b.py").write_text("class B:\n    def f(self):\n        from .probe_a import A\n")
    MODULES.update({a: tmp_path / "probe_a.py", b: tmp_path / "probe_b.py"})
    try:
        assert [a, b] in cycles(import_graph())
    finally:
        del MODULES[a], MODULES[b]


def test_the_type_checkers_tree_maps_every_package_like_the_wheel(tmp_path):
    """tools/typecheck.py stages each package where pyproject's package-dir puts it, and nothing else."""
    sys.path.insert(0, str(ROOT / "tools"))
    try:
        import typecheck
    finally:
        sys.path.remove(str(ROOT / "tools"))
    typecheck.stage(tmp_path)
    for package, folder in folders().items():
        staged = tmp_path.joinpath(*package.split("."), "__init__.py")
        assert staged.resolve() == (folder / "__init__.py").resolve(), package
    for child in (tmp_path / PACKAGE).iterdir():
        assert child.name == "__init__.py" or f"{PACKAGE}.{child.name}" in folders(), f"stray entry {child}"
