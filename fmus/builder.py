"""Build every forklift-cosim FMU: native (C99) twins where they exist, Python FMUs with pythonfmu.

Two kinds of build (`forklift-cosim build --kind`):
- native (the default): the models with a native twin (fmus/native_build.py's NATIVE_SPECS) as C99 FMUs
  that need no Python, every other model as its Python FMU;
- python: every model as its Python FMU (the reference the native twins are tested against).

Each Python FMU carries the same staged copy of the package (forklift_cosim/{plant,
controllers,fmus}) in its resources/, because FMUs in one process share sys.modules
and must therefore all import identical code. Each FMU gets its own uniquely named
entry script (DESIGN.md: "give every FMU a unique script name").
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import uuid
import zipfile
from pathlib import Path
from types import ModuleType

import forklift_cosim
from forklift_cosim.fmus.archive import write_fmu
from forklift_cosim.fmus.catalogue import CATALOGUE, Entry
from forklift_cosim.fmus.requirements import requirements_text

PACKAGE_ROOT = Path(forklift_cosim.__file__).resolve().parent
# The staged subpackages; the orchestrator is not needed inside an FMU.
STAGED_SUBPACKAGES = ("plant", "controllers", "fmus")


# What is built: the catalogue's entries (fmus/catalogue.py, the one list of models), in its order.
FmuSpec = Entry
FMU_SPECS: tuple[FmuSpec, ...] = CATALOGUE


def _module_dir(module: ModuleType) -> Path:
    if module.__file__ is None:
        raise RuntimeError(f"{module.__name__} is not a regular package (no __init__.py): it cannot be staged")
    return Path(module.__file__).resolve().parent


def _subpackage_dir(name: str) -> Path:
    return _module_dir(__import__(f"forklift_cosim.{name}", fromlist=["__file__"]))


def available_specs() -> tuple[FmuSpec, ...]:
    """The FMUs whose module exists in this checkout."""
    fmus_dir = _subpackage_dir("fmus")
    return tuple(spec for spec in FMU_SPECS if (fmus_dir / f"{spec.module}.py").exists())


LOADER_SOURCE = Path(__file__).resolve().parent / "loader" / "fmu_loader.c"
# Read by the loader (fmus/loader/fmu_loader.c): what it needs to start Python in a C host.
RUNTIME_CONFIG = "forklift_cosim_runtime.txt"
# pythonfmu's export library, shipped beside the loader, which takes <Model>.so's place.
RUNTIME_LIBRARY = "pythonfmu-export.so"


KINDS = ("native", "python")
DEFAULT_KIND = "native"


def _source_files() -> list[Path]:
    from forklift_cosim.fmus.native_build import native_source_files

    files = [PACKAGE_ROOT / "__init__.py", *sorted(LOADER_SOURCE.parent.glob("*.c"))]  # fmu_loader.c includes the rest
    for name in STAGED_SUBPACKAGES:
        files += sorted(p for p in _subpackage_dir(name).rglob("*.py") if "__pycache__" not in p.parts)
    return files + native_source_files()


def source_digest(kind: str = DEFAULT_KIND) -> str:
    """A hash of every source file and of the kind of build, so `make` rebuilds only when they change.

    A native build also depends on whether ziglang can cross-compile (linux64 only without it)."""
    from forklift_cosim.fmus.native_build import zig_available

    digest = hashlib.sha256()
    for path in _source_files():
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    digest.update(f"kind={kind}".encode())
    if kind == "native":
        digest.update(f"cross={zig_available()}".encode())
    return digest.hexdigest()


def _stage_package(dest: Path) -> Path:
    package = dest / "forklift_cosim"
    package.mkdir(parents=True)
    shutil.copy2(PACKAGE_ROOT / "__init__.py", package / "__init__.py")
    for name in STAGED_SUBPACKAGES:
        shutil.copytree(_subpackage_dir(name), package / name,
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return package


ENTRY_SCRIPT = '''"""Entry script of the {model} FMU (pythonfmu loads it by name)."""
import sys as _sys

if "forklift_cosim.fmus.base" in _sys.modules and "pythonfmu" in _sys.modules and \\
        _sys.modules["forklift_cosim.fmus.base"].Fmi2Slave is not _sys.modules["pythonfmu"].Fmi2Slave:
    raise ImportError(
        "{model} FMU: this process imported forklift_cosim.fmus on another pythonfmu "
        f"({{_sys.modules['forklift_cosim.fmus.base'].Fmi2Slave.__module__}}) than the FMU's bundled "
        "pythonfmu {pythonfmu_version}: load the FMU in a process without that import")
from forklift_cosim.fmus.{module} import {model}  # noqa: E402,F401

del _sys
# pythonfmu 0.7 drops one reference to this dict per instantiation; this one is held in
# advance and each instance repays it (forklift_cosim.fmus.base._repay_entry_module_reference).
_REFERENCE_HELD_FOR_PYTHONFMU = globals()
'''

def build_fmu(spec: FmuSpec, out_dir: Path, staged_package: Path, loader: Path | None = None) -> Path:
    """Build one FMU into out_dir/<ModelName>.fmu and return its path."""
    import pythonfmu
    from pythonfmu.builder import FmuBuilder

    with tempfile.TemporaryDirectory(prefix=f"fcs_{spec.model_name}_") as tmp:
        script = Path(tmp) / f"forklift_cosim_{spec.module}_fmu.py"
        script.write_text(ENTRY_SCRIPT.format(model=spec.model_name, module=spec.module,
                                              pythonfmu_version=pythonfmu.__version__))
        requirements = Path(tmp) / "requirements.txt"
        requirements.write_text(requirements_text(f"forklift_cosim.fmus.{spec.module}"))
        sys.path.insert(0, str(staged_package.parent))
        try:
            fmu = FmuBuilder.build_FMU(
                script,
                dest=out_dir / f"{spec.model_name}.fmu",
                project_files=[staged_package, requirements],
                needsExecutionTool=False,
                canHandleVariableCommunicationStepSize=True,
                canGetAndSetFMUstate=True,
                canSerializeFMUstate=True,
            )
        finally:
            sys.path.remove(str(staged_package.parent))
        _install_loader(fmu, spec, loader or compile_loader(Path(tmp)))
    _check_archive(fmu, spec)
    return fmu


def compile_loader(directory: Path) -> Path:
    """Compile fmus/loader/fmu_loader.c with the system's C compiler into directory/."""
    compiler = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        raise RuntimeError("building the FMUs needs a C compiler for their loader (fmus/loader/fmu_loader.c): "
                           "install one (e.g. apt-get install gcc) or set CC")
    output = Path(directory) / "fmu_loader.so"
    command = [compiler, "-shared", "-fPIC", "-O2", "-fvisibility=hidden", "-Wall", "-Wextra",
               "-o", str(output), str(LOADER_SOURCE), "-ldl", "-lpthread"]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"compiling the FMU loader failed ({' '.join(command)}):\n{done.stderr}")
    return output


