"""SSP 1.0 archives: a system written for other tools, and SSPs (ours or anyone's) read as systems.

Export (`export_ssp`, command `forklift-cosim export SYSTEM --ssp FILE.ssp`) writes:
- SystemStructure.ssd: one ssd:Component per instance with its connectors (kind, type and unit
  from the FMU's model description), the connections, the units, and a DefaultExperiment;
- resources/<Model>.fmu, each FMU once, however many instances use it;
- resources/<instance>.ssv: the instance's parameter values and the start values of its inputs,
  bound with ssd:ParameterBinding (libcosim's ssp_loader applies bindings to parameters and inputs);
- the OSP annotations libcosim reads: osp:StepSizeHint (the instance's period) on each component,
  and osp:FixedStepAlgorithm baseStepSize (the gcd of the periods) on the DefaultExperiment.

libcosim parses the SSD with boost property_tree (src/cosim/ssp/ssp_parser.cpp), which matches
element names with their prefixes written out, so the prefixes ssd, ssc, ssv and osp are fixed here.
Times are written so that libcosim's conversion (seconds * 1e9, truncated) gives back our exact
nanoseconds (`seconds_text`).

Import (`load_ssp`, used by the application's `load_system`, forklift/app.py, for .ssp paths) reads an SSP 1.0 archive, with or without
OSP annotations, into a SystemSpec whose components point at the FMUs extracted from the archive.
A component's period is its osp:StepSizeHint, else the `step` given (`run --step`), else the
osp:FixedStepAlgorithm baseStepSize (libcosim's period for a component without a hint), else the
FMU's DefaultExperiment stepSize.
"""

from __future__ import annotations

import math
import re
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from functools import reduce
from pathlib import Path, PurePosixPath
from typing import Any, Callable, Sequence
from urllib.parse import unquote, urlparse
from xml.etree import ElementTree as ET

from forklift_cosim.orchestration.engine.system import (ALGORITHMS, MAX_SECONDS, NS_PER_S, BadInput, ComponentSpec,
                                                 Connection, SystemSpec, check_name, parse_event, suggest)

from forklift_cosim.orchestration.engine.values import start_value

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "fcs": "urn:forklift-cosim:ssp-annotations:1",
}
OSP_ANNOTATION = "com.opensimulationplatform"
# Our vendor annotation carries what the system format means and SSP 1.0 has no element for:
# a component's role, computational delay and recording decimation; the system's algorithm, step
# order, scenario events and recording settings. Other tools ignore it (SSP 1.0 §"Annotations").
VENDOR_ANNOTATION = "forklift-cosim"
FMU_TYPE = "application/x-fmu-sharedlibrary"
PARAMETER_SET_TYPE = "application/x-ssp-parameter-set"
SSD_NAME = "SystemStructure.ssd"
CONNECTOR_KINDS = ("input", "output", "parameter", "calculatedParameter")
VALUE_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")
BASE_UNIT_FIELDS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)


def _q(prefixed: str) -> str:
    """'ssd:Component' -> '{http://...}Component' (ElementTree's qualified name)."""
    prefix, local = prefixed.split(":")
    return f"{{{NS[prefix]}}}{local}"


# --- values and times as text -------------------------------------------------------------------------


def seconds_text(ns: int) -> str:
    """Seconds as the shortest decimal text that both readers turn back into exactly `ns`.

    Ours rounds seconds * 1e9; libcosim truncates it (std::chrono::duration_cast), so 0.0003 s
    would be 299999 ns there. Then the next double up is written instead.
    """
    seconds = ns / NS_PER_S
    for _ in range(4):
        if int(seconds * NS_PER_S) == ns and round(seconds * NS_PER_S) == ns:
            return repr(seconds)
        seconds = math.nextafter(seconds, math.inf)
    raise ValueError(f"{ns} ns has no decimal text in seconds that reads back exactly")


def value_text(fmi_type: str, value: Any) -> str:
    """A typed value as xs:double / xs:int / xs:boolean / string text."""
    if fmi_type == "Real":
        value = float(value)
        if math.isnan(value):
            return "NaN"
        return repr(value) if math.isfinite(value) else ("INF" if value > 0 else "-INF")
    if fmi_type == "Boolean":
        return "true" if value else "false"
    return str(value)


def _value_type(value: Any) -> str:
    """The FMI type a scenario event's value is written with."""
    if isinstance(value, bool):
        return "Boolean"
    if isinstance(value, int):
        return "Integer"
    return "String" if isinstance(value, str) else "Real"


