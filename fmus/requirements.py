"""Each FMU's resources/requirements.txt, derived from what its code imports.

The builder reads the import statements of the FMU's module and, transitively, of every
forklift_cosim module it imports (statically: every `import` and `from` in the source, also those
inside functions, which run later; not those under `if TYPE_CHECKING:`). What is left after the
standard library, forklift_cosim itself and pythonfmu (the FMU carries both in resources/) is the
FMU's third-party imports. Each is mapped to its distribution and to the version range
forklift-cosim declares for it (pyproject.toml's dependencies, read from the installed metadata).

One line per distribution, the modules it provides named in a comment that the loader's preflight
(fmus/preflight.py) reads to name the pip command for a missing module:

    numpy>=1.24  # imports numpy
"""

from __future__ import annotations

import ast
import importlib.metadata
import importlib.util
import re
import sys
from functools import cache
from pathlib import Path

PACKAGE = "forklift_cosim"
CARRIED = {PACKAGE, "pythonfmu"}  # in the FMU's resources/: nothing to install
_NAME = re.compile(r"^\s*([A-Za-z0-9][A-Za-z0-9._-]*)")


def _module_source(name: str) -> Path | None:
    """The source file of module `name`, or None when it is not one (an attribute, a missing module)."""
    parent = name.rpartition(".")[0]
    if parent:  # only a package's names can be modules; find_spec would import a module to look
        parent_spec = importlib.util.find_spec(parent)
        if parent_spec is None or parent_spec.submodule_search_locations is None:
            return None
    spec = importlib.util.find_spec(name)
    if spec is None or spec.origin is None or not spec.origin.endswith(".py"):
        return None
    return Path(spec.origin)


def _is_type_checking_block(node: ast.AST) -> bool:
    test = getattr(node, "test", None)
    return isinstance(node, ast.If) and (
        (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING")
        or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"))


def _imported_names(tree: ast.AST, module: str, is_package: bool) -> set[str]:
    """Absolute names of every module an import statement of `module` names."""
    names: set[str] = set()
    stack = [tree]
    while stack:
        node = stack.pop()
        if _is_type_checking_block(node):
            stack.extend(getattr(node, "orelse", []))
            continue
        stack.extend(ast.iter_child_nodes(node))
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = module.split(".")
                base = parts[:len(parts) - node.level + (1 if is_package else 0)]
                origin = ".".join(base + ([node.module] if node.module else []))
            else:
                origin = node.module or ""
            names.add(origin)
            # `from forklift_cosim.x import y` may import the submodule y
            names.update(f"{origin}.{alias.name}" for alias in node.names if origin.startswith(PACKAGE))
    return names


def third_party_imports(module: str) -> set[str]:
    """The top-level third-party modules that `module` imports, directly or through forklift_cosim."""
    found: set[str] = set()
    seen: set[str] = set()
    pending = [module]
    while pending:
        name = pending.pop()
        if name in seen:
            continue
        seen.add(name)
        source = _module_source(name)
        if source is None:
            continue
        tree = ast.parse(source.read_text(encoding="utf-8"), filename=str(source))
        for imported in _imported_names(tree, name, source.name == "__init__.py"):
            top = imported.partition(".")[0]
            if top == PACKAGE:
                parts = imported.split(".")
                pending += [".".join(parts[:k]) for k in range(2, len(parts) + 1)]  # packages run their __init__
            elif top and top not in CARRIED and top not in sys.stdlib_module_names:
                found.add(top)
    return found


@cache
def declared_ranges() -> dict[str, str]:
    """forklift-cosim's runtime dependencies: normalized distribution name -> requirement."""
    ranges = {}
    for requirement in importlib.metadata.requires("forklift-cosim") or []:
        if ";" in requirement:  # an extra's: not what an FMU may import
            continue
        match = _NAME.match(requirement)
        if match:
            ranges[_normalized(match.group(1))] = requirement.strip()
    return ranges


def _normalized(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


@cache
def module_providers() -> dict[str, list[str]]:
    """Top-level module -> the distributions that provide it (a scan of every installed one: once)."""
    return dict(importlib.metadata.packages_distributions())


def requirements_text(module: str) -> str:
    """resources/requirements.txt of the FMU whose code is `module` (forklift_cosim.fmus.<name>)."""
    providers = module_providers()
    ranges = declared_ranges()
    by_distribution: dict[str, list[str]] = {}
    for name in sorted(third_party_imports(module)):
        distributions = providers.get(name)
        if not distributions:
            raise RuntimeError(f"{module} imports '{name}', which no installed distribution provides: "
                               "install it, or remove the import")
        key = _normalized(distributions[0])
        if key not in ranges:
            raise RuntimeError(f"{module} imports '{name}' (distribution {distributions[0]}), which is not among "
                               "forklift-cosim's runtime dependencies in pyproject.toml: declare it there")
        by_distribution.setdefault(ranges[key], []).append(name)
    lines = [f"{requirement}  # imports {', '.join(names)}" for requirement, names in sorted(by_distribution.items())]
    header = (f"# What this FMU's code imports beyond the standard library (derived from {module} at build time;\n"
              "# pythonfmu and forklift_cosim are in resources/). Install into the host's Python: pip install -r\n")
    return header + "".join(line + "\n" for line in lines)
