"""OSP system structure export: DIR/OspSystemStructure.xml and the FMUs beside it, for libcosim.

The file follows the OspSystemStructure.xsd that libcosim 0.11 validates against (version 0.1):
a BaseStepSize (the gcd of the periods), one Simulator per instance with its stepSize (its
period) and InitialValues (parameter values and input start values), and one
VariableConnection per connection, output first. OSP has no Enumeration type and libcosim ignores
FMI Enumerations, so the FMUs are written as copies that declare them as Integers
(ssp.integer_enumerations) and their InitialValues are Integers. libcosim's fixed-step algorithm gives each
simulator the decimation factor stepSize / BaseStepSize, so the system runs multi-rate.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable
from xml.etree import ElementTree as ET

from forklift_cosim.orchestration.interop.ssp import seconds_text, value_text
from forklift_cosim.orchestration.interop.ssp_export import ENUMERATIONS_AS_INTEGERS, plan_export, write_fmu, xml_bytes
from forklift_cosim.orchestration.engine.system import SystemSpec

OSP_NS = "http://opensimulationplatform.com/MSMI/OSPSystemStructure"
OSP_FILE = "OspSystemStructure.xml"


def _sub(parent: ET.Element, tag: str, text: str | None = None, **attributes: str) -> ET.Element:
    element = ET.SubElement(parent, tag, attributes)
    element.text = text
    return element


def export_osp(system: SystemSpec, out_dir: str | Path, *, fmu_dir: Path | None = None,
               warn: Callable[[str], None] = lambda message: None) -> Path:
    """Write out_dir/OspSystemStructure.xml with copies of the FMUs; return the XML file's path."""
    out_dir = Path(out_dir)
    # OSP has no Enumeration type and libcosim ignores FMI Enumerations: the FMU copies declare them as Integers
    plan = plan_export(system, fmu_dir, warn, enumerations=ENUMERATIONS_AS_INTEGERS)
    # ElementTree cannot write a default namespace with unqualified attributes; declared by hand
    root = ET.Element("OspSystemStructure", {"xmlns": OSP_NS, "version": "0.1"})
    _sub(root, "StartTime", "0.0")
    _sub(root, "EndTime", seconds_text(system.stop_time_ns))
    _sub(root, "BaseStepSize", seconds_text(plan.base_step_ns))
    _sub(root, "Algorithm", "fixedStep")
    simulators = _sub(root, "Simulators")
    for component in plan.components:
        simulator = _sub(simulators, "Simulator", name=component.name, source=component.fmu_file,
                         stepSize=seconds_text(component.period_ns))
        if component.values:
            initial_values = _sub(simulator, "InitialValues")
            for variable, fmi_type, value, _ in component.values:
                initial_value = _sub(initial_values, "InitialValue", variable=variable)
                _sub(initial_value, fmi_type, value=value_text(fmi_type, value))
    if system.connections:
        connections = _sub(root, "Connections")
        for connection in system.connections:
            variable_connection = _sub(connections, "VariableConnection")
            _sub(variable_connection, "Variable", simulator=connection.source, name=connection.source_var,
                 causality="output")
            _sub(variable_connection, "Variable", simulator=connection.target, name=connection.target_var,
                 causality="input")
    out_dir.mkdir(parents=True, exist_ok=True)
    for file_name in plan.fmu_sources:
        (out_dir / file_name).write_bytes(write_fmu(plan, file_name))
    target = out_dir / OSP_FILE
    target.write_bytes(xml_bytes(root))
    return target
