"""Build every forklift-cosim FMU with pythonfmu.

Each FMU carries the same staged copy of the package (forklift_cosim/{plant,
controllers,fmus}) in its resources/, because FMUs in one process share sys.modules
and must therefore all import identical code. Each FMU gets its own uniquely named
entry script (DESIGN.md: "give every FMU a unique script name").
"""

from __future__ import annotations

import hashlib
import shutil
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

import forklift_cosim

PACKAGE_ROOT = Path(forklift_cosim.__file__).resolve().parent
# The staged subpackages; the orchestrator is not needed inside an FMU.
STAGED_SUBPACKAGES = ("plant", "controllers", "fmus")
DEFAULT_OUT = Path("build") / "fmus"


@dataclass(frozen=True)
class FmuSpec:
    model_name: str  # the FMU's model name, class name and file stem
    module: str  # forklift_cosim.fmus.<module> defines the class


FMU_SPECS: tuple[FmuSpec, ...] = (
    FmuSpec("ForkliftPlant", "plant"),
    FmuSpec("CurrentLoop", "current_loop"),
    FmuSpec("PID", "pid"),
    FmuSpec("ForkLoop", "fork_loop"),
    FmuSpec("PathLQR", "path_lqr"),
    FmuSpec("PathMPPI", "path_mppi"),
    FmuSpec("PathPID", "path_pid"),
    FmuSpec("PathMPC", "path_mpc"),
)


def _subpackage_dir(name: str) -> Path:
    module = __import__(f"forklift_cosim.{name}", fromlist=["__file__"])
    return Path(module.__file__).resolve().parent


def available_specs() -> tuple[FmuSpec, ...]:
    """The FMUs whose module exists in this checkout."""
    fmus_dir = _subpackage_dir("fmus")
    return tuple(spec for spec in FMU_SPECS if (fmus_dir / f"{spec.module}.py").exists())


def _source_files() -> list[Path]:
    files = [PACKAGE_ROOT / "__init__.py"]
    for name in STAGED_SUBPACKAGES:
        files += sorted(p for p in _subpackage_dir(name).rglob("*.py") if "__pycache__" not in p.parts)
    return files


def source_digest() -> str:
    """A hash of every staged source file, so `make` rebuilds only when they change."""
    digest = hashlib.sha256()
    for path in _source_files():
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _stage_package(dest: Path) -> Path:
    package = dest / "forklift_cosim"
    package.mkdir(parents=True)
    shutil.copy2(PACKAGE_ROOT / "__init__.py", package / "__init__.py")
    for name in STAGED_SUBPACKAGES:
        shutil.copytree(_subpackage_dir(name), package / name,
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return package


REQUIREMENTS = "numpy>=1.24\nscipy>=1.10\n"


def build_fmu(spec: FmuSpec, out_dir: Path, staged_package: Path) -> Path:
    """Build one FMU into out_dir/<ModelName>.fmu and return its path."""
    from pythonfmu.builder import FmuBuilder

    with tempfile.TemporaryDirectory(prefix=f"fcs_{spec.model_name}_") as tmp:
        script = Path(tmp) / f"forklift_cosim_{spec.module}_fmu.py"
        script.write_text(
            f'"""Entry script of the {spec.model_name} FMU (pythonfmu loads it by name)."""\n'
            f"from forklift_cosim.fmus.{spec.module} import {spec.model_name}  # noqa: F401\n"
            "\n"
            "# pythonfmu 0.7 drops one reference to this dict per instantiation; this one is held in\n"
            "# advance and each instance repays it (forklift_cosim.fmus.base._repay_entry_module_reference).\n"
            "_REFERENCE_HELD_FOR_PYTHONFMU = globals()\n"
        )
        requirements = Path(tmp) / "requirements.txt"
        requirements.write_text(REQUIREMENTS)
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
    _check_archive(fmu, spec)
    return fmu


def _check_archive(fmu: Path, spec: FmuSpec) -> None:
    with zipfile.ZipFile(fmu) as archive:
        names = set(archive.namelist())
    for required in ("modelDescription.xml", f"binaries/linux64/{spec.model_name}.so",
                     "resources/forklift_cosim/__init__.py", "resources/requirements.txt"):
        if required not in names:
            raise RuntimeError(f"{fmu}: missing {required}")


def build_all(out_dir: Path = DEFAULT_OUT, names: list[str] | None = None, *, quiet: bool = False) -> list[Path]:
    """Build the named FMUs (default: all) and write a digest stamp next to them."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    specs = available_specs()
    if names:
        by_name = {spec.model_name: spec for spec in specs}
        unknown = [n for n in names if n not in by_name]
        if unknown:
            raise ValueError(f"unknown FMU(s) {unknown}; available: {sorted(by_name)}")
        specs = tuple(by_name[n] for n in names)
    built = []
    with tempfile.TemporaryDirectory(prefix="fcs_stage_") as stage:
        staged = _stage_package(Path(stage))
        for spec in specs:
            built.append(build_fmu(spec, out_dir, staged))
            if not quiet:
                print(f"built {built[-1]}", flush=True)
    (out_dir / "SOURCE_DIGEST").write_text(source_digest() + "\n")
    return built


def is_up_to_date(out_dir: Path = DEFAULT_OUT) -> bool:
    stamp = Path(out_dir) / "SOURCE_DIGEST"
    return (stamp.exists() and stamp.read_text().strip() == source_digest()
            and all((Path(out_dir) / f"{s.model_name}.fmu").exists() for s in available_specs()))
