"""`forklift-cosim build`: build every FMU (fmus/builder.py)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from forklift_cosim.orchestration.cli.parsing import Subparsers
from forklift_cosim.orchestration.engine.exit_codes import ExitCode


def add_build_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    build = subparsers.add_parser(
        "build", help="build every FMU as DIR/<Model>.fmu", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Build the FMUs. By default (--kind native) the models that have a native twin (CurrentLoop, "
                    "PID, ForkLoop) are C99 FMUs that need no Python at run time, compiled with the system's cc "
                    "for linux64, and for win64 and darwin64 too when the ziglang package is installed; the other "
                    "models are Python FMUs (pythonfmu). --kind python builds every model as its Python FMU, the "
                    "reference the native twins are tested against.",
        epilog="examples:\n  forklift-cosim build --out build/fmus --if-stale\n"
               "  forklift-cosim build --only PID PathLQR\n"
               "  forklift-cosim build --kind python --out build/fmus-python\n"
               "  forklift-cosim run --fmu-dir build/fmus-python    # a run on the Python FMUs")
    build.add_argument("--out", type=Path, help="output directory (default: $FORKLIFT_COSIM_FMU_DIR or this "
                                                "installation's folder in ~/.cache/forklift-cosim, where run, "
                                                "campaign and the others look)")
    build.add_argument("--only", nargs="+", metavar="MODEL", help="build only these models, e.g. PID PathLQR")
    build.add_argument("--kind", choices=("native", "python"), default=None,
                       help="native: C99 twins where they exist, Python FMUs for the rest; python: every model as "
                            "a Python FMU (default: native; with --only, the kind DIR was built with)")
    build.add_argument("--if-stale", action="store_true",
                       help="do nothing when the FMUs exist and were built from the current sources")
    build.set_defaults(handler=cmd_build)
    return build


def cmd_build(args: argparse.Namespace) -> int:
    from forklift_cosim.fmus.builder import DEFAULT_KIND, build_all, is_up_to_date
    from forklift_cosim.fmus.native_build import NativeBuildError
    from forklift_cosim.orchestration.engine.execution import fmu_dir_default
    from forklift_cosim.orchestration.engine.files import output_dir

    out = args.out if args.out is not None else fmu_dir_default()
    kind = args.kind or (None if args.only else DEFAULT_KIND)
    if args.if_stale and not args.only and is_up_to_date(out, kind):
        print(f"FMUs in {out} are up to date ({kind})")
        return ExitCode.OK
    output_dir(out, "--out")  # BadInput (exit 2) for a folder it cannot create or write into
    try:
        build_all(out, args.only or None, kind=kind)
    except ValueError as error:  # an unknown model name in --only
        print(f"error: {error}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    except NativeBuildError as error:  # no C compiler, or one that refused the sources
        print(f"error: {error}", file=sys.stderr)
        return ExitCode.FAILED
    return ExitCode.OK
