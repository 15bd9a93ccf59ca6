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
    parser = argparse.ArgumentParser(
        prog="teachbot", description="Teach robots tasks by learning: sim first, then real hardware."
    )
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    names = [info.name for info in pkgutil.iter_modules(__path__)]
    for name in [*FIRST, *(n for n in names if n not in FIRST)]:
        module = importlib.import_module(f"{__name__}.{name}")
        if hasattr(module, "add_parser"):  # commands.common holds helpers only
            module.add_parser(subparsers)
    return parser
