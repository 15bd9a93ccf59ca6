"""Every ``teachbot …`` example in the docs and in ``--help`` parses and names real config.

Each command line in a fenced code block of README.md and every ``*.md`` under docs/ (recursively:
a page moved into a folder is still read) is parsed by the real CLI
parser; ``train`` examples also resolve their config (trainer fields, ``agent.*`` against the
agent's dataclass, ``env.*`` against the env factory, ``--config`` files), and ``experiment``
examples build the experiment with their options, which rejects unknown ones; ``config show``
lists every field of every agent config, with type, default and doc. ``test_doc_examples_run.py``
runs every example (in doc order, smoke budget).
"""

from __future__ import annotations

import argparse
import dataclasses
import re
import shlex
from pathlib import Path

import pytest

from teachbot.cli import build_parser, main
from teachbot.commands.common import overrides

ROOT = Path(__file__).resolve().parents[2]


def doc_files() -> list[Path]:
    """README.md and every ``*.md`` under docs/, at any depth."""
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def page(f: Path) -> str:
    """A doc's name in ``where`` strings and in the lists of the tests: its path from the repo root."""
    return str(f.relative_to(ROOT))


def doc_commands() -> list[tuple[str, str]]:
    """(where, command) for every ``teachbot …`` line in fenced code blocks (continuations joined)."""
    out = []
    for f in doc_files():
        in_code, buf, start = False, "", 0
        for i, line in enumerate(f.read_text().splitlines(), 1):
            if line.lstrip().startswith("```"):
                in_code, buf = not in_code, ""
                continue
            if not in_code:
                continue
            s = line.strip()
            if buf:
                buf += " " + s
            elif s.startswith("teachbot ") or re.match(r"nice -n \d+ teachbot ", s):
                buf, start = re.sub(r"^nice -n \d+ ", "", s), i  # `nice -n 5 teachbot …`: the command
            else:
                continue
            if buf.endswith("\\"):
                buf = buf[:-1].rstrip()
                continue
            out.append((f"{page(f)}:{start}", buf))
            buf = ""
    return out


def _argv(cmd: str) -> list[str]:
    cmd = re.sub(r"\s#.*$", "", cmd)  # trailing comment
    cmd = re.sub(r"\[[^\]]*\]", "", cmd)  # [--optional ...] in usage-style lines
    cmd = cmd.replace("$HEAD_IP", "127.0.0.1").rstrip(" &")
    return shlex.split(cmd)[1:]


def check_semantics(args: argparse.Namespace) -> None:
    """Resolve what a command names without running it (raises on a bad name, key or value)."""
    from teachbot.config import load_file, override, split_overrides
    from teachbot.registry import entries, get
    from teachbot.train import TrainConfig, coerce_env_kwargs, split_sections

    if args.command == "train" and not args.resume:
        env, agent = args.env, args.agent
        if args.config:
            run = load_file(ROOT / args.config).get("run", {})
            env, agent = env or run.get("env"), agent or run.get("agent")
            args.config = str(ROOT / args.config)
        assert env and agent, "train example without --env/--agent"
        tr, ag, en = split_sections(overrides(args))
        cls = get("agent", agent).factory
        override(TrainConfig(), {**cls.trainer_defaults, **tr})
        override(cls.config_cls(), ag, prefix="agent.")
        if env in entries("env"):
            coerce_env_kwargs(env, en)
        else:
            assert env.startswith(("Fetch", "Hand")) or "-v" in env, env  # a gymnasium id
    elif args.command == "experiment":
        get("experiment", args.name).factory(**split_overrides(args.set or []))
    elif args.command == "config":
        from teachbot.commands.config import rows_for

        rows_for(" ".join(args.name))


CASES = doc_commands()


#: the fewest ``teachbot`` examples (code blocks + inline) the docs may hold; a broken extractor, or
#: pages moved where the glob does not look, find fewer. Raise it when examples are added.
FLOOR = 180


def test_docs_have_examples():
    assert len(CASES) + len(INLINE) >= FLOOR, (len(CASES), len(INLINE))
    pages = {w.split(":")[0] for w, _ in CASES}
    assert any("/" in p.removeprefix("docs/") for p in pages)  # pages in folders under docs/ are read


@pytest.mark.parametrize(("where", "cmd"), CASES, ids=[w for w, _ in CASES])
def test_doc_example_parses_and_resolves(where, cmd):
    parser = build_parser()
    try:
        args = parser.parse_args(_argv(cmd))
    except SystemExit as exc:
        pytest.fail(f"{where}: `{cmd}` does not parse (exit {exc.code})")
    check_semantics(args)


