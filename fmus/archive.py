"""Writing an FMU archive: reproducible entries, and a rename into place that concurrent builds survive."""

from __future__ import annotations

import os
import zipfile
from pathlib import Path


def write_fmu(fmu: Path, entries: dict[str, bytes]) -> None:
    """Write the entries (archive name -> bytes) as the zip `fmu`, replacing any earlier one atomically.

    Fixed dates and modes make equal sources give equal archives. The temporary name is this process's:
    two processes building into one folder at once (runs that each find the FMUs missing) each rename a
    whole archive into place, where one shared temporary name had one of them find it gone."""
    temporary = fmu.with_name(f"{fmu.name}.{os.getpid()}.tmp")
    try:
        with zipfile.ZipFile(temporary, "w", zipfile.ZIP_DEFLATED) as archive:
            for name in sorted(entries):
                info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                archive.writestr(info, entries[name])
        temporary.replace(fmu)
    finally:
        temporary.unlink(missing_ok=True)
