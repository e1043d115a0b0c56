"""The native ForkliftPlant FMU is the twin of the Python ForkliftPlant FMU.

A cascade runs (the built FMU set), its plant's inputs at every 10 kHz step are recorded, and both
plant FMUs replay them through the orchestrator's FMI calls: every output agrees to 1e-9 relative (a
1e-12 absolute floor for outputs at 0), bit for bit where the native code and Python share glibc's
libm. Over the demo and the shipped paths (their first seconds; whole runs and the smoke campaign's
scenarios are slow tests). A state saved mid-run and restored, or serialized into another instance,
gives the rest of the run bit for bit. Both declare the same variables, and fail with the same words.
"""

from __future__ import annotations

import math
import platform
import zipfile
from dataclasses import replace
from pathlib import Path
from xml.etree import ElementTree

import pytest

from forklift_cosim.controllers.path import BUILTIN_PATHS
from forklift_cosim.orchestration.engine.errors import SimulationError
from forklift_cosim.orchestration.engine.system import NS_PER_S
from forklift_cosim.orchestration.forklift.app import prepare_system
from forklift_cosim.orchestration.forklift.demo import demo_system
from forklift_cosim.plant.model import OUTPUT_NAMES
from native.plant_runs import PlantFmu, PlantRecord, record_plant

RELATIVE = 1e-9
ABSOLUTE_FLOOR = 1e-12
SAME_LIBM = platform.libc_ver()[0] == "glibc"


@pytest.fixture(scope="module")
def native_fmu(fmu_dir) -> Path:
    fmu = fmu_dir / "ForkliftPlant.fmu"
    assert "native C99" in _description(fmu).get("generationTool")  # the default build ships the native plant
    return fmu


@pytest.fixture(scope="module")
def python_fmu(python_fmu_dir) -> Path:
    return python_fmu_dir / "ForkliftPlant.fmu"


def _description(fmu: Path) -> ElementTree.Element:
    with zipfile.ZipFile(fmu) as archive:
        return ElementTree.fromstring(archive.read("modelDescription.xml"))


def assert_twins(python_fmu: Path, native_fmu: Path, record: PlantRecord, label: str) -> None:
    """Both FMUs replay the record; every output of every step within tolerance (bit for bit on glibc)."""
    rows = {}
    for kind, fmu in (("python", python_fmu), ("native", native_fmu)):
        plant = PlantFmu(fmu, record, name=f"{kind}_plant")
        try:
            rows[kind] = [plant.outputs()] + plant.replay(record.steps)
        finally:
            plant.close()
    assert len(rows["native"]) == len(record.steps) + 1
    differing = 0
    for k, (expected, actual) in enumerate(zip(rows["python"], rows["native"])):
        for name, a, b in zip(OUTPUT_NAMES, expected, actual):
            if a != b:
                differing += 1
                assert abs(a - b) <= RELATIVE * max(abs(a), ABSOLUTE_FLOOR / RELATIVE), (
                    f"{label}: after step {k}: {name} = {b!r} natively, {a!r} in the Python FMU")
    if SAME_LIBM:
        assert differing == 0, f"{label}: {differing} outputs not bit-identical"
    # the run moved the truck (the comparison was not of a parked plant)
    first, last = (dict(zip(OUTPUT_NAMES, rows["python"][i])) for i in (0, -1))
    assert math.hypot(last["x"] - first["x"], last["y"] - first["y"]) > 0.01, label


def shortened(system, seconds: float):
    return replace(system, stop_time_ns=round(seconds * NS_PER_S))


def test_the_demo(fmu_dir, python_fmu, native_fmu):
    """1.2 s of the demo: its start, the forks lowered to the pallet pockets at 0.5 s, the valve's overshoot
    past 0 at 0.8 s, settled by 1.2 s (measured; 2 s cost twice as much)."""
    record = record_plant(shortened(demo_system(), 1.2), fmu_dir)
    assert len(record.steps) == 12_000
    assert_twins(python_fmu, native_fmu, record, "demo")


# The first 0.5 s of every path start the truck from rest; figure_eight's is curved (the steer motor's
# voltage moves), the demo's above is pallet_approach's. The others, straight starts, are slow (0.25 s each).
@pytest.mark.parametrize("path", [p if p == "figure_eight" else pytest.param(p, marks=pytest.mark.slow)
                                  for p in BUILTIN_PATHS])
def test_every_shipped_path(fmu_dir, python_fmu, native_fmu, path):
    system = prepare_system("forklift", assignments=[f"tracker.path={path}"], stop_time=0.5)
    assert_twins(python_fmu, native_fmu, record_plant(system, fmu_dir), path)


@pytest.mark.slow
def test_the_whole_demo(fmu_dir, python_fmu, native_fmu):
    """24 s: the approach, the lift, the pallet's 800 kg on the forks."""
    assert_twins(python_fmu, native_fmu, record_plant(demo_system(), fmu_dir), "whole demo")


