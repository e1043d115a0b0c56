"""The forklift-cosim command line: the one entry point, with one module per command.

Exit codes (engine/exit_codes.py): 0 success; 1 a run failed or a criterion was not met; 2 bad
input (a file, an argument, an FMU); 130 interrupted (Ctrl-C). Errors are mapped to them
here, once. Heavy modules are imported inside the handlers so that `--help` is instant.
"""

from __future__ import annotations

import argparse
import sys
from typing import NoReturn

from forklift_cosim.orchestration.cli.parsing import AddParser
from forklift_cosim.orchestration.engine.exit_codes import EPILOG_EXIT_CODES, ExitCode

EPILOG = f"""\
{EPILOG_EXIT_CODES}

examples:
  forklift-cosim demo                              the default cascade on a pallet approach
  forklift-cosim run --stop-time 20 --out run.mcap
  forklift-cosim run my_system.toml --set plant.payload_mass=1500 --set tracker.path=s_curve
  forklift-cosim campaign smoke --workers 2         a shipped campaign (or a campaign file)
  forklift-cosim studies --claim c02_derivative_kick
  forklift-cosim trace info run.mcap
  forklift-cosim export --ssp forklift.ssp
"""


class OneLineParser(argparse.ArgumentParser):
    """A usage error is one line naming the flag (its subcommands' parsers are of this class too),
    exit 2 like every bad input; the usage is in --help."""

    def error(self, message: str) -> NoReturn:
        self.exit(ExitCode.BAD_INPUT, f"error: {self.prog}: {message} (see {self.prog} --help)\n")


def command_table() -> tuple[tuple[str, AddParser], ...]:
    """The commands, in the order --help lists them, each with the function that adds its parser: the
    one table of them (a new command is its module's add_<name>_parser and a line here; a test checks
    that every such function of the command modules is in it)."""
    from forklift_cosim.orchestration.cli import build, campaign, export, run, studies, trace

    return (("build", build.add_build_parser), ("run", run.add_run_parser), ("demo", run.add_demo_parser),
            ("campaign", campaign.add_campaign_parser), ("studies", studies.add_studies_parser),
            ("trace", trace.add_trace_parser), ("export", export.add_export_parser))


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="forklift-cosim",
        description="FMI co-simulation of a forklift's motion-control cascade: build the FMUs, run systems "
                    "and campaigns, inspect traces.",
        formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EPILOG)
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, add_parser in command_table():
        added = add_parser(commands)
        assert commands.choices.get(name) is added, f"{add_parser.__name__} adds no command '{name}'"
    return parser


def main(argv: list[str] | None = None) -> int:
    from forklift_cosim.orchestration.cli.blas import one_blas_thread

    one_blas_thread()  # before anything imports numpy
    from forklift_cosim.orchestration.engine import signals

    try:
        with signals.installed():  # SIGINT and SIGTERM: "interrupted", exit 130, at any moment
            args = build_parser().parse_args(argv)
            return int(args.handler(args))
    except BrokenPipeError:  # `forklift-cosim trace info x.mcap | head`: the reader is gone, so are we
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return ExitCode.OK
    except (Exception, KeyboardInterrupt) as error:
        code = for_error(error)
        if code is None:
            return _report_unexpected(error)
        print("interrupted" if code == ExitCode.INTERRUPTED else f"error: {error}", file=sys.stderr)
        return code


def for_error(error: BaseException) -> ExitCode | None:
    """The exit code of an error the command line reports in one line, or None (a bug: let it raise)."""
    from forklift_cosim.orchestration.engine.errors import BadInput, RunInterrupted, TraceError
    from forklift_cosim.plant.params import ParameterError

    if isinstance(error, (BadInput, TraceError, ParameterError)):
        return ExitCode.BAD_INPUT
    if isinstance(error, (KeyboardInterrupt, RunInterrupted)):
        return ExitCode.INTERRUPTED
    return None


def _report_unexpected(error: BaseException) -> int:
    """One line for the user, the traceback in a file for the bug report: no traceback on the terminal."""
    import tempfile
    import traceback

    with tempfile.NamedTemporaryFile("w", prefix="forklift-cosim-error-", suffix=".txt", delete=False) as log:
        traceback.print_exception(error, file=log)
    print(f"error: {type(error).__name__}: {error}\n(unexpected: the traceback is in {log.name}; "
          "please include it when you report this)", file=sys.stderr)
    return ExitCode.FAILED


if __name__ == "__main__":
    sys.exit(main())
