"""Checked command-line values and the parser every ``teachbot`` command uses.

:class:`Parser`: no abbreviations (``--step`` is not ``--steps``), a parse error prints the
*subcommand's* usage with "did you mean" for a misspelt option or subcommand. The ``type=``
functions refuse a bad value while parsing, naming it (``argument --seed: -1: must be an integer
in 0..4294967295``), so nothing starts (no folder, no robot, no training) before every value is checked.
"""

from __future__ import annotations

import argparse
import difflib
import math
import os
import sys
from collections.abc import Callable
from typing import Any, NoReturn

SEED_MAX = 2**32 - 1  # numpy's legacy seeding, torch and gymnasium all take this range
OUT_MAX_BYTES = 255  # one path component on Linux (a longer name fails deep inside a write)


def _close(word: str, choices: list[str]) -> str:
    near = difflib.get_close_matches(word, choices, n=3, cutoff=0.6)
    return f" (did you mean {', '.join(near)}?)" if near else ""


class Parser(argparse.ArgumentParser):
    """argparse without abbreviations, with "did you mean" and the subcommand's own usage on errors."""

    def __init__(self, *args: Any, **kw: Any) -> None:
        kw["allow_abbrev"] = False
        super().__init__(*args, **kw)

    def parse_known_args(self, args: Any = None, namespace: Any = None) -> Any:
        check_types(self)
        ns, extras = super().parse_known_args(args, namespace)
        if getattr(ns, "_parser", None) is None:
            ns._parser = self  # the deepest subcommand's parser sets it first
        return ns, extras

    def parse_args(self, args: Any = None, namespace: Any = None) -> Any:  # type: ignore[override]
        ns, extras = self.parse_known_args(args, namespace)
        p = getattr(ns, "_parser", None) or self
        del ns._parser
        if extras:
            opts = sorted(s for s in p._option_string_actions if s.startswith("--"))
            hints = "".join(_close(e.split("=", 1)[0], opts) for e in extras if e.startswith("-"))
            p.error(f"unrecognized arguments: {' '.join(extras)}{hints}")
        return ns

    def error(self, message: str) -> NoReturn:
        value_error = _VALUE_ERRORS.pop() if _VALUE_ERRORS else None
        if value_error is not None and value_error in message:
            # a bad value of a well-formed command: one line naming it (the usage would not help)
            self.exit(2, f"{self.prog}: error: {value_error}\n")
        if "invalid choice:" in message:  # a misspelt subcommand or choice
            try:
                word = message.split("invalid choice: ", 1)[1].split("'")[1]
                choices = message.split("choose from ", 1)[1].replace("'", "").rstrip(")").split(", ")
                message += _close(word, choices)
            except IndexError:
                pass
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


_VALUE_ERRORS: list[str] = []  # the message of the last bad value (set by the checked types)


def _named(opt: str, fn: Any) -> Any:
    """``fn`` whose refusal names the option and the value: ``--seed -1: must be ...``."""

    def check(text: str) -> Any:
        try:
            return fn(text)
        except argparse.ArgumentTypeError as e:
            why = str(e)
            for lead in (f"{text}: ", f"{text!r}: "):
                why = why.removeprefix(lead)
            shown = text if len(text) <= 60 else f"{text[:40]}... ({len(text)} characters)"
            msg = f"{opt} {shown}: {why}"
            _VALUE_ERRORS[:] = [msg]
            raise argparse.ArgumentTypeError(msg) from None

    check.__name__ = getattr(fn, "__name__", "value")
    return check


def _int(text: str) -> int:
    t = text.strip()
    try:
        return int(t)
    except ValueError:
        try:
            f = float(t)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: not an integer") from None
        if not math.isfinite(f) or not f.is_integer():
            raise argparse.ArgumentTypeError(f"{text!r}: not an integer") from None
        return int(f)


def _float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: not a number") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number")
    return v


def seed(text: str) -> int:
    v = _int(text)
    if not 0 <= v <= SEED_MAX:
        raise argparse.ArgumentTypeError(f"{text}: a seed must be an integer in 0..{SEED_MAX}")
    return v


def port(text: str) -> int:
    """A TCP port: 0 (a free one) .. 65535."""
    v = _int(text)
    if not 0 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"{text}: a port must be in 0..65535 (0: a free one)")
    return v


def _checked(parse: Callable[[str], Any], ok: Callable[[Any], bool], why: str, name: str) -> Any:
    """A checked type: ``parse(text)``, refused as "TEXT: why" unless ``ok`` holds for the value."""

    def check(text: str) -> Any:
        v = parse(text)
        if not ok(v):
            raise argparse.ArgumentTypeError(f"{text}: {why}")
        return v

    check.__name__ = name
    return check


def positive_int(limit: int = 2**31 - 1) -> Any:
    return _checked(_int, lambda v: 1 <= v <= limit, f"must be an integer in 1..{limit}", "positive integer")


def positive_float(limit: float = 1e9) -> Any:
    return _checked(
        _float, lambda v: 0 < v <= limit, f"must be a number > 0 and <= {limit:g}", "positive number"
    )


