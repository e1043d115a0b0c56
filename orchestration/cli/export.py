"""`forklift-cosim export SYSTEM --ssp FILE.ssp | --osp DIR` (orchestration/interop/)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from forklift_cosim.orchestration.cli.parsing import Subparsers
from forklift_cosim.orchestration.cli.run import FMU_DIR_HELP
from forklift_cosim.orchestration.engine.exit_codes import ExitCode
from forklift_cosim.orchestration.engine.errors import BadInput
from forklift_cosim.orchestration.interop.ssp_export import ENUMERATION_MODES, ENUMERATIONS_AS_INTEGERS, ENUMERATIONS_AS_NAMES


def add_export_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    """Register `export SYSTEM --ssp FILE.ssp | --osp DIR`; its handler returns the exit code."""
    export = subparsers.add_parser(
        "export", help="write a system for other tools (SSP archive or OSP system structure)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Write a system with its FMUs, parameter values, input start values and per-component "
                    "step sizes, for libcosim, fmpy and other SSP tools. libcosim's fixed-step algorithm "
                    "is Jacobi stepping: `forklift-cosim run --jacobi` is the run to compare with.",
        epilog="examples:\n  forklift-cosim export --ssp forklift.ssp\n"
               "  forklift-cosim export my_system.toml --osp osp/ --set plant.payload_mass=800\n"
               "  forklift-cosim export --ssp forklift.ssp --enumerations integers   (for libcosim and Ecos;\n"
               "    in Ecos: EcosSimulation(...).init(parameter_set=\"initialValues\"))\n"
               "  cosim run osp/OspSystemStructure.xml   (libcosim's command line)")
    export.add_argument("system", nargs="?", help="system file (.toml or .ssp), default: the built-in 'forklift'")
    target = export.add_mutually_exclusive_group(required=True)
    target.add_argument("--ssp", metavar="FILE.ssp", type=Path, help="write an SSP 1.0 archive")
    target.add_argument("--osp", metavar="DIR", type=Path,
                        help="write DIR/OspSystemStructure.xml and copies of the FMUs")
    export.add_argument("--enumerations", choices=ENUMERATION_MODES,
                        help="SSP: how FMI Enumerations are written: 'names' (SSP 1.0's ssv:Enumeration, the FMUs "
                             "as built; the default) or 'integers' (FMU copies that declare them as Integers), "
                             "which libcosim and Ecos need: both ignore Enumeration variables (docs/interop.md). "
                             "--osp always writes integers")
    export.add_argument("--set", action="append", metavar="INST.VAR=VALUE",
                        help="set a parameter or an input's start value; repeatable")
    export.add_argument("--stop-time", type=float, metavar="S", help="simulated seconds (default: the system's)")
    from forklift_cosim.orchestration.forklift.roles import TRACKER_KEYS, tracker_names_text

    export.add_argument("--tracker", choices=TRACKER_KEYS, help=f"swap the path tracker ({tracker_names_text()})")
    export.add_argument("--fmu-dir", type=Path, help=FMU_DIR_HELP)
    export.set_defaults(handler=_run_export)
    return export


def _run_export(args: argparse.Namespace) -> int:
    from forklift_cosim.orchestration.engine.execution import fmu_dir_default
    from forklift_cosim.orchestration.forklift.app import ensure_builtin_fmus, prepare_system
    from forklift_cosim.orchestration.interop.ssp_export import export_ssp

    def warn(message: str) -> None:
        print(f"warning: {message}", file=sys.stderr)

    system = prepare_system(args.system, assignments=args.set or [], stop_time=args.stop_time,
                            tracker=args.tracker)
    fmu_dir = args.fmu_dir or fmu_dir_default()
    ensure_builtin_fmus(system, fmu_dir, log=lambda message: print(message, file=sys.stderr))
    from forklift_cosim.orchestration.engine.files import output_dir, output_file

    if args.ssp is not None:
        output_file(args.ssp, "--ssp")
        if args.ssp.suffix.lower() != ".ssp":
            raise BadInput(f"--ssp {args.ssp}: the file name must end in .ssp")
        written = export_ssp(system, args.ssp, fmu_dir=fmu_dir, warn=warn,
                             enumerations=args.enumerations or ENUMERATIONS_AS_NAMES)
    else:
        from forklift_cosim.orchestration.interop.osp import export_osp

        if args.enumerations not in (None, ENUMERATIONS_AS_INTEGERS):
            raise BadInput(f"--enumerations {args.enumerations}: OSP has no Enumeration type; --osp writes them "
                           f"as Integers (--enumerations {ENUMERATIONS_AS_INTEGERS}, the default for --osp)")
        output_dir(args.osp, "--osp")
        written = export_osp(system, args.osp, fmu_dir=fmu_dir, warn=warn)
    print(f"wrote {written}")
    return ExitCode.OK
