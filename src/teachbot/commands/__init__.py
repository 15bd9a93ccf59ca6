"""The ``teachbot`` subcommands: every module here that defines ``add_parser(subparsers)`` adds
its subcommand (and sets ``func``); :func:`build_parser` assembles them (``teachbot.cli`` runs it)."""

from __future__ import annotations

import argparse
import importlib
import pkgutil

#: the subcommands listed first in ``--help`` (the rest follow in alphabetical order)
FIRST = ("listing", "train", "eval", "experiment", "report")


def build_parser() -> argparse.ArgumentParser:
    """The ``teachbot`` parser with every subcommand (importing each command module)."""
    from teachbot.commands.argtypes import Parser

    parser = Parser(
        prog="teachbot", description="Teach robots tasks by learning: sim first, then real hardware."
    )
    # Parser for every subcommand too: no abbreviations, its own usage and "did you mean" on errors
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=Parser)
    names = [info.name for info in pkgutil.iter_modules(__path__)]
    for name in [*FIRST, *(n for n in names if n not in FIRST)]:
        module = importlib.import_module(f"{__name__}.{name}")
        if hasattr(module, "add_parser"):  # commands.common holds helpers only
            module.add_parser(subparsers)
    return parser
