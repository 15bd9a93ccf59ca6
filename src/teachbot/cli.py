"""The ``teachbot`` command: parses the command line (:func:`teachbot.commands.build_parser`), runs
the subcommand's handler and turns bad input into one line and exit code 2. Nothing imports this
module (the top layer).

Bad input exits with code 2 and a message naming the bad value: unknown names, bad config values,
typo'd keys, missing run directories, corrupt checkpoints.
"""

from __future__ import annotations

import errno
import sys

from teachbot.commands import build_parser

_DISK_ERRORS = (errno.EACCES, errno.EPERM, errno.EROFS, errno.ENOSPC, errno.EDQUOT)


def main(argv: list[str] | None = None) -> int:
    from teachbot.config import ConfigError
    from teachbot.errors import UsageError
    from teachbot.extras import MissingExtraError
    from teachbot.io import CheckpointError
    from teachbot.registry import UnknownNameError

    try:
        args = build_parser().parse_args(argv)
    except SystemExit as e:  # --help, or a parse error argparse printed (the subcommand's usage)
        return e.code if isinstance(e.code, int) else 2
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
        checkpoint = getattr(e, "checkpoint", None)  # teachbot.train.TrainingInterrupted: the file it wrote
        if checkpoint is not None:
            saved = f"last checkpoint saved: {checkpoint}"
        elif args.command == "train":
            saved = "stopped at once: no checkpoint written now (one written earlier, if any, is kept)"
        else:
            saved = "stopped before it finished"
        print(f"\ninterrupted: {saved}", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