def parse_value(fmi_type: str, text: str | None, where: str) -> Any:
    """ssv/OSP value text as a Python value of the FMI type; a malformed one is a BadInput."""
    if text is None:
        raise BadInput(f"{where}: missing 'value'")
    try:
        if fmi_type == "Real":
            return float({"INF": "inf", "-INF": "-inf"}.get(text.strip(), text))
        if fmi_type == "Integer":
            return int(text)
    except ValueError:
        raise BadInput(f"{where}: '{text}' is not a valid {fmi_type}") from None
    if fmi_type == "Boolean":
        if text.strip() not in ("true", "false", "1", "0"):
            raise BadInput(f"{where}: '{text}' is not a valid Boolean (true, false, 1 or 0)")
        return text.strip() in ("true", "1")
    return text


# --- export -------------------------------------------------------------------------------------------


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


def plan_export(system: SystemSpec, fmu_dir: Path | None = None,
                warn: Callable[[str], None] = lambda message: None) -> ExportPlan:
    """Check the system against its FMUs exactly as `run` does, and collect what the files need."""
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
            if info.type == "Enumeration":
                # libcosim ignores FMI Enumerations (libcosim issue #246) and refuses a value for one: the
                # FMU's own start needs none; any other value is written, with a warning.
                if value == start_value(info):
                    continue
                warn(f"{system.source}: {component.name}.{name} = {dict((v, n) for n, v in info.items)[value]!r} "
                     "is an FMI Enumeration, which libcosim ignores: a system file that sets one to other than "
                     "its default runs in other SSP/OSP tools, not in libcosim")
            values.append((name, info.type, value, info.items))
        values += [(name, simulator.variables[name].type, value, simulator.variables[name].items)
                   for name, value in execution.input_starts[component.name].items()]
        components.append(ExportedComponent(component.name, component.period_ns, fmu_files[archive.path],
                                            dict(simulator.variables), tuple(values)))
    return ExportPlan(system, tuple(components), {name: path for path, name in fmu_files.items()}, units,
                      reduce(math.gcd, (c.period_ns for c in components)))


def enumeration_name(component: ExportedComponent, variable) -> str:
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
    return ET.SubElement(parent, _q(prefixed), {k: v for k, v in attributes.items() if v not in (None, "")})


def _annotation(parent: ET.Element, kind: str) -> ET.Element:
    """A new ssc:Annotation of `kind` in the parent's ssd:Annotations (made once, as its last child)."""
    annotations = parent.find("ssd:Annotations", NS)
    if annotations is None:
        annotations = _sub(parent, "ssd:Annotations")
    return _sub(annotations, "ssc:Annotation", type=kind)


def _osp_annotation(parent: ET.Element) -> ET.Element:
    return _annotation(parent, OSP_ANNOTATION)


def _parameter_set(name: str, values: Sequence[tuple[str, str, Any, tuple]]) -> ET.Element:
    parameter_set = ET.Element(_q("ssv:ParameterSet"), {"version": "1.0", "name": name})
    parameters = _sub(parameter_set, "ssv:Parameters")
    for variable, fmi_type, value, items in values:
        parameter = _sub(parameters, "ssv:Parameter", name=variable)
        if fmi_type == "Enumeration":  # SSP 1.0: an ssv:Enumeration value is the item's name
            value = next((n for n, v in items if v == value), value)
        ET.SubElement(parameter, _q(f"ssv:{fmi_type}"), {"value": value_text(fmi_type, value)})
    return parameter_set


def xml_bytes(root: ET.Element) -> bytes:
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def system_structure(plan: ExportPlan) -> ET.Element:
    """The SystemStructure.ssd of a plan (parameter sets referenced as resources/<instance>.ssv)."""
    system = plan.system
    root = ET.Element(_q("ssd:SystemStructureDescription"),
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
             type=None if event.value is None else _value_type(event.value),
             value=None if event.value is None else value_text(_value_type(event.value), event.value),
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
               warn: Callable[[str], None] = lambda message: None) -> Path:
    """Write `system` as an SSP 1.0 archive at `out`; return its path."""
    out = Path(out)
    plan = plan_export(system, fmu_dir, warn)
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(out.name + ".partial")
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr(SSD_NAME, xml_bytes(system_structure(plan)))
        for component in plan.components:
            if component.values:
                archive.writestr(f"resources/{component.name}.ssv",
                                 xml_bytes(_parameter_set(component.name, component.values)))
        for file_name, path in plan.fmu_sources.items():
            archive.write(path, f"resources/{file_name}", compress_type=zipfile.ZIP_STORED)  # already a zip
    partial.replace(out)
    return out


