"""What every command module of the command line shares: the types of the parsers it adds itself
to (commands.py's table calls each module's add_<command>_parser) and the argument types."""

from __future__ import annotations

import argparse
from typing import Callable

Subparsers = argparse._SubParsersAction  # the `add_subparsers()` object a command adds its parser to
AddParser = Callable[[Subparsers], argparse.ArgumentParser]
Handler = Callable[[argparse.Namespace], int]  # a command's `args.handler`: the exit code


def positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text}")
    return value
