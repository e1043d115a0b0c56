"""Build the native (C99) FMUs: the twins of the Python FMUs, from the same variable tables.

A native FMU's variables are declared once, in its Python FMU's table (fmus/<module>.py, fmus/base.py's
Var). At build time this module generates from that table
  - sources/model_variables.h: the C struct of the values (one member per variable, in value-reference
    order), the framework's variable table, and the constants the C law takes from Python declarations
    (a law's fixed defaults, PlantParams' fields);
  - modelDescription.xml: the Python FMU's own (FmuBase.to_xml on the same table), with the native
    binary's identifier, its <SourceFiles> and a GUID of the native FMU's content.
It then compiles fmus/native/*.c with the system C compiler (binaries/linux64) and, when the optional
ziglang package is installed, cross-compiles binaries/win64 and a universal binaries/darwin64 (x86_64
and arm64) with `python -m ziglang cc`.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence
from xml.dom.minidom import parseString
from xml.etree.ElementTree import Element, SubElement, tostring

from forklift_cosim.fmus import catalogue
from forklift_cosim.fmus.archive import write_fmu
from forklift_cosim.fmus.base import FmuBase, Var

NATIVE_DIR = Path(__file__).resolve().parent / "native"
FMI2_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
FRAMEWORK_SOURCES = ("fmu_framework.h", "fmu_framework.c", "law_support.h", "law_support.c")
PID_LAW_SOURCES = ("pid_law.h", "pid_law.c")
GENERATED_HEADER = "model_variables.h"
# ISO C99, and no fused multiply-add: each operation rounds as Python's does (clang contracts a*b + c
# into an FMA on arm64 unless told not to, which moves the last bits away from the Python twin).
C_FLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-fvisibility=hidden", "-Wall", "-Wextra")

# The FMI 2.0 functions every native binary exports (checked in the cross-built binaries too).
FMI2_COSIMULATION_FUNCTIONS = (
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate", "fmi2FreeInstance",
    "fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate",
    "fmi2Reset", "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal",
    "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate",
    "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative", "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives",
    "fmi2DoStep", "fmi2CancelStep", "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus", "fmi2GetStringStatus",
)


def _pid_constants() -> dict[str, float]:
    from forklift_cosim.controllers.pid import PID

    return {"PID_DEFAULT_DERIVATIVE_FILTER": inspect.signature(PID).parameters["derivative_filter"].default}


def _current_loop_constants() -> dict[str, float]:
    from forklift_cosim.controllers import current_loop

    return _pid_constants() | {
        "CURRENT_LOOP_AUTO_BANDWIDTH_FRACTION": current_loop.AUTO_BANDWIDTH_FRACTION,
        "CURRENT_LOOP_AUTO_BANDWIDTH_CAP_HZ": current_loop.AUTO_BANDWIDTH_CAP_HZ,
        "CURRENT_LOOP_RATE_TOLERANCE": current_loop.RATE_TOLERANCE,
    }


def _fork_loop_constants() -> dict[str, float]:
    """The ForkLoop FMU's law with its fixed settings: its defaults and PlantParams(), as the Python FMU."""
    from forklift_cosim.controllers.fork_loop import ForkLoop
    from forklift_cosim.plant.params import GRAVITY

    law = ForkLoop()
    p = law.params
    plant = {name: getattr(p, name) for name in (
        "carriage_mass", "cylinder_area", "supply_pressure", "lift_speed_max", "lower_speed_max",
        "lower_speed_limit", "cylinder_leakage", "fork_height_min", "fork_height_max")}
    return _pid_constants() | {f"FORK_PLANT_{name.upper()}": value for name, value in plant.items()} | {
        "FORK_PLANT_GRAVITY": GRAVITY,
        "FORK_DEAD_ZONE": law.dead_zone,
        "FORK_RATE_FILTER_TIME": law.rate_filter_time,
        "FORK_SWITCH_BAND": law.switch_band,
    }