# --- import -------------------------------------------------------------------------------------------

_extracted: dict[tuple[str, int, int], Path] = {}


def _extract(path: Path) -> Path:
    """Unzip an SSP once per process into a temporary directory removed when the process exits.

    Every entry must stay inside the archive: absolute names and '..' are refused.
    """
    stat = path.stat()
    key = (str(path.resolve()), stat.st_size, stat.st_mtime_ns)
    if key in _extracted and _extracted[key].exists():
        return _extracted[key]
    if not zipfile.is_zipfile(path):
        raise BadInput(f"{path}: not an SSP archive (not a zip file)")
    try:
        with zipfile.ZipFile(path) as archive:
            for name in archive.namelist():
                parts = PurePosixPath(name.replace("\\", "/")).parts
                if name.startswith(("/", "\\")) or re.match(r"^[A-Za-z]:", name) or ".." in parts:
                    raise BadInput(f"{path}: archive entry '{name}' points outside the archive; refusing to "
                                   f"extract it")
            if SSD_NAME not in archive.namelist():
                raise BadInput(f"{path}: no {SSD_NAME} at the top of the archive")
            directory = Path(tempfile.mkdtemp(prefix="fcs_ssp_"))
            _remove_at_exit(directory)
            archive.extractall(directory)
    except zipfile.BadZipFile as error:
        raise BadInput(f"{path}: corrupt SSP archive: {error}") from None
    _extracted[key] = directory
    return directory


def _remove_at_exit(directory: Path) -> None:
    # multiprocessing's finalizers run at a normal exit (through atexit) and also when a worker
    # process ends with os._exit, where atexit handlers do not run; a forked child drops its
    # parent's finalizers, so each process removes only what it extracted.
    from multiprocessing import util

    util.Finalize(None, shutil.rmtree, args=(str(directory),), kwargs={"ignore_errors": True}, exitpriority=0)


def _inside(root: Path, base: Path, uri: str, where: str) -> Path:
    """A relative URI in the archive, resolved against `base`, confined to `root`."""
    parsed = urlparse(uri)
    if parsed.scheme or parsed.netloc or uri.startswith(("/", "\\")):
        raise BadInput(f"{where}: '{uri}' is not a relative reference inside the archive (only those are "
                       f"supported)")
    target = (base / unquote(parsed.path)).resolve()
    if not target.is_relative_to(root.resolve()):
        raise BadInput(f"{where}: '{uri}' points outside the archive")
    if not target.is_file():
        raise BadInput(f"{where}: '{uri}' is not in the archive")
    return target


def _parse_xml(path: Path, where: str) -> ET.Element:
    try:
        return ET.parse(path).getroot()
    except ET.ParseError as error:
        raise BadInput(f"{where}: not well-formed XML: {error}") from None


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _osp_annotations(element: ET.Element) -> list[ET.Element]:
    """The children of an element's OSP annotations (ssd:Annotations/ssc:Annotation type=...)."""
    found: list[ET.Element] = []
    for annotation in element.findall("ssd:Annotations/ssc:Annotation", NS):
        if annotation.get("type") == OSP_ANNOTATION:
            found.extend(annotation)
    return found


def _seconds(text: str | None, where: str) -> float:
    try:
        seconds = float(text)  # type: ignore[arg-type]  # None (attribute absent) raises TypeError: caught
    except (TypeError, ValueError):
        raise BadInput(f"{where}: '{text}' is not a time in seconds") from None
    if not math.isfinite(seconds):
        raise BadInput(f"{where}: '{text}' is not a finite time")
    if abs(seconds) > MAX_SECONDS:
        raise BadInput(f"{where}: {text} s is longer than the longest time a run can name, {MAX_SECONDS:g} s")
    return seconds


def _duration_ns(text: str | None, where: str) -> int:
    """A time > 0 in seconds (text) as whole nanoseconds."""
    seconds = _seconds(text, where)
    if seconds <= 0:
        raise BadInput(f"{where}: must be a time > 0 s, got {text}")
    ns = round(seconds * NS_PER_S)
    if abs(ns - seconds * NS_PER_S) > 1e-3:
        raise BadInput(f"{where}: {text} s is not a whole number of nanoseconds")
    return ns


