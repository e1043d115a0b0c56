"""`forklift-cosim trace info|plot|export|diff|layout|recover`: the trace tools (orchestration/trace/)."""

from __future__ import annotations

import argparse
from pathlib import Path

from forklift_cosim.orchestration.cli.parsing import Handler, Subparsers
from forklift_cosim.orchestration.engine.exit_codes import ExitCode
from forklift_cosim.orchestration.engine.errors import TraceError
# The trace modules (mcap, numpy, matplotlib) are imported by the command that uses them: building the
# parser for another command (`run`) should not pay for them.

_TRACE_EXAMPLES = """\
examples:
  forklift-cosim trace info runs/demo/trace.mcap
  forklift-cosim trace plot runs/demo/trace.mcap plant.v tracker.lateral_error --out errors.png
  forklift-cosim trace plot runs/demo/trace.mcap --preset cascade --out cascade.svg
  forklift-cosim trace layout --out runs/demo/layout.json
  forklift-cosim trace export runs/demo/trace.mcap --csv runs/demo/csv
  forklift-cosim trace diff old.mcap new.mcap --tol 1e-9 --signal-tol plant.x=1e-3
  forklift-cosim trace recover runs/demo/trace.mcap.4242.partial
"""


def _signal_tolerance(text: str) -> tuple[str, float]:
    name, equals, value = text.partition("=")
    try:
        tolerance = float(value)
    except ValueError:
        tolerance = -1.0
    if not (equals and name and tolerance >= 0):
        raise argparse.ArgumentTypeError(f"'{text}' is not NAME=TOL with TOL >= 0, e.g. plant.x=1e-3")
    return name, tolerance


def _non_negative(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"'{text}' is not a tolerance >= 0")
    return value


def _command(function: Handler) -> Handler:
    """Run a trace command; an unreadable file is a TraceError, which the CLI reports as bad input."""

    def handler(args: argparse.Namespace) -> int:
        try:
            return function(args)
        except OSError as error:
            raise TraceError(f"trace {args.trace_command}: {error}") from None

    return handler


@_command
def _run_info(args: argparse.Namespace) -> int:
    from forklift_cosim.orchestration.trace.reader import info_text

    print(info_text(args.file))
    return ExitCode.OK


@_command
def _run_plot(args: argparse.Namespace) -> int:
    from forklift_cosim.orchestration.forklift.layout import PLOT_PRESETS
    from forklift_cosim.orchestration.trace.plots import plot as plot_signals, plot_path

    plot_path(Path(args.file), args.out)  # a bad --out is refused before the trace is read
    out = plot_signals(args.file, preset=args.preset, signals=args.signals, patterns=args.patterns or (),
                       out=args.out, named=PLOT_PRESETS)
    print(f"wrote {out}")
    return ExitCode.OK


@_command
def _run_layout(args: argparse.Namespace) -> int:
    from forklift_cosim.orchestration.forklift.layout import foxglove_layout, trace_layout, write_layout
    from forklift_cosim.orchestration.trace.reader import Trace

    layout = trace_layout(Trace(args.trace)) if args.trace else foxglove_layout()
    print(f"wrote {write_layout(args.out, layout)}")
    return ExitCode.OK


@_command
def _run_export(args: argparse.Namespace) -> int:
    from forklift_cosim.orchestration.trace.reader import export

    for path in export(args.file, args.dir, "parquet" if args.parquet else "csv"):
        print(f"wrote {path}")
    return ExitCode.OK


@_command
def _run_diff(args: argparse.Namespace) -> int:
    from forklift_cosim.orchestration.engine.system import suggest
    from forklift_cosim.orchestration.trace.compare import diff
    from forklift_cosim.orchestration.trace.reader import Trace

    tolerances = {"*": args.tol, **dict(args.signal_tol)}
    trace_a = Trace(args.a)
    known = set(trace_a.components()) | {f"{c}.{v}" for c in trace_a.components() for v in trace_a.variables(c)}
    for name, _ in args.signal_tol:
        if name not in known:
            raise TraceError(f"--signal-tol {name}: {args.a} has no signal or component '{name}'"
                             f"{suggest(name, known)}")
    result = diff(args.a, args.b, tolerances, args.signal or None)
    print(result.text())
    return ExitCode.OK if result.ok else ExitCode.FAILED


