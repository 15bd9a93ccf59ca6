"""Error types shared by many layers (the core: importing this module imports nothing else)."""

from __future__ import annotations


class UsageError(Exception):
    """Bad user input: the command line prints it without a traceback and exits with code 2."""
