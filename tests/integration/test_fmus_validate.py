"""Every FMU validates with fmpy, declares truthful capabilities, and runs under fmpy.simulate_fmu."""

from __future__ import annotations

import zipfile
from xml.etree import ElementTree

import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from forklift_cosim.fmus.builder import available_specs

MODELS = [spec.model_name for spec in available_specs()]


@pytest.mark.parametrize("model", MODELS)
def test_fmu_validates_with_no_problems(fmu_dir, model):
    assert validate_fmu(str(fmu_dir / f"{model}.fmu")) == []


@pytest.mark.parametrize("model", MODELS)
def test_model_description_carries_units_descriptions_and_capabilities(fmu_dir, model):
    with zipfile.ZipFile(fmu_dir / f"{model}.fmu") as archive:
        root = ElementTree.fromstring(archive.read("modelDescription.xml"))
        assert "resources/requirements.txt" in archive.namelist()
    cosim = root.find("CoSimulation").attrib
    assert cosim["needsExecutionTool"] == "false"
    assert cosim["canGetAndSetFMUstate"] == "true"
    assert cosim["canSerializeFMUstate"] == "true"
    assert cosim["canHandleVariableCommunicationStepSize"] == "true"
    units = {u.get("name") for u in root.find("UnitDefinitions")}
    for variable in root.find("ModelVariables"):
        assert variable.get("description"), variable.get("name")
        real = variable.find("Real")
        if real is not None and real.get("unit"):
            assert real.get("unit") in units
    assert float(root.find("DefaultExperiment").get("stepSize")) > 0


@pytest.mark.parametrize("model", MODELS)
def test_runs_under_fmpy_simulate_fmu(fmu_dir, model):
    description = read_model_description(str(fmu_dir / f"{model}.fmu"))
    step = float(description.defaultExperiment.stepSize)
    result = simulate_fmu(str(fmu_dir / f"{model}.fmu"), stop_time=50 * step, output_interval=step)
    assert len(result) == 51