@_command
def _run_recover(args: argparse.Namespace) -> int:
    from forklift_cosim.orchestration.trace.recover import recover

    recovered = recover(args.file, args.out, keep=args.keep)
    print(f"wrote {recovered.path}: {recovered.messages} messages up to t = {recovered.end_s:.6g} s, "
          f"status killed")
    for path in recovered.removed:
        print(f"removed {path}")
    return ExitCode.OK


def _add_recover_parser(commands: Subparsers) -> None:
    recover_parser = commands.add_parser(
        "recover", help="write a killed run's unfinished trace as a complete one",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="A run killed outright (SIGKILL, out of memory) leaves its trace as TRACE.PID.partial, "
                    "without summary, its last chunk cut off. This writes what it holds, up to its last "
                    "complete message, as a complete trace with status 'killed' and a warning on /events, "
                    "then removes the .partial and the dead run's lock (docs/traces.md).",
        epilog="examples:\n  forklift-cosim trace recover runs/demo/trace.mcap.4242.partial   (writes runs/demo/trace.mcap)\n"
               "  forklift-cosim trace recover trace.mcap.4242.partial --out killed.mcap --keep")
    recover_parser.add_argument("file", help="the unfinished trace (.partial)")
    recover_parser.add_argument("--out", metavar="FILE", type=Path,
                                help="the trace to write (default: FILE without .PID.partial; never overwritten)")
    recover_parser.add_argument("--keep", action="store_true", help="keep the .partial file")
    recover_parser.set_defaults(handler=_run_recover)


def _add_info_parser(commands: Subparsers) -> None:
    info = commands.add_parser(
        "info", help="summarise a trace", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Print a trace's status, duration, metadata, attachments, channels with message "
                    "counts and rates, and its warnings and errors.",
        epilog="example:\n  forklift-cosim trace info runs/demo/trace.mcap")
    info.add_argument("file", help="MCAP trace")
    info.set_defaults(handler=_run_info)


def _add_plot_parser(commands: Subparsers) -> None:
    plot_parser = commands.add_parser(
        "plot", help="plot signals against time into a PNG or SVG",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Plot signals against time, one axis each; warnings and errors are marked, and a failed "
                    "or unfinished trace is drawn up to its end with the end and the error marked. Presets: "
                    "'cascade' (the panels of the Foxglove layout, next to the x-y track over the path and "
                    "pallet) and one per component (its every signal). Without signals, preset or pattern: "
                    "'cascade' where the trace has its signals.",
        epilog="examples:\n  forklift-cosim trace plot trace.mcap\n"
               "  forklift-cosim trace plot trace.mcap plant.v speed_pid.u --out speed.png\n"
               "  forklift-cosim trace plot trace.mcap --preset cascade --out cascade.svg\n"
               "  forklift-cosim trace plot trace.mcap --preset steer_current\n"
               "  forklift-cosim trace plot trace.mcap --signals 'plant.*current' '*.i_ref'")
    plot_parser.add_argument("file", help="MCAP trace")
    plot_parser.add_argument("signals", nargs="*", metavar="SIGNAL", help="component.variable, e.g. plant.v")
    plot_parser.add_argument("--preset", metavar="NAME", help="cascade, or a component's name")
    plot_parser.add_argument("--signals", dest="patterns", nargs="+", metavar="GLOB",
                             help="signals matching these fnmatch patterns on component.variable, e.g. 'plant.*current'")
    plot_parser.add_argument("--out", metavar="FILE",
                             help="output image, .png, .svg or .pdf (default: the trace's name with .png)")
    plot_parser.set_defaults(handler=_run_plot)


