"""The forklift-cosim command line.

Exit codes: 0 success; 1 a run failed or a criterion was not met; 2 bad input (a file,
an argument, an FMU); 130 interrupted (Ctrl-C). Heavy modules are imported inside the
handlers so that `--help` is instant.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130

EPILOG = """\
exit codes: 0 success, 1 a run failed or a criterion was not met, 2 bad input, 130 interrupted

examples:
  forklift-cosim demo                              the default cascade on a pallet approach
  forklift-cosim run --stop-time 20 --out run.mcap
  forklift-cosim run my_system.toml --set plant.payload_mass=1500 --set tracker.path=s_curve
  forklift-cosim campaign campaigns/smoke.toml --workers 2
  forklift-cosim trace info run.mcap
  forklift-cosim export --ssp forklift.ssp
"""


def _warn(message: str) -> None:
    print(f"warning: {message}", file=sys.stderr)


def _print_summary(result, trace: Path | None) -> None:
    print(f"status: {result.status}")
    if result.error:
        print(f"error: {result.error}")
    if result.wall_time:
        print(f"simulated {result.sim_time:.2f} s in {result.wall_time:.2f} s "
              f"({result.real_time_factor:.1f}x real time)")
    for key, value in result.metrics.items():
        if key in ("status", "errors"):
            continue
        text = f"{value:.4g}" if isinstance(value, float) else str(value)
        print(f"  {key:28s} {text}")
    if trace is not None:
        print(f"trace: {trace}")


def _exit_code(result) -> int:
    return {"ok": EXIT_OK, "terminated": EXIT_OK, "failed": EXIT_FAILED,
            "interrupted": EXIT_INTERRUPTED}[result.status]


def cmd_build(args) -> int:
    from forklift_cosim.fmus.builder import build_all, is_up_to_date

    if args.if_stale and not args.only and is_up_to_date(Path(args.out)):
        print(f"FMUs in {args.out} are up to date")
        return EXIT_OK
    try:
        build_all(Path(args.out), args.only or None)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return EXIT_OK


def cmd_run(args) -> int:
    from forklift_cosim.orchestration.engine.errors import BadInput
    from forklift_cosim.orchestration.forklift.app import prepare_system, run_system

    from forklift_cosim.orchestration.engine.files import atomic_write, output_file

    if args.fmu_dir is not None and args.fmu_dir.exists() and not args.fmu_dir.is_dir():
        raise BadInput(f"--fmu-dir {args.fmu_dir}: is a file, not a directory of FMUs")
    system = prepare_system(args.system, assignments=args.set or [], stop_time=args.stop_time,
                            tracker=args.tracker, step=args.step)
    trace = None if args.no_trace else Path(args.out or f"runs/{system.name}/trace.mcap")
    metrics = output_file(args.metrics, "--metrics") if args.metrics else None  # checked before the run
    result = run_system(system, trace_path=trace, fmu_dir=args.fmu_dir, jacobi=True if args.jacobi else None,
                        progress=not args.quiet, warn=_warn)
    _print_summary(result, trace)
    if metrics is not None:
        atomic_write(metrics, json.dumps(result.metrics, indent=2, default=str), "--metrics")
    return _exit_code(result)


def cmd_demo(args) -> int:
    from forklift_cosim.orchestration.forklift.demo import run_demo

    return run_demo(Path(args.out), tracker=args.tracker, fmu_dir=args.fmu_dir, warn=_warn)


def build_parser() -> argparse.ArgumentParser:
    from forklift_cosim.orchestration.forklift.roles import TRACKER_KEYS, tracker_names_text

    parser = argparse.ArgumentParser(
        prog="forklift-cosim",
        description="FMI co-simulation of a forklift's motion-control cascade: build the FMUs, run systems "
                    "and campaigns, inspect traces.",
        formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EPILOG)
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    build = commands.add_parser("build", help="build every FMU as DIR/<Model>.fmu",
                                description="Build the FMUs with pythonfmu (units, min/max and state "
                                            "capabilities in modelDescription.xml).")
    build.add_argument("--out", default="build/fmus", help="output directory (default: build/fmus)")
    build.add_argument("--only", nargs="+", metavar="MODEL", help="build only these models, e.g. PID PathLQR")
    build.add_argument("--if-stale", action="store_true",
                       help="do nothing when the FMUs exist and were built from the current sources")
    build.set_defaults(handler=cmd_build)

    fmu_dir_help = "where the built-in FMUs are (default: $FORKLIFT_COSIM_FMU_DIR or build/fmus; built if stale)"

    run = commands.add_parser(
        "run", help="run a system", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Run a system: a TOML system file, an .ssp archive, or (omitted) the built-in "
                    "'forklift' cascade. Writes an MCAP trace and prints the run's metrics.",
        epilog="examples:\n  forklift-cosim run --stop-time 10\n"
               "  forklift-cosim run sys.toml --set plant.payload_mass=1500 --jacobi --out out.mcap")
    run.add_argument("system", nargs="?", help="system file (.toml or .ssp), default: the built-in 'forklift'")
    run.add_argument("--stop-time", type=float, metavar="S", help="simulated seconds (default: the system's)")
    run.add_argument("--step", type=float, metavar="S",
                     help="for an .ssp: the period in seconds of every component it gives no step size for")
    run.add_argument("--out", metavar="FILE.mcap", help="trace file (default: runs/<system>/trace.mcap)")
    run.add_argument("--no-trace", action="store_true", help="do not record a trace")
    run.add_argument("--set", action="append", metavar="INST.VAR=VALUE",
                     help="set a parameter or an input's start value; repeatable")
    run.add_argument("--jacobi", action="store_true",
                     help="Jacobi stepping (libcosim's fixed-step algorithm) instead of Gauss-Seidel")
    run.add_argument("--tracker", choices=TRACKER_KEYS, help=f"swap the path tracker: {tracker_names_text()}")
    run.add_argument("--metrics", metavar="FILE.json", help="also write the metrics as JSON")
    run.add_argument("--fmu-dir", type=Path, help=fmu_dir_help)
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(handler=cmd_run)

    demo = commands.add_parser(
        "demo", help="run the default cascade on a pallet approach with a fork lift",
        description="Run the default system on the pallet_approach path with a fork lift at the end; write "
                    "trace.mcap and summary.png (path against the driven track, errors over time) to --out and "
                    "print a summary.")
    demo.add_argument("--out", default="runs/demo", help="output directory (default: runs/demo)")
    demo.add_argument("--tracker", choices=TRACKER_KEYS, default=None,
                      help=f"path tracker: {tracker_names_text()} (default: lqr)")
    demo.add_argument("--fmu-dir", type=Path, help=fmu_dir_help)
    demo.set_defaults(handler=cmd_demo)

    from forklift_cosim.orchestration.campaign.spec import add_campaign_parser
    from forklift_cosim.orchestration.interop.ssp import add_export_parser
    from forklift_cosim.orchestration.trace.reader import add_trace_parser

    add_campaign_parser(commands)
    add_trace_parser(commands)
    add_export_parser(commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    from forklift_cosim.orchestration.engine.system import BadInput

    from forklift_cosim.orchestration.engine import signals

    try:
        with signals.installed():  # SIGINT and SIGTERM: "interrupted", exit 130, at any moment
            args = build_parser().parse_args(argv)
            return args.handler(args)
    except BadInput as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # `forklift-cosim trace info x.mcap | head`: the reader is gone, so are we
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
