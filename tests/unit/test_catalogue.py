"""The FMU catalogue (fmus/catalogue.py) is the one list of models: the builder, the native twins,
the application's roles and README.md's table of FMUs all agree with it."""

from __future__ import annotations

import dataclasses
import importlib
import tomllib
from pathlib import Path

import pytest

from forklift_cosim.fmus import catalogue
from forklift_cosim.fmus.builder import FMU_SPECS, available_specs
from forklift_cosim.fmus.catalogue import CATALOGUE, TRACKER, Entry
from forklift_cosim.fmus.native_build import NATIVE_BY_NAME
from forklift_cosim.orchestration.forklift import roles

ROOT = Path(__file__).resolve().parents[2]
TABLE_HEADER = "| FMU | default rate | kinds | what it is |"


def fmu_class(entry: Entry) -> type:
    return getattr(importlib.import_module(f"forklift_cosim.fmus.{entry.module}"), entry.model_name)


def rate_text(step_size: float) -> str:
    hz = round(1.0 / step_size)
    return f"{hz // 1000} kHz" if hz >= 1000 and hz % 1000 == 0 else f"{hz} Hz"


def default_counts() -> dict[str, int]:
    """How many components of each model the built-in system has."""
    system = tomllib.loads((ROOT / "orchestration/forklift/systems/forklift.toml").read_text())
    counts: dict[str, int] = {}
    for component in system["components"].values():
        counts[component["fmu"]] = counts.get(component["fmu"], 0) + 1
    return counts


def expected_table() -> list[str]:
    """README.md's table of FMUs as the catalogue gives it (the rate is the FMU's default step)."""
    counts = default_counts()
    rows = [TABLE_HEADER, "|---|---|---|---|"]
    for entry in CATALOGUE:
        count = counts.get(entry.model_name, 0)
        name = f"`{entry.model_name}`" + (f" ×{count}" if count > 1 else "")
        kinds = "C99, Python" if entry.model_name in NATIVE_BY_NAME else "Python"
        rows.append(f"| {name} | {rate_text(fmu_class(entry).step_size)} | {kinds} | {entry.summary} |")
    return rows


def readme_table() -> list[str]:
    lines = (ROOT / "README.md").read_text().splitlines()
    start = lines.index(TABLE_HEADER)
    end = next(i for i in range(start, len(lines)) if not lines[i].startswith("|"))
    return lines[start:end]


def test_readme_table_is_the_catalogue() -> None:
    expected = expected_table()
    assert readme_table() == expected, "README.md's table of FMUs should read:\n" + "\n".join(expected)


def test_builder_and_roles_derive_from_the_catalogue() -> None:
    assert FMU_SPECS is CATALOGUE
    assert available_specs() == CATALOGUE  # every module is in this checkout
    assert roles.MODELS is CATALOGUE
    assert roles.TRACKER_KEYS == tuple(e.tracker_key for e in CATALOGUE if e.role == TRACKER)
    assert roles.PLANT_MODEL == "ForkliftPlant"
    assert set(NATIVE_BY_NAME) <= set(catalogue.BY_NAME)
    assert all(spec.module == catalogue.entry(name).module for name, spec in NATIVE_BY_NAME.items())


@pytest.mark.parametrize("entry", CATALOGUE, ids=lambda e: e.model_name)
def test_entry_names_its_class(entry: Entry) -> None:
    """Each entry's module defines the FMU class of its name; a tracker's parameters are its settings'."""
    cls = fmu_class(entry)
    assert cls.__name__ == entry.model_name
    if entry.role == TRACKER:
        from forklift_cosim.orchestration.forklift.app import tracker_parameters

        parameters = {v.name for v in cls.variables if v.causality == "parameter"}
        assert tracker_parameters(entry.model_name) == parameters


def test_catalogue_rejects_a_model_declared_twice() -> None:
    twice = (*CATALOGUE, dataclasses.replace(CATALOGUE[0], tracker_key=None))
    with pytest.raises(ValueError, match="model_name is declared twice"):
        catalogue.check(twice)
    keyless = (dataclasses.replace(CATALOGUE[-1], tracker_key=None),)
    with pytest.raises(ValueError, match="tracker key"):
        catalogue.check(keyless)
    with pytest.raises(KeyError, match="not in fmus/catalogue.py"):
        catalogue.entry("PathNone")
