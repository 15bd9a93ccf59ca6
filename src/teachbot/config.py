"""Typed, frozen config dataclasses and the ``--set key=value`` / ``--config FILE`` machinery.

Every config is a frozen dataclass whose fields carry a one-line doc in ``metadata["doc"]`` (use
:func:`field`) and whose ``__post_init__`` validates values with :func:`check`. A bad value or an
unknown key raises :class:`ConfigError` naming the field; the CLI turns that into exit code 2.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")


class ConfigError(ValueError):
    """A config value or key is wrong; the message names the field."""


def field(default: Any, doc: str, **kw: Any) -> Any:
    """A dataclass field with a one-line doc (shown by ``--help`` and in reports)."""
    if isinstance(default, (list, dict, set)):
        return dataclasses.field(default_factory=lambda: type(default)(default), metadata={"doc": doc}, **kw)
    return dataclasses.field(default=default, metadata={"doc": doc}, **kw)


def check(ok: bool, name: str, value: Any, why: str) -> None:
    """Raise ConfigError('<name>=<value>: <why>') unless ``ok``."""
    if not ok:
        raise ConfigError(f"{name}={value!r}: {why}")


def coerce(name: str, text: Any, tp: Any) -> Any:
    """Convert a ``--set`` string (or a value from a config file) to the field's type."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if text is None or (isinstance(text, str) and text.lower() in ("none", "null")):
            if type(None) in args:
                return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return coerce(name, text, a)
            except ConfigError as e:
                errors.append(str(e))
        raise ConfigError(f"{name}={text!r}: not any of {args}")
    if origin is typing.Literal:
        for a in args:
            if str(a) == str(text):
                return a
        raise ConfigError(f"{name}={text!r}: must be one of {', '.join(map(repr, args))}")
    if origin in (tuple, list):
        if isinstance(text, str):
            items = [s for s in text.strip("()[] ").split(",") if s.strip()]
        else:
            items = list(text)
        inner = args[0] if args else str
        vals = [coerce(name, s.strip() if isinstance(s, str) else s, inner) for s in items]
        return tuple(vals) if origin is tuple else vals
    try:
        if tp is bool:
            if isinstance(text, bool):
                return text
            low = str(text).lower()
            if low in ("1", "true", "yes", "on"):
                return True
            if low in ("0", "false", "no", "off"):
                return False
            raise ValueError
        if tp is int:
            if isinstance(text, bool) or isinstance(text, float) and not text.is_integer():
                raise ValueError  # TOML's `true` is not the integer 1
            v = int(float(text)) if isinstance(text, str) and "e" in text.lower() else int(text)
            return check_number(name, v)
        if tp is float:
            if isinstance(text, bool):
                raise ValueError
            return check_number(name, float(text))
        if tp is str:
            return str(text)
    except ConfigError:
        raise
    except (TypeError, ValueError, OverflowError):
        raise ConfigError(f"{name}={text!r}: expected {getattr(tp, '__name__', tp)}") from None
    return text


#: config names whose values must be > 0 (by the last part of the name) and those that must be >= 0
POSITIVE_NAMES = ("steps", "max_episode_steps", "episodes", "batch_size", "buffer_size", "hz", "fps", "lr")
POSITIVE_SUFFIXES = ("_lr", "_hz")
NON_NEGATIVE_SUFFIXES = ("_s", "seed")
INT_LIMIT = 2**63 - 1


def check_number(name: str, v: int | float) -> int | float:
    """A number from the command line or a config file: finite, within int64 for integers, > 0
    for counts, rates, frequencies and learning rates, >= 0 for durations and seeds (by name)."""
    key = name.rsplit(".", 1)[-1]
    if isinstance(v, float) and not math.isfinite(v):
        raise ConfigError(f"{name}={v!r}: must be a finite number")
    if isinstance(v, int) and abs(v) > INT_LIMIT:
        raise ConfigError(f"{name}={v}: out of range (at most {INT_LIMIT})")
    if (key in POSITIVE_NAMES or key.endswith(POSITIVE_SUFFIXES)) and not v > 0:
        raise ConfigError(f"{name}={v!r}: must be > 0")
    if key.endswith(NON_NEGATIVE_SUFFIXES) and not v >= 0:
        raise ConfigError(f"{name}={v!r}: must be >= 0")
    return v


def did_you_mean(key: str, names: typing.Iterable[str]) -> str:
    """`` (did you mean a, b?)`` for a misspelt ``key`` among ``names`` (empty if nothing is close)."""
    import difflib

    names = sorted(set(names))
    close = set(difflib.get_close_matches(key, names, n=4, cutoff=0.6))
    if len(key) >= 2:
        close |= {n for n in names if key in n or n.startswith(key[:3])}
    return f" (did you mean {', '.join(sorted(close)[:6])}?)" if close else ""


def type_hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def override(cfg: T, values: dict[str, Any], *, prefix: str = "") -> T:
    """Return ``cfg`` with ``values`` applied; unknown keys and bad values raise ConfigError."""
    if not dataclasses.is_dataclass(cfg):
        raise TypeError("override() needs a dataclass instance")
    hints = type_hints(type(cfg))
    names = {f.name for f in dataclasses.fields(cfg)}
    changes: dict[str, Any] = {}
    for key, raw in values.items():
        if key not in names:
            hint = did_you_mean(key, names)
            known = ", ".join(sorted(names)) or "none (it has no settings)"
            raise ConfigError(f"unknown config key {prefix + key!r}{hint}; known: {known}")
        changes[key] = coerce(prefix + key, raw, hints[key])
    try:
        return dataclasses.replace(cfg, **changes)  # type: ignore[type-var]
    except ConfigError as e:
        raise ConfigError(f"{prefix}{e}") from None


def split_overrides(pairs: list[str]) -> dict[str, str]:
    """``["a=1", "agent.lr=3e-4"]`` -> ``{"a": "1", "agent.lr": "3e-4"}``."""
    out: dict[str, str] = {}
    for p in pairs:
        if "=" not in p:
            raise ConfigError(f"--set {p!r}: expected key=value")
        k, v = p.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def load_file(path: str | Path) -> dict[str, Any]:
    """Read a TOML or JSON config file into a flat-or-nested dict."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"config file {str(p)!r} does not exist")
    try:
        data = tomllib.loads(p.read_text()) if p.suffix == ".toml" else json.loads(p.read_text())
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as e:
        raise ConfigError(f"config file {str(p)!r} is not valid: {e}") from None
    except UnicodeDecodeError as e:
        raise ConfigError(f"config file {str(p)!r} is not UTF-8 text (byte {e.start}): {e.reason}") from None
    except OSError as e:
        raise ConfigError(f"config file {str(p)!r} cannot be read: {e.strerror or e}") from None
    if not isinstance(data, dict):  # a JSON list or number: there are no tables to read
        raise ConfigError(
            f"config file {str(p)!r} holds a JSON {type(data).__name__}, not an object of tables"
        )
    return data


def to_dict(cfg: Any) -> dict[str, Any]:
    return dataclasses.asdict(cfg)


def describe(cls: type) -> list[tuple[str, str, Any, str]]:
    """(name, type, default, doc) for each field: used by --help and reports."""
    hints = type_hints(cls)
    rows = []
    for f in dataclasses.fields(cls):
        default = (
            f.default
            if f.default is not dataclasses.MISSING
            else (f.default_factory() if f.default_factory is not dataclasses.MISSING else None)
        )  # type: ignore[misc]
        rows.append(
            (
                f.name,
                getattr(hints[f.name], "__name__", str(hints[f.name])),
                default,
                f.metadata.get("doc", ""),
            )
        )
    return rows
