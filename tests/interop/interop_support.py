"""Helpers of the interop tests (a module of its own: `conftest` is not importable by name)."""

from __future__ import annotations

import zipfile
from pathlib import Path

DATA = Path(__file__).parent / "data"


def zip_ssp(out: Path, ssd_dir: Path, fmus: dict[str, Path], ssd_text: str | None = None) -> Path:
    """An .ssp of `ssd_dir`'s files (SystemStructure.ssd, resources/*.ssv) plus FMUs at the given entry names."""
    with zipfile.ZipFile(out, "w") as archive:
        for path in sorted(ssd_dir.rglob("*")):
            if path.is_file():
                name = path.relative_to(ssd_dir).as_posix()
                if name == "SystemStructure.ssd" and ssd_text is not None:
                    archive.writestr(name, ssd_text)
                else:
                    archive.write(path, name)
        for entry, fmu in fmus.items():
            archive.write(fmu, entry)
    return out
