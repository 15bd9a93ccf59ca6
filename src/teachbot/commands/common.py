"""Helpers the command handlers share: the overrides a command line names, default output folders."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any


def overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The flat config overrides of a ``train``-like command line: ``--config`` FILE's tables
    (``[trainer]`` keys bare, others as ``section.key``; ``[run]`` names the pair and is skipped),
    then every ``--set KEY=VALUE``, then ``--steps`` / ``--seed`` (later ones win)."""
    from teachbot.config import load_file, split_overrides

    out: dict[str, Any] = {}
    if getattr(args, "config", None):
        data = load_file(args.config)
        for section, values in data.items():
            if section == "run":  # [run] env = "...", agent = "..." name the pair (flags win)
                continue
            if isinstance(values, dict):
                for key, value in values.items():
                    out[f"{section}.{key}" if section != "trainer" else key] = value
            else:
                out[section] = values
    out.update(split_overrides(args.set or []))
    for key in ("steps", "seed"):
        if getattr(args, key, None) is not None:
            out[key] = getattr(args, key)
    return out


def run_pair_from_config(args: argparse.Namespace) -> None:
    """Fill ``args.env`` / ``args.agent`` from the ``[run]`` table of ``--config`` (flags win)."""
    if args.config:
        from teachbot.config import load_file
        from teachbot.errors import UsageError

        run_section = load_file(args.config).get("run", {})
        if not isinstance(run_section, dict):
            raise UsageError(f'--config {args.config}: [run] must be a table (env = "...", agent = "...")')
        for key in ("env", "agent"):
            value = run_section.get(key)
            if value is not None and (not isinstance(value, str) or not value.strip()):
                raise UsageError(f"--config {args.config}: [run] {key} = {value!r}: must be a name (text)")
        args.env = args.env or run_section.get("env")
        args.agent = args.agent or run_section.get("agent")


def default_out(base: str, force: bool = False) -> str:
    """A default output folder that never collides with an earlier one: ``base``, else ``base-2``,
    ``base-3``, … (the first that does not exist; SB3/TensorBoard number their runs the same way).
    An explicit ``--out`` is never renumbered: there an existing run is an error. ``force``
    (``--force`` without ``--out``): ``base`` itself, the earlier run there is to be replaced."""
    if force:
        return base
    p, i = Path(base), 1
    while p.exists():
        i += 1
        p = Path(f"{base}-{i}")
    if i > 1:
        print(f"note: {base} exists; writing to {p} (name one with --out)", file=sys.stderr)
    return str(p)
