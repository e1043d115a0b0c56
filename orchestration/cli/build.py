"""`forklift-cosim build`: build every FMU (fmus/builder.py)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from forklift_cosim.orchestration.engine.exit_codes import ExitCode


def add_build_parser(subparsers) -> argparse.ArgumentParser:
    build = subparsers.add_parser(
        "build", help="build every FMU as DIR/<Model>.fmu", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Build the FMUs with pythonfmu (units, min/max and state capabilities in modelDescription.xml).",
        epilog="examples:\n  forklift-cosim build --out build/fmus --if-stale\n"
               "  forklift-cosim build --only PID PathLQR")
    build.add_argument("--out", default="build/fmus", help="output directory (default: build/fmus)")
    build.add_argument("--only", nargs="+", metavar="MODEL", help="build only these models, e.g. PID PathLQR")
    build.add_argument("--if-stale", action="store_true",
                       help="do nothing when the FMUs exist and were built from the current sources")
    build.set_defaults(handler=cmd_build)
    return build


def cmd_build(args) -> int:
    from forklift_cosim.fmus.builder import build_all, is_up_to_date

    if args.if_stale and not args.only and is_up_to_date(Path(args.out)):
        print(f"FMUs in {args.out} are up to date")
        return ExitCode.OK
    try:
        build_all(Path(args.out), args.only or None)
    except ValueError as error:  # an unknown model name in --only
        print(f"error: {error}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    return ExitCode.OK
