"""Shared fixtures: the FMUs are built once per test session (or reused when up to date)."""

from __future__ import annotations

import contextlib
import fcntl
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from forklift_cosim.orchestration.cli.blas import one_blas_thread

# One BLAS thread per process, as the command line runs (cli/blas.py), set before numpy loads: in the xdist
# workers, which call the laws directly, and in every subprocess, which inherits it. OpenBLAS's threads
# spinning against the other worker on two cores cost up to ten times the CPU on the laws' tiny matrices
# (PathMPCTracker's construction, DARE and expm: 1.6 s -> 0.17 s of CPU, measured on the shared machine).
one_blas_thread()

# Ctrl-C as a terminal delivers it: a shell starts a background job (`make test &`, some CI runners) with
# SIGINT ignored, and Python then installs no KeyboardInterrupt handler, so the signal tests would test
# the inherited disposition instead of ours (measured: two failures in a fresh clone run as `make test &`).
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


def workers_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The temporary root the xdist workers of this session share (this process's own without xdist)."""
    root = tmp_path_factory.getbasetemp()
    return root.parent if os.environ.get("PYTEST_XDIST_WORKER") else root


@contextlib.contextmanager
def one_worker_at_a_time(out: Path) -> Iterator[None]:
    """An exclusive lock beside `out` (out.lock) across the workers: what one builds there, the others then find."""
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out.parent / f"{out.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        yield


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory) -> Path:
    """A directory holding every built FMU, built from the current sources.

    `make test` passes FORKLIFT_COSIM_FMU_DIR, built just before by `forklift-cosim build --if-stale`;
    without it the FMUs are built into a temporary directory.
    """
    from forklift_cosim.fmus.builder import build_all, is_up_to_date

    configured = os.environ.get("FORKLIFT_COSIM_FMU_DIR")
    if configured and is_up_to_date(Path(configured)):
        return Path(configured)
    out = tmp_path_factory.mktemp("fmus")
    build_all(out, quiet=True)
    return out


@pytest.fixture(scope="session")
def python_fmu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Every model as its Python FMU (fmu_dir holds the native ones where a model has a twin): the twin
    tests' reference, and the cheap Python FMUs (PID first) for the tests of the Python FMUs' loader.

    Built once for all xdist workers (a lock in their shared temporary root), and kept beside
    FORKLIFT_COSIM_FMU_DIR while the sources do not change (`make test`): each worker built its own,
    3-4 s of CPU per build of the six (measured). Every model is built, so that the folder is up to date
    as a build folder: a `run --fmu-dir` on it (test_signals) found PathMPC missing, and rebuilt every
    FMU in place while the other worker read them (a BadZipFile in a fresh clone's first session)."""
    from forklift_cosim.fmus.builder import is_up_to_date

    configured = os.environ.get("FORKLIFT_COSIM_FMU_DIR")
    out = Path(configured).parent / "fmus-python-twins" if configured else workers_root(tmp_path_factory) / "python_fmus"
    with one_worker_at_a_time(out):  # the other worker waits while one builds
        if not is_up_to_date(out, "python"):  # its digest stamp, and every model's FMU
            # In a fresh process: a test of this worker may have run a Python FMU in-process, whose bundled
            # pythonfmu (no export library) is then the worker's `pythonfmu`, and building needs the installed one.
            subprocess.run([sys.executable, "-c",
                            "from forklift_cosim.orchestration.cli import main; raise SystemExit(main())",
                            "build", "--kind", "python", "--out", str(out)],
                           check=True, capture_output=True, text=True, timeout=600)
    return out


@pytest.fixture(scope="session")
def python_fmus(fmu_dir, python_fmu_dir) -> dict[str, Path]:
    """Every model's Python FMU (model name -> .fmu): the Python twins of the native ones, the rest
    from fmu_dir. For the tests of the Python FMUs' loader, requirements and versions."""
    from forklift_cosim.fmus.builder import available_specs

    return {spec.model_name: (python_fmu_dir if (python_fmu_dir / f"{spec.model_name}.fmu").exists() else fmu_dir)
            / f"{spec.model_name}.fmu" for spec in available_specs()}


@pytest.fixture(scope="session")
def c_fmus(tmp_path_factory) -> dict[str, Path]:
    """The project's own C test FMUs (tests/fmus_c), compiled with gcc for this session: name -> .fmu.
    Compiled once for all xdist workers, in their shared temporary root (each compiled its own: ~0.9 s)."""
    import shutil

    if shutil.which("gcc") is None:
        pytest.skip("gcc is not installed")
    from fmus_c.build import MODELS, build_c_fmus

    out = workers_root(tmp_path_factory) / "c_fmus"  # new each session
    with one_worker_at_a_time(out):  # the other worker waits while one compiles
        if not (out / "COMPLETE").exists():
            build_c_fmus(out)
            (out / "COMPLETE").write_text("")
    return {model: out / f"{model}.fmu" for model in MODELS}


@pytest.fixture(autouse=True)
def _fmu_logger_armed():
    """fmpy.simulate_fmu leaves fmpy's one native logging target pointing at a freed logger; a later
    test whose FMU logs through fmpy's default callbacks would then segfault its worker. Re-arm it
    after every test (engine.simulators.arm_fmu_logger)."""
    yield
    from forklift_cosim.orchestration.engine.simulators import arm_fmu_logger

    arm_fmu_logger()


# The modules whose single tests take longest (tools/suite_profile.py), longest first. They run first:
# with `--dist worksteal` (pyproject addopts) the first worker starts on them, and the other, done with
# its half of short ones, takes over half of what is left; no long test is left to run alone at the end.
LONG_MODULES = (  # measured at 66 s of pytest (docs/testing.md): each has a test of 1 s or more
    "integration/test_campaign_runs.py",
    "unit/test_mppi.py",
    "unit/test_live.py",
    "integration/test_viewing.py",
    "integration/test_studies.py",
    "unit/test_mpc.py",
    "integration/test_signals.py",
    "cli/test_live_cli.py",
    "integration/test_lock.py",
    "integration/test_kill_recovery.py",
    "integration/test_process_health.py",
    "interop/test_c_host.py",
    "unit/test_layers.py",
    "unit/test_path_tracking_dynamic.py",
    "unit/test_fmu_requirements.py",
)


@pytest.hookimpl(trylast=True)  # after pytest's own reordering by fixture scope
def pytest_collection_modifyitems(items):
    tests = Path(__file__).parent
    rank = {name: i for i, name in enumerate(LONG_MODULES)}

    def key(item):
        try:
            return rank.get(item.path.relative_to(tests).as_posix(), len(rank))
        except ValueError:
            return len(rank)

    items.sort(key=key)  # stable: the order within a module stays
