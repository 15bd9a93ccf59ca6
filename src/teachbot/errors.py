"""Error types shared by many layers (the core: importing this module imports nothing else)."""

from __future__ import annotations


class UsageError(Exception):
    """Bad user input: the command line prints it without a traceback and exits with code 2."""


class SettingError(UsageError, ValueError):
    """A component (env, robot) refused one of its settings (``start='nowhere': must be one of
    ...``): a ValueError to library callers, one line and exit 2 on the command line."""
