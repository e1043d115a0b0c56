"""SSP 1.0 archives: a system written for other tools, and SSPs (ours or anyone's) read as systems.

Export: ssp_export.py.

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
from pathlib import Path, PurePosixPath
from typing import TYPE_CHECKING, Any
from urllib.parse import unquote, urlparse
from xml.etree import ElementTree as ET

from forklift_cosim.orchestration.engine.system import (ALGORITHMS, MAX_SECONDS, NS_PER_S, BadInput, ComponentSpec,
                                                 Connection, EventSpec, SystemSpec, check_name, parse_event, suggest)

if TYPE_CHECKING:
    from forklift_cosim.orchestration.engine.simulators import FmuArchive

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


def qualified(prefixed: str) -> str:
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


def value_type(value: Any) -> str:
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
    if parameter_set.tag != qualified("ssv:ParameterSet"):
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
    path = Path(path)
    if path.is_dir():
        raise BadInput(f"{path}: is a directory, not an SSP archive")
    if not path.is_file():
        raise BadInput(f"{path}: no such file")
    step_ns = None if step is None else _duration_ns(str(step), "--step")
    root_dir = _extract(path)
    ssd_path = root_dir / SSD_NAME
    root = _parse_xml(ssd_path, f"{path}: {SSD_NAME}")
    if root.tag != qualified("ssd:SystemStructureDescription"):
        raise BadInput(f"{path}: {SSD_NAME} is not an SSP 1.0 system structure (root <{root.tag}>)")
    system = root.find("ssd:System", NS)
    if system is None:
        raise BadInput(f"{path}: {SSD_NAME} has no ssd:System")
    base_step_ns, stop_time_ns = _experiment(root, path)

    components: list[ComponentSpec] = []
    for i, element in enumerate(system.findall("ssd:Elements/*", NS)):
        components.append(_component(element, i, path, root_dir, ssd_path, components, step_ns, base_step_ns))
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
    return SystemSpec(
        name=root.get("name") or path.stem, components=tuple(components),
        connections=_connections(system, path, names), events=_events(system, path, names), algorithm=algorithm,
        order=order, recording=recording, stop_time_ns=stop_time_ns, source=str(path),
        base_dir=ssd_path.parent, text=ssd_path.read_text(encoding="utf-8", errors="replace"),
    )


def _experiment(root: ET.Element, path: Path) -> tuple[int | None, int]:
    """ssd:DefaultExperiment: (osp:FixedStepAlgorithm's baseStepSize or None, the stop time) [ns]."""
    experiment = root.find("ssd:DefaultExperiment", NS)
    base_step_ns = None
    stop_time_ns = SystemSpec.stop_time_ns  # the default unless the SSP gives one
    if experiment is None:
        return base_step_ns, stop_time_ns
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
    return base_step_ns, stop_time_ns


def _component(element: ET.Element, i: int, path: Path, root_dir: Path, ssd_path: Path,
               before: list[ComponentSpec], step_ns: int | None, base_step_ns: int | None) -> ComponentSpec:
    """The i-th ssd:Elements child as a component: its FMU opened, its parameter sets bound, our annotation read."""
    from forklift_cosim.orchestration.engine.simulators import FmuArchive

    kind = _local(element.tag)
    name = element.get("name")
    where = f"{path}: ssd:{kind}[{i}] '{name}'"
    if kind != "Component":
        raise BadInput(f"{where}: nested systems and signal dictionaries are not supported; "
                       f"flatten the system into FMU components")
    if not name:
        raise BadInput(f"{path}: ssd:Component[{i}] has no name")
    if name in (c.name for c in before):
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
    return ComponentSpec(name=name, fmu=str(fmu_path), period_ns=_period(element, where, step_ns, base_step_ns, fmu),
                         parameters=parameters, inputs=inputs, role=ours.get("role"),
                         delay=ours.get("delay") == "true", record_every=record_every)


def _events(system: ET.Element, path: Path, names: set[str]) -> tuple[EventSpec, ...]:
    """Our annotation's Event children as the system's events, each aimed at a component of `names`."""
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
    return tuple(events)


def _vendor_all(element: ET.Element, tag: str) -> list[ET.Element]:
    """Our annotation's `tag` children of an element (ssd:Annotations/ssc:Annotation type=forklift-cosim)."""
    found: list[ET.Element] = []
    for annotation in element.findall("ssd:Annotations/ssc:Annotation", NS):
        if annotation.get("type") == VENDOR_ANNOTATION:
            found.extend(child for child in annotation if child.tag == qualified(f"fcs:{tag}"))
    return found


def _vendor_children(system: ET.Element, tag: str) -> list[ET.Element]:
    """`tag` children of our fcs:System annotation."""
    return [child for ours in _vendor_all(system, "System") for child in ours if child.tag == qualified(f"fcs:{tag}")]


def _vendor(element: ET.Element, tag: str) -> dict[str, str]:
    found = _vendor_all(element, tag)
    return dict(found[0].attrib) if found else {}


def _period(element: ET.Element, where: str, step_ns: int | None, base_step_ns: int | None, fmu: FmuArchive) -> int:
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