def _plant_declarations(table: Sequence[Var]) -> str:
    """The ForkliftPlant's mapping between ModelValues and plant_model.h's arrays and plant_params: every
    PlantParams field the FMU exposes from its value, the others at PlantParams' default (as the Python
    FMU's replace(PlantParams(), **parameters)); the inputs and outputs in plant/model.py's order."""
    from dataclasses import fields

    from forklift_cosim.plant.model import INPUT_NAMES, OUTPUT_NAMES
    from forklift_cosim.plant.params import PlantParams

    exposed = {var.name: var for var in table if var.causality == "parameter"}
    defaults = PlantParams()
    params = []
    for item in fields(PlantParams):
        name, default = item.name, getattr(defaults, item.name)
        if name in exposed:  # an Enumeration's fmi2Integer is plant_model.h's 1-based enumeration
            kind = _fmi_type_name(exposed[name])
            value = {"Real": f"v->{name}", "Boolean": f"v->{name} != fmi2False"}.get(kind, f"(int)v->{name}")
            params.append(f"    p->{name} = {value};")
        elif isinstance(default, str):
            raise ValueError(f"ForkliftPlant: PlantParams.{name} (text) must be an FMU parameter")
        else:
            params.append(f"    p->{name} = {_c_number(default)}; /* PlantParams default */")
    boolean = {var.name for var in table if _fmi_type_name(var) == "Boolean"}  # a fault flag: 0 or 1 to the model
    inputs = [f"    in[PLANT_IN_{name.upper()}] = v->{name}{' ? 1.0 : 0.0' if name in boolean else ''};"
              for name in INPUT_NAMES]
    outputs = [f"    v->{name} = out[PLANT_OUT_{name.upper()}];" for name in OUTPUT_NAMES]
    return "\n".join([
        "static inline void plant_params_from_values(plant_params *p, const ModelValues *v) {", *params, "}",
        "static inline void plant_inputs_from_values(double in[PLANT_N_INPUTS], const ModelValues *v) {", *inputs,
        "}", "static inline void plant_outputs_to_values(ModelValues *v, const double out[PLANT_N_OUTPUTS]) {",
        *outputs, "}"])


@dataclass(frozen=True)
class NativeSpec:
    """A native twin: the Python FMU whose table it shares (a model of fmus/catalogue.py), and its C law."""

    model_name: str  # the catalogue's entry, whose module holds the Python FMU (and the table)
    law: str  # fmus/native/<law>.c and <law>.h (the ModelState)
    sources: tuple[str, ...] = ()  # further files of fmus/native it compiles with
    constants: Callable[[], dict[str, Any]] = field(default=dict)  # name -> number or sequence
    # C the law takes from the table itself (code that maps ModelValues to the law's own structs), placed in
    # model_variables.h after the law's header: given the table in value-reference order.
    declarations: Callable[[tuple], str] | None = None
    # String variable -> its buffer's bytes (its longest value + 1), where STRING_CAPACITY is not enough
    string_capacity: Callable[[], dict[str, int]] = field(default=dict)
    # generated sources beside model_variables.h (file name -> text): data designed or sampled at build time
    generated: Callable[[], dict[str, str]] = field(default=dict)
    # adds to the modelDescription's root (before ModelVariables): what the generated data holds
    annotate: Callable[[Any], None] | None = None

    @property
    def module(self) -> str:
        """forklift_cosim.fmus.<module> holds the Python FMU (the catalogue's module of the model)."""
        return catalogue.entry(self.model_name).module

    def files(self) -> tuple[str, ...]:
        """Every source file the FMU carries, besides the generated header."""
        return FMI2_HEADERS + FRAMEWORK_SOURCES + self.sources + (f"{self.law}.h", f"{self.law}.c")


PATH_LAW_SOURCES = ("path_law.h", "path_law.c")


def _tracker_capacity() -> dict[str, int]:
    from forklift_cosim.fmus import native_trackers

    return native_trackers.string_capacity()


def _path_sources() -> dict[str, str]:
    from forklift_cosim.fmus import native_trackers

    return native_trackers.path_sources()


def _lqr_sources() -> dict[str, str]:
    from forklift_cosim.fmus import native_trackers

    return native_trackers.lqr_sources()


def _lqr_annotation(root: Element) -> None:
    from forklift_cosim.fmus import native_trackers

    native_trackers.schedule_annotation(root)


NATIVE_SPECS: tuple[NativeSpec, ...] = (
    NativeSpec("CurrentLoop", "current_loop", PID_LAW_SOURCES, _current_loop_constants),
    NativeSpec("PID", "pid", PID_LAW_SOURCES, _pid_constants),
    NativeSpec("ForkLoop", "fork_loop", PID_LAW_SOURCES, _fork_loop_constants),
    NativeSpec("ForkliftPlant", "plant_fmu", ("plant_model.h", "plant_model.c"),
               declarations=_plant_declarations),
    NativeSpec("PathLQR", "path_lqr", PATH_LAW_SOURCES + ("gain_schedule.h", "gain_schedule.c"),
               string_capacity=_tracker_capacity, generated=_lqr_sources, annotate=_lqr_annotation),
    NativeSpec("PathPID", "path_pid", PATH_LAW_SOURCES + PID_LAW_SOURCES,
               string_capacity=_tracker_capacity, generated=_path_sources),
)
# Which models have a native twin: these, each a catalogue entry (entry() fails at import on any other name).
NATIVE_BY_NAME = {catalogue.entry(spec.model_name).model_name: spec for spec in NATIVE_SPECS}


