"""The `forklift-cosim` command line (cli/commands.py): one module per command."""

from forklift_cosim.orchestration.cli.commands import main

__all__ = ["main"]
