"""The ``teachbot`` command: every module in ``teachbot.commands`` that defines
``add_parser(subparsers)`` adds its subcommand (and sets ``func``); ``list``, ``train``, ``eval``,
``experiment`` and ``report`` come first. Nothing imports this module (the top layer).

Bad input exits with code 2 and a message naming the bad value: unknown names, bad config values,
typo'd keys, missing run directories, corrupt checkpoints.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import pkgutil
import sys

_DISK_ERRORS = (errno.EACCES, errno.EPERM, errno.EROFS, errno.ENOSPC, errno.EDQUOT)
#: the subcommands listed first in ``--help`` (the rest follow in alphabetical order)
FIRST = ("listing", "train", "eval", "experiment", "report")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="teachbot", description="Teach robots tasks by learning: sim first, then real hardware."
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    import teachbot.commands as cmds

    names = [info.name for info in pkgutil.iter_modules(cmds.__path__)]
    for name in [*FIRST, *(n for n in names if n not in FIRST)]:
        mod = importlib.import_module(f"teachbot.commands.{name}")
        if hasattr(mod, "add_parser"):  # commands.common holds helpers only
            mod.add_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    from teachbot.config import ConfigError
    from teachbot.errors import UsageError
    from teachbot.extras import MissingExtraError
    from teachbot.io import CheckpointError
    from teachbot.registry import UnknownNameError

    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (
        UsageError,
        ConfigError,
        UnknownNameError,
        CheckpointError,
        FileNotFoundError,
        MissingExtraError,
    ) as e:
        print(f"teachbot {args.command}: error: {e}", file=sys.stderr)
        return 2
    except MemoryError as e:  # numpy names the size: "Unable to allocate 7.3 TiB for an array ..."
        print(f"teachbot {args.command}: error: out of memory (a size too large?): {e}", file=sys.stderr)
        return 2
    except OSError as e:  # read-only folder, full disk, no permission: one line, nothing half-written
        if e.errno not in _DISK_ERRORS:
            raise
        print(f"teachbot {args.command}: error: {e.strerror}: {e.filename or ''}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as e:
        from teachbot.extras import install_hint, missing_message

        if e.name is None or install_hint(e.name) is None:
            raise
        print(f"teachbot {args.command}: error: {missing_message(e.name)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as e:  # only train checkpoints as it goes; other commands say what they kept
        ck = getattr(e, "checkpoint", None)  # teachbot.train.TrainingInterrupted: the file it wrote
        if ck is not None:
            saved = f"last checkpoint saved: {ck}"
        elif args.command == "train":
            saved = "stopped at once: no checkpoint written now (one written earlier, if any, is kept)"
        else:
            saved = "stopped before it finished"
        print(f"\ninterrupted: {saved}", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