def python_fmu_class(spec: NativeSpec) -> type[FmuBase]:
    module = importlib.import_module(f"forklift_cosim.fmus.{spec.module}")
    return getattr(module, spec.model_name)


# --- the generated header -------------------------------------------------------------------------

_C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto if inline int long "
    "register restrict return short signed sizeof static struct switch typedef union unsigned void volatile while "
    "time".split())
STRING_CAPACITY = 1024  # bytes of a String variable's buffer unless its NativeSpec says (a file name's room)
_C_TYPES = {"Real": "fmi2Real", "Integer": "fmi2Integer", "Boolean": "fmi2Boolean", "Enumeration": "fmi2Integer"}


def _c_number(value: float | int | bool) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, int):
        return str(value)
    if value != value or value in (float("inf"), float("-inf")):
        raise ValueError(f"constant {value!r} has no C99 literal")
    return repr(float(value))  # round-trip exact


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _fmi_type_name(var: Var) -> str:
    return var.fmi_type.__name__


def generate_header(spec: NativeSpec, table: Sequence[Var], guid: str, step_size: float) -> str:
    """model_variables.h for the table (in value-reference order, FmuBase.table)."""
    lines = [
        f"/* GENERATED by forklift_cosim.fmus.native_build from forklift_cosim.fmus.{spec.module}.{spec.model_name}"
        ".variables", " * (and the Python declarations named below): do not edit, edit the Python table. */",
        "#ifndef MODEL_VARIABLES_H", "#define MODEL_VARIABLES_H", "",
        f"#define MODEL_NAME {_c_string(spec.model_name)}", f"#define MODEL_GUID {_c_string(guid)}",
        f"#define MODEL_DEFAULT_STEP {_c_number(float(step_size))} /* {spec.model_name}.step_size */", "",
    ]
    for name, value in spec.constants().items():
        if isinstance(value, (list, tuple)):  # an array initializer and its length
            lines.append(f"#define {name} {{{', '.join(_c_number(x) for x in value)}}}")
            lines.append(f"#define {name}_LEN {len(value)}")
        else:
            lines.append(f"#define {name} {_c_number(value)}")
    lines += ["", "/* value references */", "enum {"]
    for vr, var in enumerate(table):
        lines.append(f"    VR_{var.name} = {vr},")
    lines += [f"    N_VARIABLES = {len(table)}", "};", ""]
    for var in table:
        for value, item in enumerate(var.items, start=1):
            lines.append(f"#define ITEM_{var.name.upper()}_{item.upper()} {value}")
    capacities = {var.name: spec.string_capacity().get(var.name, STRING_CAPACITY) for var in table
                  if _fmi_type_name(var) == "String"}
    lines += ["", "typedef struct {"]
    for var in table:
        kind = _fmi_type_name(var)
        if kind not in _C_TYPES and kind != "String":
            raise ValueError(f"{spec.model_name}.{var.name}: the native framework has no {kind} variables")
        if var.name in _C_KEYWORDS or not var.name.isidentifier():
            raise ValueError(f"{spec.model_name}.{var.name}: not a C identifier")
        unit = f" [{var.unit}]" if var.unit else ""
        comment = f"{var.causality}{unit}: {var.description}".replace("*/", "* /")
        if kind == "String":  # a value in the struct (the state is a plain copy), its longest value + 1
            lines.append(f"    char {var.name}[{capacities[var.name]}]; /* {comment} */")
        else:
            lines.append(f"    {_C_TYPES[kind]} {var.name}; /* {comment} */")
    lines += ["} ModelValues;", "", f'#include "{spec.law}.h" /* ModelState */', ""]
    if spec.declarations is not None:
        lines += [spec.declarations(tuple(table)), ""]
    lines += ["#ifdef MODEL_VARIABLES_TABLE", "static const FmuVariable model_variables[N_VARIABLES] = {"]
    for var in table:
        kind = {"Real": "FMU_REAL", "Integer": "FMU_INTEGER", "Boolean": "FMU_BOOLEAN",
                "Enumeration": "FMU_ENUMERATION", "String": "FMU_STRING"}[_fmi_type_name(var)]
        causality = {"parameter": "FMU_PARAMETER", "input": "FMU_INPUT", "output": "FMU_OUTPUT"}[var.causality]
        start = var.fmi_start
        if kind == "FMU_STRING":
            start = str(start)
            start_text, text, capacity = "0.0", _c_string(start), capacities[var.name]
            if len(start.encode()) >= capacity:
                raise ValueError(f"{spec.model_name}.{var.name}: start {start!r} longer than its capacity {capacity}")
        else:
            start_text, text, capacity = _c_number(float(start) if not isinstance(start, bool) else start), "NULL", 0
        items = ", ".join(f"{name} ({value})" for name, value in var.enumeration_items)
        lines.append(f"    {{{_c_string(var.name)}, {kind}, {causality}, {int(var.tunable)}, "
                     f"offsetof(ModelValues, {var.name}), {start_text}, {_c_string(items)}, {len(var.items)}, "
                     f"{text}, {capacity}}},")
    lines += ["};", "#endif", "", "#endif", ""]
    return "\n".join(lines)


