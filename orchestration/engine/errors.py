"""The one error hierarchy of the engine and its application.

Each class says what went wrong, not how to exit: the command line maps them to exit codes
once (cli/commands.py's for_error; the codes are engine/exit_codes.py's). Messages name the file
or flag and the key.
"""

from __future__ import annotations


class CosimError(Exception):
    """Base of every error this package raises on purpose."""


class BadInput(CosimError, ValueError):
    """Bad input from the user: a file, an argument or an FMU. The CLI exits with code 2."""


class SimulationError(CosimError, RuntimeError):
    """A simulator failed during the run. Names the instance, what failed and the time."""

    def __init__(self, instance: str, message: str, time: float | None = None, variable: str | None = None):
        self.instance = instance
        self.time = time
        self.variable = variable
        where = f" at t={time:.9g} s" if time is not None else ""
        super().__init__(f"{instance}{where}: {message}")


class SimulationTerminated(CosimError):
    """A simulator ended the simulation itself (fmi2Discard with fmi2Terminated): the run ends at `time`."""

    def __init__(self, instance: str, message: str, time: float):
        self.instance = instance
        self.time = time
        super().__init__(f"{instance} at t={time:.9g} s: {message}")


class RunFailed(CosimError, RuntimeError):
    """The run stopped on a simulator failure; the observers were finished with 'failed'."""

    def __init__(self, error: SimulationError):
        super().__init__(str(error))
        self.error = error


class RunInterrupted(CosimError, RuntimeError):
    """The run was interrupted (Ctrl-C); the observers were finished with 'interrupted'."""


class ObserverFailed(CosimError, RuntimeError):
    """An observer could not finish (e.g. the recorder could not close its trace): the run fails."""

    def __init__(self, failures: list[str]):
        super().__init__("; ".join(failures))
        self.failures = failures


class TraceError(CosimError):
    """A trace is missing, unreadable, or lacks what was asked for; the message names the file."""
