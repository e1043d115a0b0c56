"""`forklift-cosim run [SYSTEM]` and `forklift-cosim demo`: one run of a system (forklift/app.py)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from forklift_cosim.orchestration.cli.parsing import Subparsers
from forklift_cosim.orchestration.engine.exit_codes import ExitCode, for_status

if TYPE_CHECKING:  # the engine is imported when a run starts, not for --help
    from forklift_cosim.orchestration.engine.execution import RunOutcome

FMU_DIR_HELP = ("where the built-in FMUs are (default: $FORKLIFT_COSIM_FMU_DIR, else this installation's "
                "folder in ~/.cache/forklift-cosim, the same from any folder; built if stale)")


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        port = -1
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"'{text}' is not a port number 0..65535")
    return port


def warn(message: str) -> None:
    print(f"warning: {message}", file=sys.stderr)


def print_summary(result: RunOutcome, trace: Path | None) -> None:
    print(f"status: {result.status}")
    if result.error:
        print(f"error: {result.error}")
    for message in result.warnings:
        if "terminate failed" in message:  # reported after the run, not only in the trace
            print(f"warning: {message}", file=sys.stderr)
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


def add_run_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    from forklift_cosim.orchestration.forklift.roles import TRACKER_KEYS, tracker_names_text

    run = subparsers.add_parser(
        "run", help="run a system", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Run a system: a TOML system file, an .ssp archive, or (omitted) the built-in "
                    "'forklift' cascade. Writes an MCAP trace and prints the run's metrics.",
        epilog="examples:\n  forklift-cosim run --stop-time 10\n"
               "  forklift-cosim run sys.toml --set plant.payload_mass=1500 --jacobi --out out.mcap\n"
               "  forklift-cosim run --live --realtime      watch it in Foxglove at ws://localhost:8765")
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
    run.add_argument("--fmu-dir", type=Path, help=FMU_DIR_HELP)
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--live", type=_port, nargs="?", const=8765, metavar="PORT",
                     help="serve the run to Foxglove over its WebSocket protocol on 127.0.0.1:PORT (default 8765; "
                          "0: any free port) while it runs; needs the 'live' extra")
    run.add_argument("--realtime", action="store_true", help="pace the run to the wall clock (default: as fast as it goes)")
    run.set_defaults(handler=cmd_run)
    return run


def cmd_run(args: argparse.Namespace) -> int:
    from forklift_cosim.orchestration.engine.errors import BadInput
    from forklift_cosim.orchestration.engine.files import atomic_write, output_file
    from forklift_cosim.orchestration.forklift.app import prepare_system, run_system

    if args.fmu_dir is not None and args.fmu_dir.exists() and not args.fmu_dir.is_dir():
        raise BadInput(f"--fmu-dir {args.fmu_dir}: is a file, not a directory of FMUs")
    system = prepare_system(args.system, assignments=args.set or [], stop_time=args.stop_time,
                            tracker=args.tracker, step=args.step, warn=warn)
    trace = None if args.no_trace else Path(args.out or f"runs/{system.name}/trace.mcap")
    metrics = output_file(args.metrics, "--metrics") if args.metrics else None  # checked before the run
    live, pacing = None, []
    if args.realtime:
        from forklift_cosim.orchestration.engine.live import RealTimePacer

        pacing = [RealTimePacer()]
    if args.live is not None:
        from forklift_cosim.orchestration.engine.live import LiveServer

        live = LiveServer(args.live)  # LiveUnavailable (bad input) when the SDK is missing or the port taken
        print(f"live: {live.url} (Foxglove: Open connection > Foxglove WebSocket); "
              f"{'paced to real time' if args.realtime else 'free-running'}", flush=True)
    try:
        result = run_system(system, trace_path=trace, fmu_dir=args.fmu_dir, jacobi=True if args.jacobi else None,
                            progress=not args.quiet, warn=warn, extra_observers=pacing, live=live)
    finally:
        if live is not None:
            live.stop()
    print_summary(result, trace)
    if metrics is not None:
        atomic_write(metrics, json.dumps(result.metrics, indent=2, default=str), "--metrics")
    return for_status(result.status)


def add_demo_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    from forklift_cosim.orchestration.forklift.roles import TRACKER_KEYS, tracker_names_text

    demo = subparsers.add_parser(
        "demo", help="run the default cascade on a pallet approach with a fork lift",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Run the default system on the pallet_approach path with a fork lift at the end; write "
                    "trace.mcap, summary.png (path against the driven track, errors over time) and layout.json "
                    "(the Foxglove layout for the trace) to --out and print a summary.",
        epilog="examples:\n  forklift-cosim demo\n  forklift-cosim demo --tracker mppi --out runs/demo_mppi")
    demo.add_argument("--out", default="runs/demo", help="output directory (default: runs/demo)")
    demo.add_argument("--tracker", choices=TRACKER_KEYS, default=None,
                      help=f"path tracker: {tracker_names_text()} (default: lqr)")
    demo.add_argument("--fmu-dir", type=Path, help=FMU_DIR_HELP)
    demo.set_defaults(handler=cmd_demo)
    return demo


def cmd_demo(args: argparse.Namespace) -> int:
    from forklift_cosim.orchestration.forklift.demo import run_demo

    result = run_demo(Path(args.out), tracker=args.tracker, fmu_dir=args.fmu_dir, warn=warn, summary=print_summary)
    return for_status(result.status)


__all__ = ["ExitCode", "add_demo_parser", "add_run_parser", "print_summary", "warn"]