# --- the model description ------------------------------------------------------------------------

def model_description(spec: NativeSpec, guid: str, version: str) -> str:
    """The Python FMU's modelDescription.xml from the same table, made the native binary's."""
    cls = python_fmu_class(spec)
    slave = cls(instance_name="modelDescription")
    root = slave.to_xml(dict(needsExecutionTool=False, canHandleVariableCommunicationStepSize=True,
                             canGetAndSetFMUstate=True, canSerializeFMUstate=True))
    root.set("guid", guid)
    root.set("generationTool", f"forklift-cosim {version} (native C99)")
    root.attrib.pop("generationDateAndTime", None)  # the content decides the GUID, not the build time
    cosim = root.find("CoSimulation")
    assert cosim is not None  # to_xml always writes it
    cosim.set("canNotUseMemoryManagementFunctions", "false")  # it uses the host's allocator when given
    sources = SubElement(cosim, "SourceFiles")
    for name in [n for n in spec.files() if n.endswith(".c")]:
        SubElement(sources, "File", name=name)
    if spec.annotate is not None:
        spec.annotate(root)
    return parseString(tostring(root, "UTF-8")).toprettyxml(indent="\t", encoding="UTF-8").decode("utf-8")


def _table_and_step(spec: NativeSpec) -> tuple[tuple[Var, ...], float]:
    cls = python_fmu_class(spec)
    slave = cls(instance_name="native table")
    return slave.table, cls.step_size


def native_guid(spec: NativeSpec, version: str) -> str:
    """A GUID from what the native FMU is: its model description and sources (GUID left out)."""
    table, step = _table_and_step(spec)
    digest = hashlib.sha256()
    digest.update(model_description(spec, "", version).encode())
    digest.update(generate_header(spec, table, "", step).encode())
    for name in spec.files():
        digest.update(name.encode() + b"\0" + (NATIVE_DIR / _source_path(name)).read_bytes())
    for name, text in sorted(spec.generated().items()):
        digest.update(name.encode() + b"\0" + text.encode())
    return "{" + str(uuid.UUID(bytes=digest.digest()[:16], version=4)) + "}"


def _source_path(name: str) -> str:
    return f"fmi2/{name}" if name in FMI2_HEADERS else name


def write_sources(spec: NativeSpec, directory: Path, guid: str) -> list[Path]:
    """The FMU's sources/ (every file flat): fmus/native's files and the generated header."""
    directory.mkdir(parents=True, exist_ok=True)
    for name in spec.files():
        shutil.copyfile(NATIVE_DIR / _source_path(name), directory / name)
    table, step = _table_and_step(spec)
    (directory / GENERATED_HEADER).write_text(generate_header(spec, table, guid, step))
    for name, text in spec.generated().items():
        (directory / name).write_text(text)
    return sorted(directory.iterdir())


# --- compiling --------------------------------------------------------------------------------------

class NativeBuildError(RuntimeError):
    """A native FMU did not compile: the compiler's command and its output."""


def system_compiler() -> str:
    compiler = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        raise NativeBuildError("building the native FMUs needs a C compiler (cc): install one (e.g. apt-get install "
                               "gcc) or set CC; `forklift-cosim build --kind python` builds the Python FMUs instead")
    return compiler


def zig_available() -> bool:
    return importlib.util.find_spec("ziglang") is not None


# platform folder -> (zig targets, file suffix); darwin64 holds one universal binary of both targets
CROSS_TARGETS: dict[str, tuple[tuple[str, ...], str]] = {
    "win64": (("x86_64-windows-gnu",), ".dll"),
    "darwin64": (("x86_64-macos", "aarch64-macos"), ".dylib"),
}


