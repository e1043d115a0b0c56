"""What the FMU loader checks in Python before pythonfmu instantiates the FMU.

Run by the loader (fmus/loader/fmu_loader.c) from the FMU's staged copy,
resources/forklift_cosim/fmus/preflight.py, with runpy and these globals: `model` (the model
identifier), `verbose` (the host's debug logging), `embedded` (1: the loader started this
interpreter, in a C host) and `libpython`. It imports the FMU's entry module the way pythonfmu
would, and leaves one line in sys._forklift_cosim_message when that fails ("" when it works): the missing module, the
FMU, the interpreter and the pip command that installs the FMU's own requirement for it
(resources/requirements.txt). pythonfmu would report it as "Fatal py exception encountered: [ctor]
findClass" and the exception's repr. A traceback is added only with debug logging on.

Only the standard library: this runs before the FMU's code is known to import.
"""

import importlib
import sys
import traceback
from pathlib import Path

MINIMUM_PYTHON = (3, 11)  # pyproject.toml's requires-python: the FMU's code needs tomllib and 3.11 syntax
RESOURCES = Path(__file__).resolve().parents[2]
REQUIREMENTS = RESOURCES / "requirements.txt"


def interpreter(is_embedded: bool) -> str:
    """The command that runs this interpreter: what pip must be run with."""
    version = f"{sys.version_info.major}.{sys.version_info.minor}"
    if is_embedded:  # sys.executable is the C host: name the Python of the loaded libpython's home
        candidate = Path(sys.base_prefix) / "bin" / f"python{version}"
        return str(candidate) if candidate.exists() else f"python{version}"
    return sys.executable or f"python{version}"


def requirement_of(module: str) -> str | None:
    """The FMU's requirement line that provides `module` (`numpy>=2.3,<3  # imports numpy`)."""
    try:
        lines = REQUIREMENTS.read_text(encoding="utf-8").splitlines()
    except OSError:
        return None
    for line in lines:
        spec, _, comment = line.partition("#")
        names = comment.strip().removeprefix("imports").replace(",", " ").split()
        if spec.strip() and module in names:
            return spec.strip()
    return None


def problem(model: str, verbose: bool, is_embedded: bool, libpython: str) -> str | None:
    version = ".".join(map(str, sys.version_info[:3]))
    where = f"{interpreter(is_embedded)} (Python {version}" + (f", {libpython})" if is_embedded else ")")
    if sys.version_info[:2] < MINIMUM_PYTHON:
        return (f"{model} FMU: its code needs Python {'.'.join(map(str, MINIMUM_PYTHON))} or newer, and this host runs "
                f"{where}")
    resources = str(RESOURCES)
    if resources not in sys.path:
        sys.path.insert(0, resources)  # as pythonfmu does before its import
    try:
        entry = (RESOURCES / "slavemodule.txt").read_text(encoding="utf-8").strip()
        importlib.import_module(entry)
    except ModuleNotFoundError as error:
        missing = (error.name or "").partition(".")[0]
        if not missing or missing == "forklift_cosim":
            return f"{model} FMU: its code in {resources} is incomplete: {error}"
        requirement = requirement_of(missing)
        install = requirement or missing
        listed = "" if requirement else f" (not among the FMU's requirements in {REQUIREMENTS})"
        return (f"{model} FMU: the Python module '{missing}' is missing in {where}; install it with: "
                f"{interpreter(is_embedded)} -m pip install '{install}'{listed}")
    except Exception as error:  # an ImportError of the entry script, a bug: its message, on one line
        text = " ".join(str(error).split())
        message = f"{model} FMU: importing its code failed: {type(error).__name__}: {text}"
        if verbose:
            message += "\n" + "".join(traceback.format_exc())
        return message
    return None


if __name__ == "forklift_cosim_preflight":
    try:
        sys._forklift_cosim_message = problem(  # type: ignore[attr-defined]
            globals().get("model", "?"), bool(globals().get("verbose")), bool(globals().get("embedded")),
            globals().get("libpython", "")) or ""
    except BaseException as error:  # noqa: BLE001 - nothing may escape into the host's PyRun
        sys._forklift_cosim_message = f"the FMU loader's check failed: {type(error).__name__}: {error}"  # type: ignore[attr-defined]
