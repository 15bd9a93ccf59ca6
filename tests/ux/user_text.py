"""Every text a teachbot user reads, collected for the checks in ``test_user_text.py``.

README.md, benchmarks/README.md and every ``*.md`` under docs/ (recursively); the ``--help`` of the
``teachbot`` command and of every sub-command at every depth; ``teachbot list``; ``teachbot config
show`` of every registered agent, env, experiment and robot, of the trainer and of every command
with options; the docstrings under src/teachbot (modules, classes, functions); and the
``report.md`` a training run and an experiment write. Each text comes with where it is from, so a
failure names the file and line (docs, docstrings) or the command (CLI output).
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import io
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "src" / "teachbot"


def doc_files() -> list[Path]:
    """README.md, benchmarks/README.md and docs/**/*.md."""
    return [ROOT / "README.md", ROOT / "benchmarks" / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def doc_lines() -> Iterator[tuple[str, str]]:
    """(path:line, line) of every documentation page."""
    for f in doc_files():
        rel = f.relative_to(ROOT)
        for i, line in enumerate(f.read_text().splitlines(), 1):
            yield f"{rel}:{i}", line


def _subparsers(p: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for a in p._actions:
        if isinstance(a, argparse._SubParsersAction):
            return dict(a.choices)
    return {}


def command_parsers() -> dict[str, argparse.ArgumentParser]:
    """'teachbot', 'teachbot train', 'teachbot robot serve-fake', ... -> its parser."""
    from teachbot.cli import build_parser

    out: dict[str, argparse.ArgumentParser] = {}

    def walk(name: str, p: argparse.ArgumentParser) -> None:
        out[name] = p
        for sub, sp in _subparsers(p).items():
            walk(f"{name} {sub}", sp)

    walk("teachbot", build_parser())
    return out


def help_texts() -> dict[str, str]:
    """``--help`` of every command, as argparse prints it."""
    return {f"{name} --help": p.format_help() for name, p in command_parsers().items()}


def _run(argv: list[str]) -> str:
    from teachbot.cli import main

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(argv)
    assert rc == 0, f"teachbot {' '.join(argv)}: exit {rc}"
    return buf.getvalue()


def config_show_names() -> list[str]:
    """Every name ``teachbot config show`` accepts: registered things, 'trainer', commands."""
    import teachbot.cli  # noqa: F401  (every command module registers its parser)
    from teachbot.registry import entries

    names = ["trainer"]
    for kind in ("agent", "env", "experiment", "robot"):
        names += list(entries(kind))
    for name, p in command_parsers().items():
        if name == "teachbot" or _subparsers(p):
            continue
        if any(a.option_strings and a.dest != "help" for a in p._actions) or any(
            not a.option_strings for a in p._actions
        ):
            names.append(name.removeprefix("teachbot "))
    return names


def cli_outputs() -> dict[str, str]:
    """``teachbot list`` and ``teachbot config show NAME`` for every name."""
    out = {"teachbot list": _run(["list"])}
    for name in config_show_names():
        out[f"teachbot config show {name}"] = _run(["config", "show", *name.split()])
    return out


def docstrings() -> Iterator[tuple[str, str]]:
    """(path:line, docstring) of every module, class and function under src/teachbot."""
    for f in sorted(SRC.rglob("*.py")):
        tree = ast.parse(f.read_text())
        rel = f.relative_to(ROOT)
        for node in ast.walk(tree):
            if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
                doc = ast.get_docstring(node, clean=False)
                if doc:
                    line = getattr(node, "lineno", 1)
                    for j, text in enumerate(doc.splitlines()):
                        yield f"{rel}:{line + j}", text


def report_texts(tmp: Path) -> dict[str, str]:
    """report.md of a tiny training run and of a tiny experiment."""
    run, exp = tmp / "run", tmp / "exp"
    _run(["train", "--env", "point-reach", "--agent", "random", "--steps", "40", "--out", str(run),
          "--set", "progress=false", "--set", "eval_every=20", "--set", "eval_episodes=2"])  # fmt: skip
    _run(["experiment", "trivial", "--seeds", "2", "--workers", "1", "--quick", "--out", str(exp)])
    return {
        "train report.md": (run / "report.md").read_text(),
        "experiment report.md": (exp / "report.md").read_text(),
    }
