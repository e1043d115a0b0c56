"""The exit codes, declared once: the command line's (which maps errors to them, cli/commands.py) and
the campaign's worker processes'."""

from __future__ import annotations

from enum import IntEnum


class ExitCode(IntEnum):
    OK = 0
    FAILED = 1  # a run failed, a criterion was not met, or two traces differ
    BAD_INPUT = 2  # a file, an argument, an FMU, a parameter an FMU rejects
    INTERRUPTED = 130  # Ctrl-C (128 + SIGINT), and SIGTERM too (engine/signals.py)


# "terminated": an FMU ended the simulation itself (fmi2Terminated), a normal end
STATUS_CODES = {"ok": ExitCode.OK, "terminated": ExitCode.OK, "failed": ExitCode.FAILED,
                "interrupted": ExitCode.INTERRUPTED}


def for_status(status: str) -> ExitCode:
    """A run's status (RunOutcome.status) as an exit code."""
    return STATUS_CODES[status]


EPILOG_EXIT_CODES = "exit codes: 0 success, 1 a run failed or a criterion was not met, 2 bad input, 130 interrupted"