def _add_layout_parser(commands: Subparsers) -> None:
    layout_parser = commands.add_parser(
        "layout", help="write the Foxglove layout for the default cascade",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Write a Foxglove layout (JSON, for Foxglove's layout import): a 3D view following "
                    "the truck with the path and pallet, plots of e_y and e_theta, steer angle against its "
                    "reference and limits, speed, each current loop's current and voltage, fork height, tip "
                    "margin, and a log of /events. With --trace, its limits and current loops come from that trace.",
        epilog="examples:\n  forklift-cosim trace layout --out layout.json\n"
               "  forklift-cosim trace layout --trace runs/demo/trace.mcap --out runs/demo/layout.json")
    layout_parser.add_argument("--out", metavar="FILE", default="layout.json", help="output file (default: layout.json)")
    layout_parser.add_argument("--trace", metavar="FILE", help="take the limits and the current loops from this trace")
    layout_parser.set_defaults(handler=_run_layout)


def _add_export_parser(commands: Subparsers) -> None:
    export_parser = commands.add_parser(
        "export", help="write each component's signals to CSV or Parquet",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Write one file per component into DIR, columns t [s] then its inputs and outputs.",
        epilog="examples:\n  forklift-cosim trace export trace.mcap --csv out/csv\n"
               "  forklift-cosim trace export trace.mcap --parquet out/parquet")
    export_parser.add_argument("file", help="MCAP trace")
    formats = export_parser.add_mutually_exclusive_group(required=True)
    formats.add_argument("--csv", action="store_true", help="CSV files <component>.csv")
    formats.add_argument("--parquet", action="store_true", help="Parquet files <component>.parquet (units as field metadata)")
    export_parser.add_argument("dir", help="output directory (created if missing)")
    export_parser.set_defaults(handler=_run_export)


def _add_diff_parser(commands: Subparsers) -> None:
    diff_parser = commands.add_parser(
        "diff", help="compare the signals of two traces", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Report the largest absolute difference of every signal between traces A and B. Times "
                    "are matched exactly when equal, else B is interpolated onto A's times. Exit 0 when all "
                    "are within tolerance, 1 when a signal differs beyond it (or exists in one trace only, "
                    "or the time ranges differ), 2 on bad input.",
        epilog="examples:\n  forklift-cosim trace diff a.mcap b.mcap\n"
               "  forklift-cosim trace diff a.mcap b.mcap --tol 1e-6 --signal-tol plant.x=1e-3 --signal-tol tracker=1e-2\n"
               "  forklift-cosim trace diff a.mcap b.mcap --signal plant.v --signal tracker")
    diff_parser.add_argument("a", metavar="A", help="reference trace")
    diff_parser.add_argument("b", metavar="B", help="trace to compare")
    diff_parser.add_argument("--tol", type=_non_negative, default=0.0, metavar="X",
                             help="absolute tolerance for every signal (default 0: exact)")
    diff_parser.add_argument("--signal-tol", type=_signal_tolerance, action="append", default=[], metavar="NAME=X",
                             help="tolerance for one signal (component.variable) or a whole component; repeatable")
    diff_parser.add_argument("--signal", action="append", metavar="NAME",
                             help="compare only this signal or component; repeatable (default: all)")
    diff_parser.set_defaults(handler=_run_diff)


def add_trace_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    """Register `trace info|plot|export|diff|layout|recover` on an argparse subparsers object.

    Each command sets `args.handler`, which returns the exit code: 0 ok, 1 traces differ
    beyond tolerance (diff), 2 bad input (missing or corrupt file, unknown signal).
    """
    trace = subparsers.add_parser(
        "trace", help="inspect MCAP traces (info, plot, export, diff, layout, recover)",
        description="Inspect the MCAP traces that runs write. Foxglove opens them too.",
        epilog=_TRACE_EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = trace.add_subparsers(dest="trace_command", metavar="COMMAND", required=True)
    _add_info_parser(commands)
    _add_plot_parser(commands)
    _add_layout_parser(commands)
    _add_export_parser(commands)
    _add_diff_parser(commands)
    _add_recover_parser(commands)
    return trace