def runtime_record() -> dict[str, str]:
    """Where this interpreter's libpython, home and packages are: what the FMU loads in a C host."""
    import numpy
    import scipy

    libpython = ""
    name, directory = sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LIBDIR")
    if name and directory and ".so" in name and (Path(directory) / name).exists():
        libpython = str(Path(directory) / name)
    paths = [sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]]
    paths += [str(_module_dir(module).parent) for module in (numpy, scipy)]
    paths = [p for p in dict.fromkeys(paths) if Path(p).is_dir()]
    for path in paths:
        if ":" in path or "'''" in path or "\n" in path:
            raise RuntimeError(f"site directory {path!r} has a ':', ''' or newline: the FMU loader cannot record it")
    return {"libpython": libpython, "home": sys.base_prefix, "path": ":".join(paths),
            "python": f"{sys.version_info.major}.{sys.version_info.minor}"}


_TYPE_LETTERS = {"Real": "R", "Integer": "I", "Boolean": "B", "String": "S", "Enumeration": "I"}


def _variable_types(model_description: str) -> str:
    """One letter per value reference (R, I, B, S), for the loader's type check."""
    from xml.etree import ElementTree

    root = ElementTree.fromstring(model_description)
    types: dict[int, str] = {}
    for variable in root.iter("ScalarVariable"):
        kind = next(child.tag for child in variable if child.tag in _TYPE_LETTERS)
        types[int(variable.attrib["valueReference"])] = _TYPE_LETTERS[kind]
    if sorted(types) != list(range(len(types))):
        raise RuntimeError("value references are not 0..n-1: the loader's type table needs them contiguous")
    return "".join(types[vr] for vr in range(len(types)))