def out_path(text: str) -> str:
    """An output path whose every component fits the filesystem (refused here, not mid-write)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path")
    if "\0" in text:
        raise argparse.ArgumentTypeError(f"{text[:60]!r}: a path cannot hold a NUL character")
    for part in text.split(os.sep):
        n = len(os.fsencode(part))
        if n > OUT_MAX_BYTES:
            raise argparse.ArgumentTypeError(
                f"{text[:40]!r}...: the name {part[:20]!r}... is {n} bytes (UTF-8); at most "
                f"{OUT_MAX_BYTES} per folder or file name"
            )
    return text


def check_port_free(host: str, p: int) -> None:
    """Before a server starts: the port can be bound, or a UsageError names it."""
    import socket

    from teachbot.errors import UsageError

    if p == 0:
        return
    fam = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(fam, socket.SOCK_STREAM) as s:
        try:
            s.bind((host, p))
        except OSError as e:
            raise UsageError(
                f"--port {p}: cannot listen on {host}:{p}: {e.strerror or e} (in use? try another or 0)"
            ) from None


def nonneg_float(limit: float = 1e9) -> Any:
    return _checked(_float, lambda v: 0 <= v <= limit, f"must be a number in 0..{limit:g}", "number >= 0")


def nonneg_int(limit: int = 2**31 - 1) -> Any:
    return _checked(_int, lambda v: 0 <= v <= limit, f"must be an integer in 0..{limit}", "integer >= 0")


def finite_int(text: str) -> int:
    return _int(text)


def finite_float(text: str) -> float:
    return _float(text)


LOG_LEVELS = ("critical", "error", "warning", "info", "debug", "trace")  # uvicorn's names


def log_level(text: str) -> str:
    """A server log level, refused while parsing (uvicorn would fail with a KeyError at start)."""
    v = text.strip().lower()
    if v not in LOG_LEVELS:
        near = _close(v, list(LOG_LEVELS))
        raise argparse.ArgumentTypeError(f"{text!r}: not a log level; one of {', '.join(LOG_LEVELS)}{near}")
    return v


DAY = 86400.0
#: checked types by option name (dest), for options declared with type=int / float / str
BY_NAME: dict[str, Any] = {
    "seed": seed,
    "port": port,
    "http_port": port,
    "hz": positive_float(1000.0),
    "fps": positive_float(120.0),
    "duration": positive_float(DAY),
    "steps": positive_int(10**9),
    "episodes": positive_int(10**6),
    "eval_episodes": positive_int(10**6),
    "samples": positive_int(10**6),
    "seeds": positive_int(10**4),
    "workers": positive_int(1024),
    "n": positive_int(10**5),
    "frames": positive_int(10**6),
    "poses": positive_int(10**7),
    "goals": positive_int(10**5),
    "size": positive_int(1024),  # a rendered image's side, pixels
    "table_rows": nonneg_int(10**4),
    "holdout": nonneg_int(10**5),
    "retries": nonneg_int(100),
    "baud": positive_int(20_000_000),
    "timeout": positive_float(DAY),
    "watchdog": positive_float(DAY),
    "max_age": positive_float(DAY),
    "latency_timer": positive_float(1000.0),
    "time_scale": positive_float(1000.0),
    "latency": nonneg_float(10.0),
    "drop_rate": nonneg_float(1.0),
    "error_rate": nonneg_float(1.0),
    "malformed_rate": nonneg_float(1.0),
    "overcurrent": nonneg_float(1000.0),
    "motion_noise": nonneg_float(10.0),
    "width": positive_float(10_000.0),
    "height": positive_float(10_000.0),
    "move_ticks": positive_int(10**6),  # control periods of one move (at 20 Hz: 14 hours)
}
#: checked types of text options (declared without type=), by option name
TEXT_BY_NAME: dict[str, Any] = {"log_level": log_level}
OUT_NAMES = ("out", "output")


def check_types(parser: argparse.ArgumentParser) -> None:
    """Give every option of ``parser`` its checked type (once): by name (:data:`BY_NAME`), else a
    finite int / float for ``type=int`` / ``type=float``; output paths checked for length."""
    if getattr(parser, "_types_checked", False):
        return
    parser._types_checked = True  # type: ignore[attr-defined]
    for a in parser._actions:
        name = a.dest
        opt = a.option_strings[-1] if a.option_strings else a.dest.upper()
        if a.type is int or a.type is float:
            if name.endswith("seed"):
                a.type = _named(opt, seed)
            elif name in BY_NAME:
                a.type = _named(opt, BY_NAME[name])
            else:
                a.type = _named(opt, finite_int if a.type is int else finite_float)
        elif (a.type is None or a.type is str) and name in OUT_NAMES and a.nargs is None:
            a.type = _named(opt, out_path)
        elif (a.type is None or a.type is str) and name in TEXT_BY_NAME and a.nargs is None:
            a.type = _named(opt, TEXT_BY_NAME[name])


def check_learner_set(agent: str, pairs: list[str] | None) -> dict[str, str]:
    """``--learner-set`` pairs for a learner ``agent``, checked before any long phase: KEY=VALUE
    form, trainer fields and ``agent.<field>`` of that agent (bad values, "did you mean" for
    misspelt keys). Returns the pairs as a dict. ConfigError / UnknownNameError naming what is wrong."""
    from teachbot.config import override, split_overrides
    from teachbot.registry import get
    from teachbot.train import TrainConfig, split_sections

    values = split_overrides(pairs or [])
    trainer, agent_values, _env = split_sections(dict(values))
    override(TrainConfig(), trainer)
    cls: Any = get("agent", agent).factory
    override(cls.config_cls(), agent_values, prefix="agent.")
    return values
