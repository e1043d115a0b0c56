"""Meta-test: every command's --help shows an example, and the choice lists come from the model registry."""

from __future__ import annotations

import argparse

import pytest

from forklift_cosim.orchestration.cli.commands import build_parser
from forklift_cosim.fmus.catalogue import CATALOGUE
from forklift_cosim.orchestration.forklift.roles import TRACKER_KEYS


def _commands(parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()):
    yield prefix, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _commands(sub, prefix + (name,))


COMMANDS = list(_commands(build_parser()))


@pytest.mark.parametrize("path, parser", COMMANDS, ids=[" ".join(p) or "forklift-cosim" for p, _ in COMMANDS])
def test_every_help_has_an_example(path, parser):
    text = parser.format_help()
    assert "example" in text and "forklift-cosim " + " ".join(path) in text, text


def test_the_commands_are_all_reachable_from_one_entry_point():
    assert {p[0] for p, _ in COMMANDS if len(p) == 1} == {"build", "run", "demo", "campaign", "studies", "trace",
                                                          "export"}


@pytest.mark.parametrize("command", ["run", "demo", "export"])
def test_tracker_choices_are_the_registry(command):
    [parser] = [p for path, p in COMMANDS if path == (command,)]
    [action] = [a for a in parser._actions if "--tracker" in a.option_strings]
    assert tuple(action.choices) == TRACKER_KEYS == tuple(e.tracker_key for e in CATALOGUE if e.tracker_key)
    assert {"lqr", "mpc", "mppi", "pid"} <= set(TRACKER_KEYS)


def test_the_commands_come_from_one_table_that_holds_every_command_module_adds():
    """commands.command_table is the one list of commands: every add_<name>_parser of a command module
    is in it, and the parser each adds is the command the table names."""
    import inspect
    import pkgutil

    from forklift_cosim.orchestration import cli
    from forklift_cosim.orchestration.cli.commands import command_table

    table = command_table()
    adders = set()
    for module in pkgutil.iter_modules(cli.__path__):
        imported = __import__(f"{cli.__name__}.{module.name}", fromlist=["_"])
        adders |= {function for name, function in inspect.getmembers(imported, inspect.isfunction)
                   if name.startswith("add_") and name.endswith("_parser") and function.__module__ == imported.__name__}
    assert adders == {add for _, add in table}
    assert [name for name, _ in table] == [path[0] for path, _ in COMMANDS if len(path) == 1]