_GUID = re.compile(r'(<fmiModelDescription[^>]*?\sguid=")([^"]*)(")')
_DATE = re.compile(r'\sgenerationDateAndTime="[^"]*"')
_TOOL = re.compile(r'(\sgenerationTool=")([^"]*)(")')


def content_guid(entries: dict[str, bytes]) -> str:
    """A GUID from the FMU's content: every file, with the GUID and the build time left out."""
    digest = hashlib.sha256()
    for name in sorted(entries):
        data = entries[name]
        if name == "modelDescription.xml":
            data = _DATE.sub("", _GUID.sub(r"\g<1>\g<3>", data.decode("utf-8"))).encode("utf-8")
        digest.update(name.encode() + b"\0" + len(data).to_bytes(8, "little") + data)
    return "{" + str(uuid.UUID(bytes=digest.digest()[:16], version=4)) + "}"


def _install_loader(fmu: Path, spec: FmuSpec, loader: Path) -> None:
    """Put the loader in <Model>.so's place, pythonfmu's library beside it, and the content GUID."""
    import pythonfmu

    from forklift_cosim import __version__

    binary = f"binaries/linux64/{spec.model_name}.so"
    config = f"resources/{RUNTIME_CONFIG}"
    with zipfile.ZipFile(fmu) as archive:
        entries = {info.filename: archive.read(info) for info in archive.infolist() if not info.is_dir()}
    if binary not in entries:
        raise RuntimeError(f"pythonfmu ({pythonfmu.__file__}) built {fmu} without {binary}: it is not an installed "
                           "pythonfmu with its export library (an FMU's bundled copy?); build in a fresh process")
    entries[f"binaries/linux64/{RUNTIME_LIBRARY}"] = entries[binary]
    entries[binary] = loader.read_bytes()
    description = entries["modelDescription.xml"].decode("utf-8")
    description = _TOOL.sub(rf"\g<1>forklift-cosim {__version__} (PythonFMU {pythonfmu.__version__})\g<3>",
                            description, count=1)
    entries["modelDescription.xml"] = description.encode("utf-8")
    _linux_only(entries)
    # The GUID covers what the FMU is, not where the building machine keeps its Python.
    guid = content_guid({name: data for name, data in entries.items() if name != config})
    description = _GUID.sub(rf"\g<1>{guid}\g<3>", description, count=1)
    entries["modelDescription.xml"] = description.encode("utf-8")
    record = runtime_record() | {"guid": guid, "types": _variable_types(description)}
    entries[config] = _config_text(record).encode()
    write_fmu(fmu, entries)


def _linux_only(entries: dict[str, bytes]) -> None:
    """Drop pythonfmu's binaries for other platforms (its win64 DLL): they lack our loader and were never
    run. A Python FMU is for Linux x86-64 hosts (docs/python-fmus.md); the native FMUs run elsewhere."""
    for name in [name for name in entries if name.startswith("binaries/") and not name.startswith("binaries/linux64/")]:
        del entries[name]


