"""The shipped campaigns and studies, as package data (read with importlib.resources)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def shipped_dir() -> Path:
    """The folder of the shipped campaign files (an installed package's files are on disk)."""
    return Path(str(resources.files(__name__)))


def shipped(name: str) -> Path | None:
    """The shipped campaign called `name` ('smoke', 'smoke.toml', 'studies/c02_derivative_kick'), or None."""
    relative = name if name.endswith(".toml") else f"{name}.toml"
    path = resources.files(__name__).joinpath(*relative.split("/"))
    return Path(str(path)) if path.is_file() else None


def names() -> list[str]:
    """The shipped campaigns' names, e.g. ['loads_and_slopes', ..., 'studies/all', ...]."""
    root = shipped_dir()
    return sorted(str(p.relative_to(root).with_suffix("")) for p in root.rglob("*.toml"))
