"""SSP 1.0 export: a system written for other tools (`forklift-cosim export SYSTEM --ssp FILE.ssp`).

`export_ssp` writes:
- SystemStructure.ssd: one ssd:Component per instance with its connectors (kind, type and unit
  from the FMU's model description), the connections, the units, and a DefaultExperiment;
- resources/<Model>.fmu, each FMU once, however many instances use it;
- resources/<instance>.ssv: the instance's parameter values and the start values of its inputs,
  bound with ssd:ParameterBinding (libcosim's ssp_loader applies bindings to parameters and inputs);
  every one is a part of the one parameter set PARAMETER_SET_NAME, which is how Ecos reads bindings:
  it applies none unless told, then all parts of the set named in init(parameter_set=...);
- FMI Enumerations (`enumerations`): as the FMUs declare them, SSP 1.0's ssc:Enumeration connectors
  and ssv:Enumeration item names, for tools that read them (ours, fmpy, OMSimulator); or, for
  libcosim and Ecos, which ignore Enumeration variables (and Ecos refuses an ssv:Enumeration),
  as Integers, in FMU copies whose modelDescription declares them so (`integer_enumerations`);
- the OSP annotations libcosim reads: osp:StepSizeHint (the instance's period) on each component,
  and osp:FixedStepAlgorithm baseStepSize (the gcd of the periods) on the DefaultExperiment.

libcosim parses the SSD with boost property_tree (src/cosim/ssp/ssp_parser.cpp), which matches
element names with their prefixes written out, so the prefixes ssd, ssc, ssv and osp are fixed here.
Times are written so that libcosim's conversion (seconds * 1e9, truncated) gives back our exact
nanoseconds (`seconds_text`).

The OSP export (osp.py) shares the plan (`plan_export`). Reading SSPs: ssp.py.
"""

from __future__ import annotations

import io
import math
import zipfile
from dataclasses import dataclass, replace
from functools import reduce
from pathlib import Path
from typing import Any, Callable, Sequence
from xml.etree import ElementTree as ET

from forklift_cosim.orchestration.engine.system import SystemSpec
from forklift_cosim.orchestration.engine.values import VariableInfo, start_value
from forklift_cosim.orchestration.interop.ssp import (BASE_UNIT_FIELDS, CONNECTOR_KINDS, FMU_TYPE, NS,
                                                      OSP_ANNOTATION, PARAMETER_SET_TYPE, SSD_NAME, VALUE_TYPES,
                                                      VENDOR_ANNOTATION, qualified, seconds_text, value_text,
                                                      value_type)

# Every component's .ssv is one part of this parameter set: Ecos applies the bindings only as a named
# set, through init(parameter_set=PARAMETER_SET_NAME), and collects it from all components by name.
PARAMETER_SET_NAME = "initialValues"
# How an export writes FMI Enumerations (`export --enumerations`): as the FMUs declare them (SSP 1.0
# ssc:Enumeration connectors, ssv:Enumeration item names), or as Integers in FMU copies that declare
# them so, for the tools that ignore Enumerations (libcosim, Ecos).
ENUMERATIONS_AS_NAMES = "names"
ENUMERATIONS_AS_INTEGERS = "integers"
ENUMERATION_MODES = (ENUMERATIONS_AS_NAMES, ENUMERATIONS_AS_INTEGERS)



@dataclass(frozen=True)
class ExportedComponent:
    """One instance resolved against its FMU: what SSP and OSP files say about it."""

    name: str
    period_ns: int
    fmu_file: str  # file name of its FMU in the export, e.g. "PID.fmu"
    variables: dict  # name -> simulators.VariableInfo, in model description order
    values: tuple[tuple[str, str, Any, tuple], ...]  # (variable, FMI type, value, items): parameters, then inputs


@dataclass(frozen=True)
class ExportPlan:
    """A system checked against its FMUs, ready to be written as SSP or OSP."""

    system: SystemSpec
    components: tuple[ExportedComponent, ...]
    fmu_sources: dict[str, Path]  # file name in the export -> FMU file
    unit_definitions: dict[str, Any]  # unit name -> fmpy Unit, from all the FMUs
    base_step_ns: int
    retyped: frozenset[str] = frozenset()  # file names of the FMUs written as `integer_enumerations` copies


