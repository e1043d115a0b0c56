"""Every FMU validates with fmpy, declares truthful capabilities, and runs under fmpy.simulate_fmu."""

from __future__ import annotations

import zipfile
from pathlib import Path
from xml.etree import ElementTree

import pytest

from forklift_cosim.fmus.native_build import NATIVE_BY_NAME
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
        assert "resources/requirements.txt" in archive.namelist() or model in NATIVE_BY_NAME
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
    # 10 steps: fmpy's whole path (instantiate, initialize, step, terminate); 50 cost PathMPPI 0.4 s more
    result = simulate_fmu(str(fmu_dir / f"{model}.fmu"), stop_time=10 * step, output_interval=step)
    assert len(result) == 11


# --- GUID, type checks and error messages (the loader, fmus/loader/fmu_loader.c) -------------------

def _raw_slave(fmu_dir, tmp_path, model, messages, guid=None, logging_on=False):
    """An instantiated FMU2Slave whose raw (unchecked) dll functions return the status."""
    import ctypes

    from fmpy import extract
    from fmpy.fmi2 import (FMU2Slave, calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, free)
    from fmpy.logging import addLoggerProxy

    path = fmu_dir / f"{model}.fmu"
    description = read_model_description(str(path))
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, category, message:
                                              messages.append((status, message.decode())))
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(ctypes.byref(callbacks))
    slave = FMU2Slave(guid=guid or description.guid, unzipDirectory=extract(str(path), str(tmp_path / model)),
                      modelIdentifier=model, instanceName="probe")
    slave.keep_alive = callbacks
    slave.component = slave.dll.fmi2Instantiate(b"probe", 1, (guid or description.guid).encode(),
                                                ("file://" + str(slave.unzipDirectory) + "/resources").encode(),
                                                ctypes.byref(callbacks), 0, 1 if logging_on else 0)
    return slave, {v.name: v for v in description.modelVariables}


def test_the_guid_is_checked_at_instantiation(python_fmu_dir, tmp_path):
    messages = []
    slave, _ = _raw_slave(python_fmu_dir, tmp_path, "PID", messages, guid="{00000000-0000-4000-8000-000000000000}")
    assert not slave.component
    assert any("GUID {00000000-0000-4000-8000-000000000000} does not match" in text for _, text in messages)


def test_the_guid_follows_from_the_content(python_fmu_dir):
    from forklift_cosim.fmus.builder import content_guid

    with zipfile.ZipFile(python_fmu_dir / "PID.fmu") as archive:
        entries = {name: archive.read(name) for name in archive.namelist()}
    guid = read_model_description(str(python_fmu_dir / "PID.fmu")).guid
    entries.pop("resources/forklift_cosim_runtime.txt")  # where this machine's Python is: not content
    assert content_guid(entries) == guid
    changed = dict(entries)
    changed["resources/forklift_cosim/fmus/pid.py"] += b"\n# changed\n"
    assert content_guid(changed) != guid


@pytest.mark.slow
def test_rebuilding_the_same_sources_gives_the_same_fmu(tmp_path):
    import subprocess
    import sys

    for name in ("a", "b"):  # in a fresh process: this one may have imported an FMU's bundled pythonfmu
        subprocess.run([str(Path(sys.executable).with_name("forklift-cosim")), "build", "--out", str(tmp_path / name),
                        "--only", "PID"], check=True, capture_output=True)
    first, second = tmp_path / "a" / "PID.fmu", tmp_path / "b" / "PID.fmu"
    assert read_model_description(str(first)).guid == read_model_description(str(second)).guid
    import re

    # The zig-built win64 and darwin64 binaries are not reproducible: the PE header's time stamp and its
    # CodeView GUID, the Mach-O debug map's build paths and object times differ on every build
    # (docs/native_fmus.md). Every other file is the same, byte for byte; those two are there in both.
    cross = re.compile(r"binaries/(win64|darwin64)/")

    def content(fmu):  # every file, the build time left out
        with zipfile.ZipFile(fmu) as archive:
            entries = {name: archive.read(name) for name in archive.namelist()}
        entries["modelDescription.xml"] = re.sub(rb'generationDateAndTime="[^"]*"', b"",
                                                 entries["modelDescription.xml"])
        return {name: b"" if cross.match(name) else data for name, data in entries.items()}

    assert content(first) == content(second)
    assert "binaries/linux64/PID.so" in content(first)


