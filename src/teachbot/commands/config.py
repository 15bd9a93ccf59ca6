"""``teachbot config show NAME``: every config field of an agent, env, experiment or the trainer.

Prints name, type, default and the field's doc line, so ``--set`` keys can be found without
reading the source::

    teachbot config show ddpg            # agent fields: --set agent.<field>=...
    teachbot config show trainer         # trainer fields: --set <field>=...
    teachbot config show arm-reach       # env kwargs: --set env.<kwarg>=...
    teachbot config show her-reach       # experiment options: teachbot experiment her-reach --set <opt>=...

Agents and the trainer are frozen dataclasses with a doc per field (:func:`teachbot.config.field`).
Env kwargs are the env factory's parameters (type and default from its signature; the doc is the
sentence of its docstring that names the parameter, if any). Experiment options are read from the
experiment's ``__init__`` (``options.get("name", default)`` calls), as they are not dataclasses.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import re
import textwrap
from typing import Any

Row = tuple[str, str, Any, str]


def _doc_sentence(doc: str, name: str) -> str:
    text = " ".join(doc.split())
    for sent in re.split(r"(?<=[.;])\s+", text):
        if re.search(rf"``{re.escape(name)}``|\b{re.escape(name)}\b:", sent):
            return sent
    return ""


def env_rows(factory: Any) -> list[Row]:
    doc = inspect.getdoc(factory) or ""
    rows = []
    for p in inspect.signature(factory).parameters.values():
        if p.kind in (p.VAR_KEYWORD, p.VAR_POSITIONAL):
            rows.append((f"**{p.name}", "", "", "passed on to the underlying env factory"))
            continue
        ann = p.annotation
        typ = "" if ann is p.empty else (ann if isinstance(ann, str) else getattr(ann, "__name__", str(ann)))
        default = "(required)" if p.default is p.empty else p.default
        rows.append((p.name, str(typ), default, _doc_sentence(doc, p.name)))
    return rows


def experiment_rows(cls: type) -> list[Row]:
    if dataclasses.is_dataclass(cls):
        from teachbot.config import describe

        return describe(cls)
    try:
        src = textwrap.dedent(inspect.getsource(cls.__init__))  # type: ignore[misc]
    except (OSError, TypeError):
        return []
    rows: dict[str, Row] = {}
    for node in ast.walk(ast.parse(src)):
        # int(o.get("epochs", 20)) / options.get("x", 1.0) / self.options.get(...)
        wrapper = ""
        call = node
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.args:
            wrapper, call = node.func.id, node.args[0]
        if not (
            isinstance(call, ast.Call)
            and isinstance(call.func, ast.Attribute)
            and call.func.attr == "get"
            and call.args
            and isinstance(call.args[0], ast.Constant)
            and isinstance(call.args[0].value, str)
        ):
            continue
        name = call.args[0].value
        try:
            default = ast.literal_eval(call.args[1]) if len(call.args) > 1 else None
        except ValueError:
            default = ast.unparse(call.args[1])
        typ = (
            wrapper if wrapper in ("int", "float", "str", "bool", "tuple", "list") else type(default).__name__
        )
        if name not in rows or wrapper:
            rows[name] = (name, typ, default, "")
    return list(rows.values())


def rows_for(name: str) -> tuple[str, list[Row], str]:
    """(kind, rows, how to set them) for ``name``; UnknownNameError if it is nothing registered."""
    from teachbot.config import describe
    from teachbot.registry import KINDS, UnknownNameError, entries

    if name == "trainer":
        from teachbot.train import TrainConfig

        return "trainer", describe(TrainConfig), "teachbot train --set <field>=VALUE"
    for kind in KINDS:
        e = entries(kind).get(name)
        if e is None:
            continue
        if kind == "agent":
            cls = e.factory.config_cls
            rows = describe(cls) if dataclasses.is_dataclass(cls) else []
            td = getattr(e.factory, "trainer_defaults", {})
            how = "teachbot train --set agent.<field>=VALUE"
            if td:
                how += f"  (this agent's trainer defaults: {td})"
            return kind, rows, how
        if kind == "env":
            return kind, env_rows(e.factory), "teachbot train --set env.<kwarg>=VALUE"
        if kind == "experiment":
            return kind, experiment_rows(e.factory), f"teachbot experiment {name} --set <option>=VALUE"
        return kind, env_rows(e.factory), "robot kwargs (used by envs and commands that build this robot)"
    known = ", ".join(["trainer"] + [n for k in ("agent", "env", "experiment", "robot") for n in entries(k)])
    raise UnknownNameError(f"config show {name!r}: not an agent, env, experiment or robot; known: {known}")


def format_rows(rows: list[Row]) -> str:
    cells = [
        (n, t, repr(d) if not isinstance(d, str) or d != "(required)" else d, doc) for n, t, d, doc in rows
    ]
    w = [max([len(h)] + [len(str(c[i])) for c in cells]) for i, h in enumerate(("field", "type", "default"))]
    head = f"{'field':<{w[0]}}  {'type':<{w[1]}}  {'default':<{w[2]}}  doc"
    lines = [head, "-" * len(head)]
    lines += [f"{n:<{w[0]}}  {t:<{w[1]}}  {d:<{w[2]}}  {doc or '–'}" for n, t, d, doc in cells]
    return "\n".join(lines)


def cmd_config_show(args: argparse.Namespace) -> int:
    from teachbot.registry import entries

    kind, rows, how = rows_for(args.name)
    desc = "" if kind == "trainer" else entries(kind)[args.name].description
    print(f"{kind} {args.name}" + (f": {desc}" if desc else ""))
    print(f"set with: {how}")
    print()
    print(format_rows(rows) if rows else "(no configurable fields)")
    return 0


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "config",
        help="show the config fields of an agent, env, experiment or the trainer",
        description="Example: teachbot config show ddpg",
    )
    csub = p.add_subparsers(dest="config_command", required=True)
    s = csub.add_parser("show", help="every field with type, default and doc line")
    s.add_argument("name", help="agent, env, experiment or robot name (see `teachbot list`), or 'trainer'")
    s.set_defaults(func=cmd_config_show)