@pytest.mark.slow
@pytest.mark.parametrize("path", BUILTIN_PATHS)
def test_every_shipped_path_to_its_end(fmu_dir, python_fmu, native_fmu, path):
    system = prepare_system("forklift", assignments=[f"tracker.path={path}"])
    assert_twins(python_fmu, native_fmu, record_plant(system, fmu_dir), f"{path} (whole run)")


@pytest.mark.slow
def test_the_smoke_campaign_s_scenarios(fmu_dir, python_fmu, native_fmu):
    from forklift_cosim.orchestration.campaign.runner import prepare
    from forklift_cosim.orchestration.campaign.spec import campaign_file

    _, runs = prepare(campaign_file("smoke"), fmu_dir=fmu_dir, build=False, warn=lambda text: None)
    assert len(runs) == 4
    for run in runs:
        assert_twins(python_fmu, native_fmu, record_plant(run.system, fmu_dir), f"smoke {run.id}")


# --- FMU state ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def loaded_run(fmu_dir) -> PlantRecord:
    """0.5 s of the default cascade with 800 kg on the forks lifted to 1 m, and measurement noise on (the
    state test's two halves each hold 2500 noisy steps of the lift)."""
    system = prepare_system("forklift", stop_time=0.5)
    plant, fork = system.component("plant"), system.component("fork")
    system = system.with_component("plant", inputs={**plant.inputs, "payload_mass": 800.0},
                                   parameters={**plant.parameters, "position_noise_std": 0.01,
                                               "yaw_noise_std": 0.002, "steer_encoder_counts": 4096})
    system = system.with_component("fork", inputs={**fork.inputs, "height_ref": 1.0})
    return record_plant(system, fmu_dir)


def test_a_state_restored_mid_run_gives_the_rest_of_the_run_bit_for_bit(native_fmu, loaded_run):
    steps = loaded_run.steps
    middle = len(steps) // 2 + 1  # odd: the noise's gauss cache holds a value
    plant = PlantFmu(native_fmu, loaded_run)
    try:
        plant.replay(steps[:middle])
        saved = plant.fmu.getFMUstate()
        rest = plant.replay(steps[middle:])
        plant.fmu.setFMUstate(saved)
        assert plant.replay(steps[middle:]) == rest
        serialized = plant.fmu.serializeFMUstate(saved)
        plant.fmu.freeFMUstate(saved)
    finally:
        plant.close()
    assert rest[-1] != rest[0]
    other = PlantFmu(native_fmu, loaded_run, name="other")  # a fresh instance takes the serialized state
    try:
        other.fmu.setFMUstate(other.fmu.deSerializeFMUstate(serialized))
        assert other.replay(steps[middle:]) == rest
    finally:
        other.close()


# --- one table, the same words -----------------------------------------------------------------------
def test_both_declare_the_same_variables(python_fmu, native_fmu):
    def variables(fmu):
        root = _description(fmu)
        rows = []
        for v in root.find("ModelVariables"):
            child = v[0]
            rows.append((dict(v.attrib), child.tag, dict(child.attrib)))
        types = {t.get("name"): ElementTree.tostring(t) for t in root.find("TypeDefinitions")}
        return rows, types, root.find("DefaultExperiment").attrib

    assert variables(native_fmu) == variables(python_fmu)
    cosim = _description(native_fmu).find("CoSimulation")
    assert cosim.get("canGetAndSetFMUstate") == cosim.get("canSerializeFMUstate") == "true"
    assert [f.get("name") for f in cosim.find("SourceFiles")] == [
        "fmu_framework.c", "law_support.c", "plant_model.c", "plant_fmu.c"]


def _failure(fmu: Path, record: PlantRecord, steps=()) -> str:
    with pytest.raises(SimulationError) as failed:
        plant = PlantFmu(fmu, record)
        try:
            plant.replay(steps)
        finally:
            plant.close()
    return str(failed.value)


def _model_message(text: str) -> str:
    """The FMU's own logged line in a SimulationError (the Python FMU's binary adds one of its own)."""
    return text.split("[error] ", 1)[1].split(";")[0]


# within the variables' ranges (the orchestrator checks those), refused by PlantParams.validate
@pytest.mark.parametrize("parameters", [{"cg_empty_x": 2.0}, {"steer_angle0": 1.3}, {"fork_height0": 3.5}])
def test_a_bad_parameter_fails_both_with_the_same_message(python_fmu, native_fmu, loaded_run, parameters):
    record = replace(loaded_run, parameters={**loaded_run.parameters, **parameters})
    python, native = _failure(python_fmu, record), _failure(native_fmu, record)
    assert "is invalid" in native
    assert _model_message(native) == _model_message(python)


def test_a_non_finite_input_fails_both_steps_with_the_same_message(python_fmu, native_fmu, loaded_run):
    steps = list(loaded_run.steps[:50])
    t, h, inputs, outputs = steps[-1]
    steps[-1] = (t, h, [math.nan, *inputs[1:]], outputs)
    python, native = _failure(python_fmu, loaded_run, steps), _failure(native_fmu, loaded_run, steps)
    assert "drive_voltage" in native and "fmi2DoStep returned discard" in native
    assert _model_message(native) == _model_message(python)
