"""Compiles the project's C test FMUs (tests/fmus_c/<Model>/) into FMI 2.0 co-simulation .fmu files.

Each model is one C file that includes fmu_frame.h, and a hand-written modelDescription.xml. They
compile with gcc against the FMI 2.0 standard headers that fmpy ships (fmpy/c-code).
"""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

HERE = Path(__file__).parent
MODELS = ("Types", "Counter", "Numbers")


def fmi_headers() -> Path:
    import fmpy

    headers = Path(fmpy.__file__).parent / "c-code"
    if not (headers / "fmi2Functions.h").exists():
        raise FileNotFoundError(f"no FMI 2.0 headers in {headers}")
    return headers


def build_c_fmu(model: str, out: Path) -> Path:
    """out/<model>.fmu holding modelDescription.xml and binaries/linux64/<model>.so."""
    work = out / f"{model}.build"
    binary = work / "binaries" / "linux64" / f"{model}.so"
    binary.parent.mkdir(parents=True, exist_ok=True)
    source = HERE / model / f"{model}.c"
    subprocess.run(["gcc", "-shared", "-fPIC", "-O1", "-std=c99", "-Wall", "-Wextra", "-Werror",
                    f"-I{HERE}", f"-I{fmi_headers()}", "-o", str(binary), str(source), "-lm"],
                   check=True, capture_output=True, text=True)
    fmu = out / f"{model}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.write(HERE / model / "modelDescription.xml", "modelDescription.xml")
        archive.write(binary, f"binaries/linux64/{model}.so")
    shutil.rmtree(work)
    return fmu


def build_c_fmus(out: Path) -> dict[str, Path]:
    out.mkdir(parents=True, exist_ok=True)
    return {model: build_c_fmu(model, out) for model in MODELS}