def plan_export(system: SystemSpec, fmu_dir: Path | None = None,
                warn: Callable[[str], None] = lambda message: None, *,
                enumerations: str = ENUMERATIONS_AS_NAMES) -> ExportPlan:
    """Check the system against its FMUs exactly as `run` does, and collect what the files need.

    enumerations: ENUMERATIONS_AS_NAMES keeps each FMI Enumeration as the FMU declares it;
    ENUMERATIONS_AS_INTEGERS plans FMU copies that declare them as Integers (`integer_enumerations`).
    """
    if enumerations not in ENUMERATION_MODES:
        raise ValueError(f"enumerations must be one of {', '.join(ENUMERATION_MODES)}, got {enumerations!r}")
    as_integers = enumerations == ENUMERATIONS_AS_INTEGERS
    from forklift_cosim.orchestration.engine.execution import Execution
    from forklift_cosim.orchestration.engine.simulators import FmiSimulator

    execution = Execution(system, fmu_dir=fmu_dir, warn=warn)
    if system.events:
        warn(f"{system.source}: {len(system.events)} scenario event(s) have no SSP/OSP form; they are kept in "
             f"the '{VENDOR_ANNOTATION}' annotation, which other tools ignore")
    for component in system.components:
        if component.delay:
            warn(f"{system.source}: components.{component.name}.delay (one-sample computational delay) has no "
                 f"SSP/OSP form; it is kept in the '{VENDOR_ANNOTATION}' annotation, which other tools ignore")
    fmu_files: dict[Path, str] = {}
    components: list[ExportedComponent] = []
    units: dict[str, Any] = {}  # unit name -> fmpy's unit definition
    retyped: set[str] = set()
    for component in system.components:
        simulator = execution.simulators[component.name]
        if not isinstance(simulator, FmiSimulator):
            raise TypeError(f"{component.name}: an export needs FMU files, not a {type(simulator).__name__}")
        archive = simulator.archive
        if archive.path not in fmu_files:
            fmu_files[archive.path] = _unique_file_name(archive.path.name, set(fmu_files.values()))
        for unit in archive.description.unitDefinitions:
            units.setdefault(unit.name, unit)
        values = []
        for name, value in execution.parameters[component.name].items():
            info = simulator.variables[name]
            if info.type == "Enumeration" and not as_integers:
                # libcosim and Ecos ignore FMI Enumerations and refuse a value for one: the FMU's own
                # start needs none; any other value is written, with a warning.
                if value == start_value(info):
                    continue
                warn(f"{system.source}: {component.name}.{name} = {dict((v, n) for n, v in info.items)[value]!r} "
                     "is an FMI Enumeration, which libcosim and Ecos ignore: this export runs in other SSP tools; "
                     f"for libcosim and Ecos export with --enumerations {ENUMERATIONS_AS_INTEGERS}")
            values.append((name, info.type, value, info.items))
        values += [(name, simulator.variables[name].type, value, simulator.variables[name].items)
                   for name, value in execution.input_starts[component.name].items()]
        variables = dict(simulator.variables)
        if as_integers and any(v.type == "Enumeration" for v in variables.values()):
            retyped.add(fmu_files[archive.path])
            variables = {name: _as_integer(info) for name, info in variables.items()}
            values = [(name, "Integer" if fmi_type == "Enumeration" else fmi_type, value, items)
                      for name, fmi_type, value, items in values]
        components.append(ExportedComponent(component.name, component.period_ns, fmu_files[archive.path],
                                            variables, tuple(values)))
    return ExportPlan(system, tuple(components), {name: path for path, name in fmu_files.items()}, units,
                      reduce(math.gcd, (c.period_ns for c in components)), frozenset(retyped))


def _as_integer(info: VariableInfo) -> VariableInfo:
    """An Enumeration's VariableInfo as the Integer an `integer_enumerations` FMU copy declares."""
    if info.type != "Enumeration":
        return info
    return replace(info, type="Integer", declared_type="")


def integer_enumerations(fmu: Path) -> bytes:
    """A copy of an FMU whose modelDescription declares each Enumeration variable as an Integer.

    For tools that ignore FMI Enumerations (libcosim, Ecos): FMI 2.0 sets and gets both through
    fmi2SetInteger/fmi2GetInteger with the same value reference, so the binary is untouched; the
    Integer keeps the start, gets the items' range as min and max, and its description lists the
    items ("1 = kinematic, 2 = dynamic"). Variable order (ModelStructure's indices) is kept.
    """
    with zipfile.ZipFile(fmu) as source:
        description = ET.fromstring(source.read("modelDescription.xml"))
        items_of = {simple.get("name"): [(item.get("name"), int(item.get("value", "")))
                                         for item in simple.iterfind("Enumeration/Item")]
                    for simple in description.iterfind("TypeDefinitions/SimpleType")}
        for variable in description.iterfind("ModelVariables/ScalarVariable"):
            typed = variable.find("Enumeration")
            if typed is None:
                continue
            items = items_of.get(typed.get("declaredType"), [])
            attributes = {key: text for key in ("start", "min", "max") if (text := typed.get(key)) is not None}
            if items:
                attributes.setdefault("min", str(min(value for _, value in items)))
                attributes.setdefault("max", str(max(value for _, value in items)))
                listed = ", ".join(f"{value} = {name}" for name, value in items)
                variable.set("description", f"{variable.get('description') or variable.get('name')} ({listed})")
            replacement = ET.Element("Integer", attributes)
            replacement.tail = typed.tail
            variable[list(variable).index(typed)] = replacement
        buffer = io.BytesIO()
        with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as copy:
            for entry in source.infolist():
                data = source.read(entry)
                if entry.filename == "modelDescription.xml":
                    data = ET.tostring(description, encoding="UTF-8", xml_declaration=True)
                copy.writestr(entry, data, compress_type=zipfile.ZIP_DEFLATED)
    return buffer.getvalue()


