"""The `forklift-cosim` command line."""

from forklift_cosim.orchestration.cli.main import main

__all__ = ["main"]