def _parameter_values(parameter_set: ET.Element, prefix: str, where: str) -> list[tuple[str, str, Any, str]]:
    """(name, FMI type, value, where) for each ssv:Parameter of an ssv:ParameterSet."""
    if parameter_set.tag != _q("ssv:ParameterSet"):
        raise BadInput(f"{where}: expected an ssv:ParameterSet, found <{_local(parameter_set.tag)}>")
    values = []
    for i, parameter in enumerate(parameter_set.findall("ssv:Parameters/ssv:Parameter", NS)):
        name = parameter.get("name")
        here = f"{where}: ssv:Parameter[{i}] '{name}'"
        if not name:
            raise BadInput(f"{where}: ssv:Parameter[{i}] has no name")
        if prefix:
            if not name.startswith(prefix):
                continue  # SSP 1.0: names without the binding's prefix are not for this component
            name = name[len(prefix):]
        typed = [child for child in parameter if _local(child.tag) != "Annotations"]
        if len(typed) != 1 or _local(typed[0].tag) not in VALUE_TYPES:
            kinds = ", ".join(_local(c.tag) for c in typed) or "none"
            raise BadInput(f"{here}: needs one of ssv:Real, ssv:Integer, ssv:Boolean or ssv:String (found {kinds})")
        fmi_type = _local(typed[0].tag)
        values.append((name, fmi_type, parse_value(fmi_type, typed[0].get("value"), here), here))
    return values


def _bindings(element: ET.Element, root: Path, ssd_dir: Path, where: str) -> list[tuple[str, str, Any, str]]:
    """All parameter values bound to a component, in document order (later ones take priority)."""
    values = []
    if element.find("ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterMapping", NS) is not None:
        raise BadInput(f"{where}: ssd:ParameterMapping is not supported; name the FMU variables in the parameter set")
    for i, binding in enumerate(element.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS)):
        here = f"{where}: ssd:ParameterBinding[{i}]"
        kind = binding.get("type", PARAMETER_SET_TYPE)
        if kind != PARAMETER_SET_TYPE:
            raise BadInput(f"{here}: type '{kind}' is not supported (only {PARAMETER_SET_TYPE})")
        if binding.get("sourceBase", "SSD") != "SSD":
            raise BadInput(f"{here}: sourceBase='{binding.get('sourceBase')}' is not supported (only SSD)")
        source = binding.get("source")
        if source:
            path = _inside(root, ssd_dir, source, f"{here} source")
            parameter_set, here = _parse_xml(path, f"{here} '{source}'"), f"{here} '{source}'"
        else:
            inline = binding.find("ssd:ParameterValues", NS)
            if inline is None or len(inline) != 1:
                raise BadInput(f"{here}: needs a source or one inline ssd:ParameterValues/ssv:ParameterSet")
            parameter_set = inline[0]
        values += _parameter_values(parameter_set, binding.get("prefix", ""), here)
    return values