def test_a_wrongly_typed_value_reference_is_an_error_the_instance_survives(python_fmu_dir, tmp_path):
    import ctypes

    messages = []
    slave, variables = _raw_slave(python_fmu_dir, tmp_path, "PID", messages)
    dll, component = slave.dll, slave.component
    flag_vr = variables["saturated"].valueReference
    vr, value = (ctypes.c_uint * 1)(flag_vr), (ctypes.c_double * 1)()
    assert dll.fmi2SetupExperiment(component, 0, 0.0, 0.0, 0, 0.0) == 0
    assert dll.fmi2GetReal(component, vr, 1, value) == 3  # fmi2Error, not fmi2Fatal
    assert any(f"value reference {flag_vr} is a Boolean, not a Real" in text for _, text in messages)
    assert dll.fmi2EnterInitializationMode(component) == 0
    assert dll.fmi2ExitInitializationMode(component) == 0
    assert dll.fmi2DoStep(component, 0.0, 0.01, 1) == 0  # the instance lives on
    assert dll.fmi2GetReal(component, (ctypes.c_uint * 1)(variables["u"].valueReference), 1, value) == 0
    dll.fmi2Terminate(component)
    dll.fmi2FreeInstance(component)


def test_integers_and_booleans_cross_the_loaders_fast_path_both_ways(python_fmu_dir, fmu_dir, tmp_path):
    import ctypes

    messages = []
    slave, variables = _raw_slave(python_fmu_dir, tmp_path, "PID", messages)
    dll, component = slave.dll, slave.component

    def vr(name):
        return (ctypes.c_uint * 1)(variables[name].valueReference)

    integer, boolean, real = (ctypes.c_int * 1)(), (ctypes.c_int * 1)(), (ctypes.c_double * 1)()
    assert dll.fmi2SetupExperiment(component, 0, 0.0, 0.0, 0, 0.0) == 0
    assert dll.fmi2EnterInitializationMode(component) == 0
    items = [item.name for item in variables["antiwindup"].declaredType.items]
    clamp = (ctypes.c_int * 1)(items.index("clamp") + 1)  # FMI 2.0 Enumeration values count from 1
    assert dll.fmi2SetInteger(component, vr("antiwindup"), 1, clamp) == 0
    assert dll.fmi2GetInteger(component, vr("antiwindup"), 1, integer) == 0 and integer[0] == clamp[0]
    assert dll.fmi2SetReal(component, vr("u_max"), 1, (ctypes.c_double * 1)(1.0)) == 0
    assert dll.fmi2ExitInitializationMode(component) == 0
    for ref, saturated in ((10.0, 1), (0.5, 0), (10.0, 1)):
        assert dll.fmi2SetReal(component, vr("ref"), 1, (ctypes.c_double * 1)(ref)) == 0
        assert dll.fmi2DoStep(component, 0.0, 0.01, 1) == 0
        assert dll.fmi2GetBoolean(component, vr("saturated"), 1, boolean) == 0 and boolean[0] == saturated
        assert dll.fmi2GetReal(component, vr("u"), 1, real) == 0 and real[0] == min(ref, 1.0)
    assert dll.fmi2GetBoolean(component, vr("u"), 1, boolean) == 3  # a Real: fmi2Error, logged
    assert any("is a Real, not a Boolean" in text for _, text in messages)
    dll.fmi2Terminate(component)
    dll.fmi2FreeInstance(component)

    plant, plant_variables = _raw_slave(fmu_dir, tmp_path, "ForkliftPlant", messages)
    stuck = (ctypes.c_uint * 1)(plant_variables["fork_stuck"].valueReference)
    assert plant.dll.fmi2SetupExperiment(plant.component, 0, 0.0, 0.0, 0, 0.0) == 0
    for value in (1, 0, 1):
        assert plant.dll.fmi2SetBoolean(plant.component, stuck, 1, (ctypes.c_int * 1)(value)) == 0
        assert plant.dll.fmi2GetBoolean(plant.component, stuck, 1, boolean) == 0 and boolean[0] == value
    plant.dll.fmi2FreeInstance(plant.component)


def test_a_discarded_step_says_why_with_debug_logging_off(python_fmu_dir, tmp_path):
    import ctypes

    messages = []
    slave, variables = _raw_slave(python_fmu_dir, tmp_path, "PID", messages, logging_on=False)
    dll, component = slave.dll, slave.component
    for call in (dll.fmi2EnterInitializationMode, dll.fmi2ExitInitializationMode):
        assert call(component) == 0
    assert dll.fmi2DoStep(component, 0.0, 0.01, 1) == 0
    kp = (ctypes.c_uint * 1)(variables["kp"].valueReference)
    assert dll.fmi2SetReal(component, kp, 1, (ctypes.c_double * 1)(-1.0)) == 0
    assert dll.fmi2DoStep(component, 0.01, 0.01, 1) == 2  # fmi2Discard
    assert any(status == 3 and "'kp' = -1.0 is invalid" in text for status, text in messages), messages
    dll.fmi2Terminate(component)
    dll.fmi2FreeInstance(component)