def write_fmu(plan: ExportPlan, file_name: str) -> bytes:
    """The bytes of an FMU of the export: its file as built, or its Integer-enumerations copy."""
    path = plan.fmu_sources[file_name]
    return integer_enumerations(path) if file_name in plan.retyped else path.read_bytes()


def enumeration_name(component: ExportedComponent, variable: VariableInfo) -> str:
    """An Enumeration type's name in the SSD: its FMU's file and declaredType (or the variable)."""
    return f"{Path(component.fmu_file).stem}.{variable.declared_type or variable.name}"


def _unique_file_name(name: str, taken: set[str]) -> str:
    stem, suffix, n = Path(name).stem, Path(name).suffix, 2
    candidate = name
    while candidate in taken:
        candidate, n = f"{stem}_{n}{suffix}", n + 1
    return candidate


def _sub(parent: ET.Element, prefixed: str, **attributes: str | None) -> ET.Element:
    """A new child element; attributes that are None or empty are left out."""
    return ET.SubElement(parent, qualified(prefixed), {k: v for k, v in attributes.items() if v not in (None, "")})


def _annotation(parent: ET.Element, kind: str) -> ET.Element:
    """A new ssc:Annotation of `kind` in the parent's ssd:Annotations (made once, as its last child)."""
    annotations = parent.find("ssd:Annotations", NS)
    if annotations is None:
        annotations = _sub(parent, "ssd:Annotations")
    return _sub(annotations, "ssc:Annotation", type=kind)


def _osp_annotation(parent: ET.Element) -> ET.Element:
    return _annotation(parent, OSP_ANNOTATION)


def _parameter_set(name: str, values: Sequence[tuple[str, str, Any, tuple]]) -> ET.Element:
    parameter_set = ET.Element(qualified("ssv:ParameterSet"), {"version": "1.0", "name": name})
    parameters = _sub(parameter_set, "ssv:Parameters")
    for variable, fmi_type, value, items in values:
        parameter = _sub(parameters, "ssv:Parameter", name=variable)
        if fmi_type == "Enumeration":  # SSP 1.0: an ssv:Enumeration value is the item's name
            value = next((n for n, v in items if v == value), value)
        ET.SubElement(parameter, qualified(f"ssv:{fmi_type}"), {"value": value_text(fmi_type, value)})
    return parameter_set