def _config_text(record: dict[str, str]) -> str:
    return ("# forklift-cosim FMU runtime record, read by binaries/linux64/<Model>.so (fmus/loader/fmu_loader.c).\n"
            "# On another machine override it with FORKLIFT_COSIM_LIBPYTHON, FORKLIFT_COSIM_PYTHONHOME and\n"
            "# FORKLIFT_COSIM_PYTHONPATH (':'-separated site directories holding resources/requirements.txt's\n"
            "# packages); docs/python-fmus.md says in which order the loader looks.\n"
            + "".join(f"{key}={record[key]}\n" for key in ("guid", "python", "libpython", "home", "path", "types")))


def _check_archive(fmu: Path, spec: FmuSpec) -> None:
    with zipfile.ZipFile(fmu) as archive:
        names = set(archive.namelist())
    for required in ("modelDescription.xml", f"binaries/linux64/{spec.model_name}.so",
                     f"binaries/linux64/{RUNTIME_LIBRARY}", f"resources/{RUNTIME_CONFIG}",
                     "resources/forklift_cosim/__init__.py", "resources/requirements.txt"):
        if required not in names:
            raise RuntimeError(f"{fmu}: missing {required}")


def build_all(out_dir: Path, names: list[str] | None = None, *, quiet: bool = False,
              kind: str | None = None) -> list[Path]:
    """Build the named FMUs (default: all) of the kind (None: the kind out_dir was built with, else native)
    and write a digest stamp next to them."""
    from forklift_cosim.fmus.native_build import NATIVE_BY_NAME, build_native_fmu, zig_available

    out_dir = Path(out_dir)
    kind = kind or built_kind(out_dir) or DEFAULT_KIND
    if kind not in KINDS:
        raise ValueError(f"unknown kind of FMU {kind!r}; one of: {', '.join(KINDS)}")
    out_dir.mkdir(parents=True, exist_ok=True)
    specs = available_specs()
    if names:
        by_name = {spec.model_name: spec for spec in specs}
        unknown = [n for n in names if n not in by_name]
        if unknown:
            raise ValueError(f"unknown FMU(s) {unknown}; available: {sorted(by_name)}")
        specs = tuple(by_name[n] for n in names)
    native = [s for s in specs if kind == "native" and s.model_name in NATIVE_BY_NAME]
    python = [s for s in specs if s not in native]
    built = []
    if native and not quiet and not zig_available():
        print("note: ziglang is not installed: the native FMUs get linux64 binaries only "
              "(install the ziglang package for win64 and darwin64)", flush=True)
    for spec in native:
        fmu, platforms = build_native_fmu(NATIVE_BY_NAME[spec.model_name], out_dir)
        built.append(fmu)
        if not quiet:
            print(f"built {fmu} (native: {', '.join(platforms)})", flush=True)
    if python:
        with tempfile.TemporaryDirectory(prefix="fcs_stage_") as stage:
            staged = _stage_package(Path(stage))
            loader = compile_loader(Path(stage))
            for spec in python:
                built.append(build_fmu(spec, out_dir, staged, loader))
                if not quiet:
                    print(f"built {built[-1]} (Python)", flush=True)
    (out_dir / "SOURCE_DIGEST").write_text(f"{source_digest(kind)} {kind}\n")
    return built


def built_kind(out_dir: Path) -> str | None:
    """The kind of the last build into out_dir (its stamp), or None."""
    stamp = Path(out_dir) / "SOURCE_DIGEST"
    try:
        fields = stamp.read_text().split()
    except OSError:
        return None
    return fields[1] if len(fields) == 2 and fields[1] in KINDS else None


def is_up_to_date(out_dir: Path, kind: str | None = None) -> bool:
    """Whether out_dir holds every FMU, built from the current sources as the kind (None: as it was built)."""
    stamp = Path(out_dir) / "SOURCE_DIGEST"
    kind = kind or built_kind(out_dir)
    return (kind is not None and stamp.exists() and stamp.read_text().split() == [source_digest(kind), kind]
            and all((Path(out_dir) / f"{s.model_name}.fmu").exists() for s in available_specs()))