def _run(command: list[str], what: str) -> None:
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise NativeBuildError(f"compiling {what} failed ({' '.join(command)}):\n{done.stderr.strip()}")


def compile_linux64(sources: Path, output: Path) -> None:
    c_files = sorted(str(p) for p in sources.glob("*.c"))
    _run([system_compiler(), *C_FLAGS, "-shared", "-fPIC", "-I", str(sources), "-o", str(output), *c_files, "-lm"],
         output.name)


def compile_cross(sources: Path, target: str, output: Path) -> None:
    c_files = sorted(str(p) for p in sources.glob("*.c"))
    cache = Path(tempfile.gettempdir()) / f"forklift-cosim-zig-cache-{os.getuid() if hasattr(os, 'getuid') else 0}"
    env_flags = ["-target", target, *C_FLAGS, "-shared", "-I", str(sources), "-o", str(output), *c_files]
    if "windows" not in target:
        env_flags += ["-fPIC", "-lm"]
    command = [sys.executable, "-m", "ziglang", "cc", *env_flags]
    environment = dict(os.environ, ZIG_GLOBAL_CACHE_DIR=str(cache), ZIG_LOCAL_CACHE_DIR=str(cache))
    done = subprocess.run(command, capture_output=True, text=True, env=environment)
    if done.returncode != 0:
        raise NativeBuildError(f"cross-compiling {output.name} for {target} failed ({' '.join(command)}):\n"
                               f"{done.stderr.strip()}")


# Mach-O CPU types for the universal (fat) header.
_MACHO_CPU = {"x86_64-macos": (0x01000007, 3), "aarch64-macos": (0x0100000C, 0)}


def universal_binary(slices: dict[str, bytes]) -> bytes:
    """A Mach-O universal binary of the slices (target -> thin Mach-O), as lipo writes it."""
    align = 14  # 16 KiB: the arm64 page size, also fine for x86_64
    header = struct.pack(">II", 0xCAFEBABE, len(slices))
    offset = 1 << align
    entries, body = b"", b""
    for target, data in slices.items():
        cpu, subtype = _MACHO_CPU[target]
        entries += struct.pack(">iiIII", cpu, subtype, offset, len(data), align)
        padded = data + b"\0" * ((-len(data)) % (1 << align))
        body += padded
        offset += len(padded)
    prefix = header + entries
    return prefix + b"\0" * ((1 << align) - len(prefix)) + body


# --- the FMU --------------------------------------------------------------------------------------

def build_native_fmu(spec: NativeSpec, out_dir: Path, *, cross: bool | None = None) -> tuple[Path, list[str]]:
    """Build out_dir/<Model>.fmu; returns it and the platforms built (linux64 first).

    cross None: cross-compile win64 and darwin64 when ziglang is installed; False: linux64 only."""
    from forklift_cosim import __version__

    cross = zig_available() if cross is None else cross
    guid = native_guid(spec, __version__)
    description = model_description(spec, guid, __version__)
    with tempfile.TemporaryDirectory(prefix=f"fcs_native_{spec.model_name}_") as tmp:
        sources = Path(tmp) / "sources"
        write_sources(spec, sources, guid)
        entries: dict[str, bytes] = {"modelDescription.xml": description.encode("utf-8")}
        for path in sorted(sources.iterdir()):
            entries[f"sources/{path.name}"] = path.read_bytes()
        binary = Path(tmp) / f"{spec.model_name}.so"
        compile_linux64(sources, binary)
        entries[f"binaries/linux64/{spec.model_name}.so"] = binary.read_bytes()
        platforms = ["linux64"]
        if cross:
            for platform, (targets, suffix) in CROSS_TARGETS.items():
                slices = {}
                for target in targets:
                    output = Path(tmp) / f"{target}{suffix}"
                    compile_cross(sources, target, output)
                    slices[target] = output.read_bytes()
                data = slices[targets[0]] if len(slices) == 1 else universal_binary(slices)
                entries[f"binaries/{platform}/{spec.model_name}{suffix}"] = data
                platforms.append(platform)
    out_dir.mkdir(parents=True, exist_ok=True)
    fmu = out_dir / f"{spec.model_name}.fmu"
    write_fmu(fmu, entries)
    return fmu, platforms


def native_source_files() -> list[Path]:
    """Every file of fmus/native, for the builder's source digest."""
    return sorted(p for p in NATIVE_DIR.rglob("*") if p.is_file() and p.suffix in (".c", ".h"))