def _help_examples() -> list[str]:
    """``Example: …`` sentences of every sub-command's --help, as train/… command lines."""
    parser = build_parser()
    subs = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    out = []
    for name, p in subs.choices.items():
        text = " ".join((p.description or "").split())
        for m in re.finditer(r"Example: (.+?)(?=\.\s|\.$|$)", text):
            for ex in m.group(1).strip().split(" && "):  # a chained example is several commands
                out.append(
                    ex if ex.startswith("teachbot ") else f"teachbot {name} --env arm-reach --agent ddpg {ex}"
                )
    return out


def test_help_examples_parse_and_resolve(capsys):
    exs = _help_examples()
    assert any("agent.actor_lr" in e for e in exs)  # the train --help example (was agent.lr, unknown)
    for ex in exs:
        check_semantics(build_parser().parse_args(_argv(ex)))
    # every sub-command's --help renders
    subs = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    for p in subs.choices.values():
        assert p.format_help()


def test_config_show_lists_every_agent_field(capsys):
    from teachbot.registry import entries

    for name, e in entries("agent").items():
        assert main(["config", "show", name]) == 0
        text = capsys.readouterr().out
        cls = e.factory.config_cls
        for f in dataclasses.fields(cls) if dataclasses.is_dataclass(cls) else []:
            row = next((ln for ln in text.splitlines() if ln.split(" ")[0] == f.name), None)
            assert row is not None, f"{name}.{f.name} missing from config show"
            assert repr(f.default)[:10] in row or f.default is dataclasses.MISSING
    assert main(["config", "show", "trainer"]) == 0
    out = capsys.readouterr().out
    assert "eval_every" in out and "2000" in out and "env steps between evaluations" in out
    assert main(["config", "show", "arm-reach"]) == 0 and "goal_mode" in capsys.readouterr().out
    assert main(["config", "show", "her-reach"]) == 0
    assert "sphere_factor" in capsys.readouterr().out
    assert main(["config", "show", "no-such-thing"]) == 2
    assert "known:" in capsys.readouterr().err


def inline_commands() -> tuple[list[tuple[str, str]], list[tuple[str, str]]]:
    """(examples, mentions) among the inline ```teachbot …``` spans of README.md and docs/**/*.md.

    Usage lines with placeholders (``RUN``, ``SPEC``, ``--seed S``, ``KEY=v1,v2 / …``, ``A|B``) are not commands; a
    bare sub-command name in prose (``teachbot train``, ``teachbot deploy``) is a mention when it has
    no options and no arguments or does not parse on its own. Everything else must parse and resolve like a code-block example."""
    examples, mentions = [], []
    for f in doc_files():
        for i, line in enumerate(f.read_text().splitlines(), 1):
            for m in re.finditer(r"`(teachbot [^`]*)`", line):
                cmd, where = m.group(1), f"{page(f)}:{i}"
                rest = cmd.split(" ", 1)[1]
                if any(t in cmd for t in ("…", "...", "\\|", " / ")) or re.search(
                    r"(^|[\s:/])[A-Z][A-Z_]*\b", rest
                ):
                    continue  # a usage line
                argv = _argv(cmd)
                bare = len(argv) <= 2 and not any(a.startswith("-") for a in argv)
                name_only = len(argv) == 1 and argv != ["list"]  # `teachbot train` in a sentence
                (mentions if bare and (name_only or not _parses(argv)) else examples).append((where, cmd))
    return examples, mentions


def _parses(argv: list[str]) -> bool:
    import contextlib
    import io

    try:
        with contextlib.redirect_stderr(io.StringIO()):
            build_parser().parse_args(argv)
    except SystemExit:
        return False
    return True


INLINE, MENTIONS = inline_commands()


def test_inline_doc_examples_parse_and_resolve(capsys):
    """Inline examples in prose: parsed and resolved like code blocks; ``--help`` ones run for real."""
    assert len(INLINE) >= 20 and len(MENTIONS) <= 40, (len(INLINE), MENTIONS)
    for where, cmd in INLINE:
        argv = _argv(cmd)
        if argv[-1] == "--help":
            try:
                rc = main(argv)
            except SystemExit as exc:  # argparse's own exit
                rc = int(exc.code or 0)
            assert rc == 0 and "usage: teachbot" in capsys.readouterr().out, where
            continue
        try:
            args = build_parser().parse_args(argv)
        except SystemExit as exc:
            pytest.fail(f"{where}: `{cmd}` does not parse (exit {exc.code})")
        check_semantics(args)


def test_cheap_doc_commands_run(capsys):
    assert main(["list"]) == 0 and "experiments:" in capsys.readouterr().out
