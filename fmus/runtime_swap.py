"""The FMU's bundled pythonfmu wins over one the host's interpreter imported (cofmupy pulls in 0.6.3).

Run by the FMU loader (fmus/loader/fmu_loader.c) from the FMU's staged copy,
resources/forklift_cosim/fmus/runtime_swap.py, around pythonfmu's fmi2Instantiate: first with
run_name "swap_in", then "swap_out". pythonfmu's instantiation imports the entry script and checks
the slave class against sys.modules["pythonfmu"], so the bundled pythonfmu is put there for the call
and the host's modules are put back after. Each FMU keeps its bundled modules for later.

Only the standard library: this runs before the FMU's own code is importable.
"""

import re
import sys
from pathlib import Path
from types import ModuleType

BUNDLED = str(Path(__file__).resolve().parents[2])  # the FMU's resources/, which holds pythonfmu/
_found = re.search(r"""__version__\s*=\s*["']([^"']+)""",
                   (Path(BUNDLED) / "pythonfmu" / "_version.py").read_text(encoding="utf-8"))
VERSION = _found.group(1) if _found else None
kept = sys.__dict__.setdefault("_forklift_cosim_runtimes", {})  # resources dir -> bundled modules
stash = sys.__dict__.setdefault("_forklift_cosim_foreign", {})


def runtime_modules() -> dict[str, ModuleType]:
    return {name: module for name, module in sys.modules.items()
            if name == "pythonfmu" or name.startswith("pythonfmu.")}


if __name__ == "swap_in":
    loaded = sys.modules.get("pythonfmu")
    if loaded is not None and getattr(loaded, "__version__", None) != VERSION:
        stash[BUNDLED] = runtime_modules()
        for name in stash[BUNDLED]:
            del sys.modules[name]
        sys.modules.update(kept.get(BUNDLED, {}))
elif __name__ == "swap_out" and BUNDLED in stash:
    kept[BUNDLED] = runtime_modules()
    for name in kept[BUNDLED]:
        del sys.modules[name]
    sys.modules.update(stash.pop(BUNDLED))