def load_ssp(path: str | Path, step: float | None = None) -> SystemSpec:
    """Read an SSP 1.0 archive as a system; its FMUs are extracted for the life of the process.

    `step` [s] is the period of every component the SSP gives no osp:StepSizeHint.
    """
    from forklift_cosim.orchestration.engine.simulators import FmuArchive

    path = Path(path)
    if path.is_dir():
        raise BadInput(f"{path}: is a directory, not an SSP archive")
    if not path.is_file():
        raise BadInput(f"{path}: no such file")
    step_ns = None if step is None else _duration_ns(str(step), "--step")
    root_dir = _extract(path)
    ssd_path = root_dir / SSD_NAME
    root = _parse_xml(ssd_path, f"{path}: {SSD_NAME}")
    if root.tag != _q("ssd:SystemStructureDescription"):
        raise BadInput(f"{path}: {SSD_NAME} is not an SSP 1.0 system structure (root <{root.tag}>)")
    system = root.find("ssd:System", NS)
    if system is None:
        raise BadInput(f"{path}: {SSD_NAME} has no ssd:System")

    experiment = root.find("ssd:DefaultExperiment", NS)
    base_step_ns = None
    stop_time_ns = SystemSpec.stop_time_ns  # the default unless the SSP gives one
    if experiment is not None:
        where = f"{path}: ssd:DefaultExperiment"
        if experiment.get("startTime") not in (None, "") and _seconds(experiment.get("startTime"),
                                                                       f"{where} startTime") != 0:
            raise BadInput(f"{where}: startTime={experiment.get('startTime')}; runs start at 0 s")
        if experiment.get("stopTime"):
            stop_time_ns = _duration_ns(experiment.get("stopTime"), f"{where} stopTime")
        for annotation in _osp_annotations(experiment):
            for fixed in annotation:
                if _local(fixed.tag) != "FixedStepAlgorithm":
                    raise BadInput(f"{where}: osp algorithm '{_local(fixed.tag)}' is not supported "
                                   f"(only FixedStepAlgorithm)")
                base_step_ns = _duration_ns(fixed.get("baseStepSize"), f"{where} osp:FixedStepAlgorithm baseStepSize")

    components: list[ComponentSpec] = []
    for i, element in enumerate(system.findall("ssd:Elements/*", NS)):
        kind = _local(element.tag)
        name = element.get("name")
        where = f"{path}: ssd:{kind}[{i}] '{name}'"
        if kind != "Component":
            raise BadInput(f"{where}: nested systems and signal dictionaries are not supported; "
                           f"flatten the system into FMU components")
        if not name:
            raise BadInput(f"{path}: ssd:Component[{i}] has no name")
        if name in (c.name for c in components):
            raise BadInput(f"{where}: a second component with this name")
        if element.get("type", FMU_TYPE) != FMU_TYPE:
            raise BadInput(f"{where}: type '{element.get('type')}' is not supported (only FMUs, {FMU_TYPE})")
        fmu_path = _inside(root_dir, ssd_path.parent, element.get("source") or "", f"{where} source")
        try:
            fmu = FmuArchive.open(fmu_path)
        except BadInput as error:  # named as the archive's entry, not by the temp folder it was unpacked to
            raise BadInput(str(error).replace(str(fmu_path.resolve()), f"{where} source '{element.get('source')}'")
                           .replace(str(fmu_path), f"{where} source '{element.get('source')}'")) from None
        parameters: dict[str, Any] = {}
        inputs: dict[str, float] = {}
        for variable, fmi_type, value, here in _bindings(element, root_dir, ssd_path.parent, where):
            info = fmu.variables.get(variable)
            if info is None:
                raise BadInput(f"{here}: {name} ({fmu.description.modelName}) has no variable '{variable}'"
                               f"{suggest(variable, fmu.variables)}")
            if info.type != fmi_type:
                raise BadInput(f"{here}: {name}.{variable} is a {info.type}, the parameter set gives a {fmi_type}")
            if info.causality == "parameter":
                parameters[variable] = value
            elif info.causality == "input":
                inputs[variable] = value
            else:
                raise BadInput(f"{here}: {name}.{variable} is {'an' if info.type[0] in 'AEIOU' else 'a'} "
                               f"{info.type} {info.causality}; parameter sets can set parameters and inputs")
        check_name(name, f"{path}: ssd:Component name")
        ours = _vendor(element, "Component")
        record_text = ours.get("recordEvery")
        try:
            record_every = None if record_text is None else int(record_text)
        except ValueError:
            raise BadInput(f"{where}: {VENDOR_ANNOTATION} recordEvery='{record_text}' is not a whole number") from None
        components.append(ComponentSpec(name=name, fmu=str(fmu_path),
                                        period_ns=_period(element, where, step_ns, base_step_ns, fmu),
                                        parameters=parameters, inputs=inputs, role=ours.get("role"),
                                        delay=ours.get("delay") == "true", record_every=record_every))
    if not components:
        raise BadInput(f"{path}: the system has no components")
    if base_step_ns is not None:
        for component in components:
            if component.period_ns % base_step_ns:
                raise BadInput(f"{path}: component '{component.name}': period {component.period_ns / NS_PER_S:g} s is "
                               f"not a multiple of osp:FixedStepAlgorithm baseStepSize {base_step_ns / NS_PER_S:g} s")
    names = {c.name for c in components}
    ours = _vendor(system, "System")
    algorithm = ours.get("algorithm", "gauss-seidel")
    if algorithm not in ALGORITHMS:
        raise BadInput(f"{path}: {VENDOR_ANNOTATION} algorithm '{algorithm}' is not one of {', '.join(ALGORITHMS)}")
    order = tuple(ours["order"].split()) if ours.get("order") else None
    if order is not None and sorted(order) != sorted(names):
        raise BadInput(f"{path}: {VENDOR_ANNOTATION} order '{ours['order']}' must list every component once")
    recording = {key: _seconds(value, f"{path}: {VENDOR_ANNOTATION} Recording {key}")
                 for element in _vendor_children(system, "Recording")[:1] for key, value in element.attrib.items()}
    events = []
    for i, event in enumerate(_vendor_children(system, "Event")):
        here = f"{path}: {VENDOR_ANNOTATION} Event[{i}]"
        table: dict[str, Any] = {key: event.get(key) for key in ("action", "target") if event.get(key) is not None}
        table["time"] = _seconds(event.get("time"), f"{here} time")
        if event.get("duration"):
            table["duration"] = _seconds(event.get("duration"), f"{here} duration")
        if event.get("value") is not None:
            kind = event.get("type") or "Real"
            if kind not in VALUE_TYPES:
                raise BadInput(f"{here}: type '{kind}' is not one of {', '.join(VALUE_TYPES)}")
            table["value"] = parse_value(kind, event.get("value"), f"{here} value")
        events.append(parse_event(table, here))
        if events[-1].instance not in names:
            raise BadInput(f"{here}: target '{events[-1].target}' names no component{suggest(events[-1].instance, names)}")
    return SystemSpec(
        name=root.get("name") or path.stem, components=tuple(components),
        connections=_connections(system, path, names), events=tuple(events), algorithm=algorithm, order=order,
        recording=recording, stop_time_ns=stop_time_ns, source=str(path),
        base_dir=ssd_path.parent, text=ssd_path.read_text(encoding="utf-8", errors="replace"),
    )