def xml_bytes(root: ET.Element) -> bytes:
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def system_structure(plan: ExportPlan) -> ET.Element:
    """The SystemStructure.ssd of a plan (parameter sets referenced as resources/<instance>.ssv)."""
    system = plan.system
    root = ET.Element(qualified("ssd:SystemStructureDescription"),
                      {"version": "1.0", "name": system.name, "generationTool": "forklift-cosim"})
    ssd_system = _sub(root, "ssd:System", name=system.name, description=f"exported from {system.source}")
    elements = _sub(ssd_system, "ssd:Elements")
    enumerations: dict[str, tuple[tuple[str, int], ...]] = {}
    for component in plan.components:
        element = _sub(elements, "ssd:Component", name=component.name, type=FMU_TYPE,
                       source=f"resources/{component.fmu_file}")
        connectors = _sub(element, "ssd:Connectors")
        # libcosim aborts on an Enumeration connector ("Don't know how to handle Enumeration type"): one is
        # written only for an Enumeration the system connects or gives a value.
        used = {v[0] for v in component.values} | {c.source_var for c in plan.system.connections
                                                    if c.source == component.name} | \
            {c.target_var for c in plan.system.connections if c.target == component.name}
        for variable in component.variables.values():
            if variable.type == "Enumeration" and variable.name not in used:
                continue
            if variable.causality in CONNECTOR_KINDS and variable.type in VALUE_TYPES:
                connector = _sub(connectors, "ssd:Connector", name=variable.name, kind=variable.causality,
                                 description=variable.description)
                if variable.type == "Enumeration":  # references the root's ssd:Enumerations
                    name = enumeration_name(component, variable)
                    enumerations[name] = variable.items
                    _sub(connector, "ssc:Enumeration", name=name)
                else:
                    _sub(connector, f"ssc:{variable.type}", unit=variable.unit if variable.type == "Real" else None)
        if component.values:
            bindings = _sub(element, "ssd:ParameterBindings")
            _sub(bindings, "ssd:ParameterBinding", type=PARAMETER_SET_TYPE, source=f"resources/{component.name}.ssv")
        _sub(_osp_annotation(element), "osp:StepSizeHint", value=seconds_text(component.period_ns))
        spec = system.component(component.name)
        if spec.role or spec.delay or spec.record_every is not None:
            _sub(_annotation(element, VENDOR_ANNOTATION), "fcs:Component", role=spec.role,
                 delay="true" if spec.delay else None,
                 recordEvery=None if spec.record_every is None else str(spec.record_every))
    if system.connections:
        connections = _sub(ssd_system, "ssd:Connections")
        for connection in system.connections:
            _sub(connections, "ssd:Connection", startElement=connection.source, startConnector=connection.source_var,
                 endElement=connection.target, endConnector=connection.target_var)
    # one element per ssc:Annotation (SSP 1.0): fcs:System holds the recording settings and the events
    vendor = _sub(_annotation(ssd_system, VENDOR_ANNOTATION), "fcs:System", algorithm=system.algorithm,
                  order=" ".join(system.order) if system.order else None)
    if system.recording:
        _sub(vendor, "fcs:Recording", **{key: repr(float(value)) for key, value in system.recording.items()})
    for event in system.events:
        _sub(vendor, "fcs:Event", time=seconds_text(event.time_ns), action=event.action, target=event.target,
             type=None if event.value is None else value_type(event.value),
             value=None if event.value is None else value_text(value_type(event.value), event.value),
             duration=seconds_text(event.duration_ns) if event.duration_ns else None)
    if enumerations:
        defined = _sub(root, "ssd:Enumerations")
        for name, items in enumerations.items():
            enumeration = _sub(defined, "ssc:Enumeration", name=name)
            for item, value in items:
                _sub(enumeration, "ssc:Item", name=item, value=str(value))
    used_units = {v.unit for c in plan.components for v in c.variables.values() if v.unit}
    if used_units & set(plan.unit_definitions):
        units = _sub(root, "ssd:Units")
        for name in sorted(used_units & set(plan.unit_definitions)):
            unit = _sub(units, "ssc:Unit", name=name)
            base = plan.unit_definitions[name].baseUnit
            exponents = {f: str(getattr(base, f)) for f in BASE_UNIT_FIELDS if base is not None and getattr(base, f)}
            if base is not None and base.factor != 1.0:
                exponents["factor"] = repr(float(base.factor))
            if base is not None and base.offset != 0.0:
                exponents["offset"] = repr(float(base.offset))
            _sub(unit, "ssc:BaseUnit", **exponents)
    experiment = _sub(root, "ssd:DefaultExperiment", startTime="0.0", stopTime=seconds_text(system.stop_time_ns))
    algorithm = _sub(_osp_annotation(experiment), "osp:Algorithm")
    _sub(algorithm, "osp:FixedStepAlgorithm", baseStepSize=seconds_text(plan.base_step_ns))
    return root


def export_ssp(system: SystemSpec, out: str | Path, *, fmu_dir: Path | None = None,
               warn: Callable[[str], None] = lambda message: None,
               enumerations: str = ENUMERATIONS_AS_NAMES) -> Path:
    """Write `system` as an SSP 1.0 archive at `out`; return its path.

    enumerations: ENUMERATIONS_AS_INTEGERS for libcosim and Ecos (see `integer_enumerations`).
    """
    out = Path(out)
    plan = plan_export(system, fmu_dir, warn, enumerations=enumerations)
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(out.name + ".partial")
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr(SSD_NAME, xml_bytes(system_structure(plan)))
        for component in plan.components:
            if component.values:
                archive.writestr(f"resources/{component.name}.ssv",
                                 xml_bytes(_parameter_set(PARAMETER_SET_NAME, component.values)))
        for file_name in plan.fmu_sources:
            archive.writestr(f"resources/{file_name}", write_fmu(plan, file_name),
                             compress_type=zipfile.ZIP_STORED)  # already a zip
    partial.replace(out)
    return out
