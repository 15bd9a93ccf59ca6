"""``teachbot list``: the registered environments, agents, robots and experiments."""

from __future__ import annotations

import argparse
from typing import Any


def cmd_list(args: argparse.Namespace) -> int:
    from teachbot.registry import KINDS, entries

    for kind in KINDS:
        print(f"{kind}s:")
        for name, entry in entries(kind).items():
            extra = f"  [{entry.gym_id}]" if entry.gym_id else ""
            print(f"  {name:<28} {entry.description}{extra}")
    return 0


def add_parser(sub: Any) -> None:
    parser = sub.add_parser("list", help="registered environments, agents, robots and experiments")
    parser.set_defaults(func=cmd_list)