def _vendor_all(element: ET.Element, tag: str) -> list[ET.Element]:
    """Our annotation's `tag` children of an element (ssd:Annotations/ssc:Annotation type=forklift-cosim)."""
    found: list[ET.Element] = []
    for annotation in element.findall("ssd:Annotations/ssc:Annotation", NS):
        if annotation.get("type") == VENDOR_ANNOTATION:
            found.extend(child for child in annotation if child.tag == _q(f"fcs:{tag}"))
    return found


def _vendor_children(system: ET.Element, tag: str) -> list[ET.Element]:
    """`tag` children of our fcs:System annotation."""
    return [child for ours in _vendor_all(system, "System") for child in ours if child.tag == _q(f"fcs:{tag}")]


def _vendor(element: ET.Element, tag: str) -> dict[str, str]:
    found = _vendor_all(element, tag)
    return dict(found[0].attrib) if found else {}


def _period(element: ET.Element, where: str, step_ns: int | None, base_step_ns: int | None, fmu) -> int:
    for hint in _osp_annotations(element):
        if _local(hint.tag) == "StepSizeHint":
            return _duration_ns(hint.get("value"), f"{where} osp:StepSizeHint")
    if step_ns is not None:
        return step_ns
    if base_step_ns is not None:
        return base_step_ns
    experiment = fmu.description.defaultExperiment
    if experiment is not None and experiment.stepSize:
        return _duration_ns(experiment.stepSize, f"{where}: {fmu.path.name} DefaultExperiment stepSize")
    raise BadInput(f"{where}: no step size: the SSP has no osp:StepSizeHint for it and its FMU "
                   f"{fmu.path.name} no DefaultExperiment stepSize; give one with --step SECONDS")


def _connections(system: ET.Element, path: Path, names: set[str]) -> tuple[Connection, ...]:
    connections: list[Connection] = []
    writers: dict[tuple[str, str], Connection] = {}
    for i, element in enumerate(system.findall("ssd:Connections/ssd:Connection", NS)):
        key = f"{path}: ssd:Connection[{i}]"
        source, source_var, target, target_var = (
            element.get(a) or "" for a in ("startElement", "startConnector", "endElement", "endConnector"))
        if not source_var or not target_var:
            raise BadInput(f"{key}: needs startConnector and endConnector")
        if not source or not target:
            raise BadInput(f"{key}: connects a connector of the system itself; only connections between "
                           f"components are supported")
        if any(_local(child.tag).endswith("Transformation") for child in element):
            raise BadInput(f"{key}: transformations on connections are not supported")
        connection = Connection(source, source_var, target, target_var, key=key)
        for instance in (connection.source, connection.target):
            if instance not in names:
                raise BadInput(f"{key} '{connection}': unknown component '{instance}'{suggest(instance, names)}")
        previous = writers.get((connection.target, connection.target_var))
        if previous is not None:
            raise BadInput(f"{key} '{connection}': input {connection.target}.{connection.target_var} already has "
                           f"a writer ({previous.key} '{previous}'); an input takes one writer")
        writers[(connection.target, connection.target_var)] = connection
        connections.append(connection)
    return tuple(connections)
