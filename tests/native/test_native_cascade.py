"""The cascade on the native FMUs against the cascade on their Python twins: every output of every
component at every step of its own, to 1e-9 relative, on every shipped path, the smoke campaign's
scenarios and the demo. The default suite runs the first seconds of each (fast); the slow sweep runs
each to its end (`pytest -m slow tests/native`)."""

from __future__ import annotations

import os
import tomllib
from dataclasses import replace
from itertools import product
from pathlib import Path

import numpy as np
import pytest

from forklift_cosim.controllers.path import BUILTIN_PATHS
from forklift_cosim.fmus.native_build import NATIVE_BY_NAME
from forklift_cosim.orchestration.engine.batch import StepBatch
from forklift_cosim.orchestration.engine.execution import Execution
from forklift_cosim.orchestration.engine.observer import Observer
from forklift_cosim.orchestration.engine.system import NS_PER_S
from forklift_cosim.orchestration.forklift.app import prepare_system
from forklift_cosim.orchestration.forklift.demo import demo_system
from native.twins import relative_mismatch

TOLERANCE = 1e-9
FAST_STOP_S = 0.6
SMOKE = Path(__file__).resolve().parents[2] / "campaigns" / "smoke.toml"


@pytest.fixture(scope="session")
def python_set(fmu_dir, python_fmu_dir, tmp_path_factory) -> Path:
    """fmu_dir with each native FMU replaced by its Python twin, the other FMUs shared."""
    out = tmp_path_factory.mktemp("python_set")
    for fmu in fmu_dir.glob("*.fmu"):
        os.symlink(python_fmu_dir / fmu.name if fmu.stem in NATIVE_BY_NAME else fmu, out / fmu.name)
    return out


class EveryStep(Observer):
    """Every numeric output of every component after each of its steps, one array per component (a tracker's
    path_geometry, a JSON String, is left out). The compiled loop's segments come whole (on_batch: one copy of
    the captured arrays, where a list per step cost a quarter of the test's CPU); the Python tick loop's steps
    one by one; each component's steps stay in their order."""

    def subscriptions(self, run):
        self.parts: dict[int, list] = {i: [] for i in range(len(run.components))}
        self.names = [c.name for c in run.components]
        self.numeric = [[i for i, name in enumerate(c.output_names) if c.types.get(name, "Real") != "String"]
                        for c in run.components]
        return {i: 1 for i in range(len(run.components))}

    def on_step(self, component, t_ns, inputs, outputs):
        self.parts[component].append(np.array([[float(x) for x in outputs if not isinstance(x, str)]]))

    def on_batch(self, batch: StepBatch) -> None:
        for k, parts in self.parts.items():
            steps = batch.steps_of(k)
            if steps is not None:
                parts.append(steps.outputs[:, self.numeric[k]])  # indexing with a list copies: the buffer is reused

    def rows(self) -> dict[str, np.ndarray]:
        return {self.names[k]: np.concatenate(parts) if parts else np.empty((0, 0)) for k, parts in self.parts.items()}


def _run(system, fmu_dir: Path) -> dict[str, np.ndarray]:
    grab = EveryStep()
    Execution(system, fmu_dir=fmu_dir).run(observers=[grab])
    return grab.rows()


def assert_twins(system, fmu_dir: Path, python_set: Path) -> None:
    native, python = _run(system, fmu_dir), _run(system, python_set)
    assert native.keys() == python.keys()
    for name in native:
        assert native[name].shape == python[name].shape and len(native[name]) > 0, name
        assert relative_mismatch(native[name], python[name]) <= TOLERANCE, name
    # not vacuous: the truck drove, and the native loops acted (a straight path leaves the steer loops idle)
    moved = {name for name, rows in native.items() if np.ptp(rows, axis=0).max() > 0}
    assert {"plant", "speed_pid", "drive_current", "fork", "tracker"} <= moved, f"outputs that never moved: {set(native) - moved}"


def smoke_scenarios() -> list[list[str]]:
    """The smoke campaign's grid as assignments (path x payload)."""
    grid = tomllib.loads(SMOKE.read_text())["scenarios"][0]["grid"]
    assert set(grid) == {"path", "payload"}, "the smoke campaign changed: map its new keys here"
    return [[f"tracker.path={path}", f"plant.payload_mass={payload}"]
            for path, payload in product(grid["path"], grid["payload"])]


def _with_stop(system, stop_time: float | None):
    return system if stop_time is None else replace(system, stop_time_ns=int(stop_time * NS_PER_S))


# Fast: the first FAST_STOP_S of each (the start, the loops' transients, every rate's first steps). The default
# suite runs three starts that differ: figure_eight (curved from its first metre: the steer loops act), the smoke
# campaign's s_curve at 1500 kg (loaded: the fork's gravity feed-forward, the load's speed profile) and the demo
# (the default pallet_approach, empty, a scenario event at 0.5 s). The other paths and scenarios start straight
# and empty or loaded like these (0.3-0.5 s of CPU each, slow); the cusps come only at their ends (the slow sweep
# below; open loop, test_native_trackers drives the trackers through reverse_to_pallet's cusps by default).
DEFAULT_PATH, DEFAULT_SCENARIO = "figure_eight", ["tracker.path=s_curve", "plant.payload_mass=1500.0"]


def _default_or_slow(cases: list, default) -> list:
    return [case if case == default else pytest.param(case, marks=pytest.mark.slow) for case in cases]


@pytest.mark.parametrize("path", _default_or_slow(sorted(BUILTIN_PATHS), DEFAULT_PATH))
def test_every_shipped_path_runs_the_same_on_the_native_fmus(path, fmu_dir, python_set):
    system = prepare_system("forklift", stop_time=FAST_STOP_S, assignments=[f"tracker.path={path}"])
    assert_twins(system, fmu_dir, python_set)


@pytest.mark.parametrize("assignments", _default_or_slow(smoke_scenarios(), DEFAULT_SCENARIO), ids="/".join)
def test_the_smoke_scenarios_run_the_same_on_the_native_fmus(assignments, fmu_dir, python_set):
    assert_twins(prepare_system("forklift", stop_time=FAST_STOP_S, assignments=assignments), fmu_dir, python_set)


def test_the_demo_runs_the_same_on_the_native_fmus(fmu_dir, python_set):
    assert_twins(_with_stop(demo_system(), FAST_STOP_S), fmu_dir, python_set)


# Slow: each to its end.
@pytest.mark.slow
@pytest.mark.parametrize("path", sorted(BUILTIN_PATHS))
def test_every_shipped_path_to_its_end(path, fmu_dir, python_set):
    assert_twins(prepare_system("forklift", assignments=[f"tracker.path={path}"]), fmu_dir, python_set)


@pytest.mark.slow
@pytest.mark.parametrize("assignments", smoke_scenarios(), ids="/".join)
def test_the_smoke_scenarios_to_their_end(assignments, fmu_dir, python_set):
    stop = tomllib.loads(SMOKE.read_text())["defaults"]["stop_time"]
    assert_twins(prepare_system("forklift", stop_time=stop, assignments=assignments), fmu_dir, python_set)


@pytest.mark.slow
def test_the_whole_demo(fmu_dir, python_set):
    assert_twins(demo_system(), fmu_dir, python_set)