def test_a_parameter_refused_at_initialization_is_named_to_a_python_logger(python_fmu_dir, tmp_path):
    # pythonfmu logs while the refusal's exception is still set; under Python 3.13 a Python logger
    # lost the message to a SystemError unless the loader sets the exception aside (fast_path.c).
    import ctypes

    messages = []
    slave, variables = _raw_slave(python_fmu_dir, tmp_path, "PID", messages)  # the Python PID, not its native twin
    dll, component = slave.dll, slave.component
    assert dll.fmi2EnterInitializationMode(component) == 0
    kp = (ctypes.c_uint * 1)(variables["kp"].valueReference)
    assert dll.fmi2SetReal(component, kp, 1, (ctypes.c_double * 1)(-1.0)) == 0
    assert dll.fmi2ExitInitializationMode(component) == 4  # fmi2Fatal: pythonfmu got our exception
    assert any(status == 3 and "'kp' = -1.0 is invalid" in text for status, text in messages), messages
    dll.fmi2FreeInstance(component)


@pytest.mark.parametrize("model", MODELS)
def test_exact_outputs_hold_their_start_and_the_structure_is_declared(fmu_dir, tmp_path, model):
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave

    path = fmu_dir / f"{model}.fmu"
    description = read_model_description(str(path))
    variables = description.modelVariables
    outputs = [v for v in variables if v.causality == "output"]
    structure = {variables.index(u.variable): u for u in description.outputs}
    assert sorted(structure) == sorted(variables.index(v) for v in outputs)
    assert all(u.dependencies == [] for u in description.outputs)  # co-simulation: outputs change in doStep
    calculated = [v for v in outputs if v.initial == "calculated"]
    assert sorted(u.variable.name for u in description.initialUnknowns) == sorted(v.name for v in calculated)
    exact = [v for v in outputs if v.initial == "exact"]
    slave = FMU2Slave(guid=description.guid, unzipDirectory=extract(str(path), str(tmp_path / model)),
                      modelIdentifier=model, instanceName="initial")
    slave.instantiate()
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    getters = {"Real": (slave.getReal, float), "Integer": (slave.getInteger, int),
               "Enumeration": (slave.getInteger, int), "Boolean": (slave.getBoolean, lambda s: s == "true"),
               "String": (slave.getString, lambda s: s.encode())}
    values, starts = {}, {}
    for v in exact:
        get, parse = getters[v.type]
        values[v.name], starts[v.name] = get([v.valueReference])[0], parse(v.start)
    slave.terminate()
    slave.freeInstance()
    assert values == starts
    assert any(v.type == "Boolean" for v in exact) == (model != "ForkliftPlant" and model != "ForkLoop")
    with zipfile.ZipFile(path) as archive:
        root = ElementTree.fromstring(archive.read("modelDescription.xml"))
    assert root.get("version") and root.get("license")
    assert root.get("generationTool").startswith("forklift-cosim ")


@pytest.mark.parametrize("model", MODELS)
def test_model_description_conforms_to_the_fmi2_schema_fmpy_ships(fmu_dir, model):
    """The whole modelDescription.xml (ModelStructure included) against fmpy's FMI 2.0 XSD, with lxml."""
    import fmpy
    from lxml import etree

    schema = etree.XMLSchema(file=str(Path(fmpy.__file__).parent / "schema" / "fmi2" / "fmi2ModelDescription.xsd"))
    with zipfile.ZipFile(fmu_dir / f"{model}.fmu") as archive:
        document = etree.fromstring(archive.read("modelDescription.xml"))
    assert schema.validate(document), [f"line {e.line}: {e.message}" for e in schema.error_log]
    structure = document.find("ModelStructure")
    assert structure.find("Outputs") is not None


@pytest.mark.parametrize("model", MODELS)
def test_enumerations_are_declared_with_their_items(fmu_dir, model):
    """Each Enumeration names a SimpleType whose items are the law's names valued 1..n, its start the
    default's value: what the orchestrator maps a name in TOML, --set or an event to."""
    import importlib

    spec = next(s for s in available_specs() if s.model_name == model)
    table = getattr(importlib.import_module(f"forklift_cosim.fmus.{spec.module}"), model).variables
    declared = {v.name: v for v in table if v.items}
    description = read_model_description(str(fmu_dir / f"{model}.fmu"))
    found = {v.name: v for v in description.modelVariables if v.type == "Enumeration"}
    assert sorted(found) == sorted(declared)
    for name, variable in found.items():
        items = [(item.name, int(item.value)) for item in variable.declaredType.items]
        assert items == list(declared[name].enumeration_items)
        assert int(variable.start) == dict(items)[declared[name].start]
