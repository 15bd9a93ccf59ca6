"""``teachbot config show NAME``: every config field of an agent, env, experiment or the trainer.

Prints name, type, default and the field's doc line, so ``--set`` keys can be found without
reading the source::

    teachbot config show ddpg            # agent fields: --set agent.<field>=...
    teachbot config show trainer         # trainer fields: --set <field>=...
    teachbot config show arm-reach       # env kwargs: --set env.<kwarg>=...
    teachbot config show her-reach       # experiment options: teachbot experiment her-reach --set <opt>=...

Agents and the trainer are frozen dataclasses with a doc per field (:func:`teachbot.config.field`).
Env kwargs are the env factory's parameters (type and default from its signature; the doc is the
line of :mod:`teachbot.config_docs` for that env and kwarg, else the sentence of the
factory's docstring that names it, else the table's line for that kwarg name). An experiment's
options are the names it declares (``option_docs``); types and defaults are read
from its source (``options.get("name", default)`` calls, a module-level defaults dict).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import re
import textwrap
from typing import Any, cast

from teachbot.config_docs import (
    ENV_KWARG_DOCS,
    ENV_SPECIFIC_DOCS,
    REST_DRIVER_DOCS,
)

Row = tuple[str, str, Any, str]


def _doc_sentence(doc: str, name: str) -> str:
    text = " ".join(doc.split())
    for sent in re.split(r"(?<=[.;])\s+", text):
        if re.search(rf"``{re.escape(name)}``|\b{re.escape(name)}\b:", sent):
            return sent
    return ""


def _type_name(ann: Any) -> str:
    if ann is inspect.Parameter.empty:
        return ""
    return ann if isinstance(ann, str) else getattr(ann, "__name__", str(ann))


def _rest_driver_rows() -> list[Row]:
    """RestArmConfig fields (``arm-reach-rest``'s ``**driver``): doc = the field's trailing comment."""
    from teachbot.config import describe
    from teachbot.robots.arm import rest_config

    comments = {}
    for line in inspect.getsource(rest_config.RestArmConfig).splitlines():
        m = re.match(r"\s+(\w+):.*?#\s*(.+)$", line)
        if m:
            comments[m.group(1)] = m.group(2).strip()
    return [
        (n, t, d, comments.get(n) or REST_DRIVER_DOCS.get(n, ""))
        for n, t, d, _ in describe(rest_config.RestArmConfig)
        if n not in ("url", "token")  # the env's own url= / token=
    ]


def env_rows(factory: Any, name: str = "") -> list[Row]:
    """The env factory's keyword arguments; a ``**kwargs`` passed on to another env or a driver config
    is expanded into that one's rows."""
    doc = inspect.getdoc(factory) or ""
    rows: list[Row] = []
    for p in inspect.signature(factory).parameters.values():
        if p.kind is p.VAR_POSITIONAL:
            continue
        if p.kind is p.VAR_KEYWORD:
            target = ENV_PASSES_KWARGS_TO.get(name)
            if target == "rest-driver":
                rows += _rest_driver_rows()
            elif target:
                from teachbot.registry import get

                seen = {r[0] for r in rows} | set(ENV_REFUSED_KWARGS.get(name, ()))
                rows += [r for r in env_rows(get("env", target).factory, target) if r[0] not in seen]
            else:
                rows.append((f"**{p.name}", "", "", "passed on to the underlying env factory"))
            continue
        default = "(required)" if p.default is p.empty else p.default
        text = (
            ENV_SPECIFIC_DOCS.get((name, p.name))
            or _doc_sentence(doc, p.name)
            or ENV_KWARG_DOCS.get(p.name, "")
        )
        rows.append((p.name, _type_name(p.annotation), default, text))
    return rows


#: env -> what its ``**kwargs`` are passed to: another env's name, or "rest-driver" (RestArmConfig)
ENV_PASSES_KWARGS_TO = {"arm-reach-real": "arm-reach", "arm-reach-rest": "rest-driver"}
#: kwargs of the target env that the passing env refuses (not shown)
ENV_REFUSED_KWARGS = {"arm-reach-real": ("dynamics_randomization",)}

_OPTION_HOLDERS = ("o", "options", "opts")  # names experiments give their options dict


def _holder(node: ast.expr) -> bool:
    if isinstance(node, ast.Name):
        return node.id in _OPTION_HOLDERS
    return isinstance(node, ast.Attribute) and node.attr == "options"  # self.options


def read_options(cls: type) -> dict[str, tuple[str, Any]]:
    """Options an experiment class (and its bases) reads: name -> (type, default), from the source.

    Finds ``options.get("x", d)`` / ``o.pop("x", d)`` / ``options["x"]`` (wrapped in int/float/str/
    bool for the type); a default ``self.attr`` is read from the class, and a module-level dict the
    class uses (e.g. ``_OPTIONS``) supplies defaults by key.
    """
    import sys

    from teachbot.experiments.base import Experiment

    found: dict[str, tuple[str, Any]] = {}
    for klass in cls.__mro__:
        if klass in (Experiment, object) or not issubclass(klass, Experiment):
            continue
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        except (OSError, TypeError, SyntaxError):
            continue
        globs = vars(sys.modules[klass.__module__])
        for node in ast.walk(tree):
            for k, v in _defaults_dict(node, globs).items():
                if isinstance(k, str) and not isinstance(v, (dict, list, type)):
                    _merge(found, k, "", v)
            wrapper, call = "", node
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.args:
                wrapper, call = node.func.id, node.args[0]
            key, default_node = None, None
            if (
                isinstance(call, ast.Call)
                and isinstance(call.func, ast.Attribute)
                and call.func.attr in ("get", "pop")
                and _holder(call.func.value)
                and call.args
                and isinstance(call.args[0], ast.Constant)
            ):
                key = call.args[0].value
                default_node = call.args[1] if len(call.args) > 1 else None
            elif (
                isinstance(call, ast.Subscript)
                and _holder(call.value)
                and isinstance(call.slice, ast.Constant)
            ):
                key = call.slice.value
            if not isinstance(key, str):
                continue
            default: Any = None
            if default_node is not None:
                if (
                    isinstance(default_node, ast.Attribute)
                    and isinstance(default_node.value, ast.Name)
                    and default_node.value.id == "self"
                ):
                    default = getattr(cls, default_node.attr, ast.unparse(default_node))
                else:
                    try:
                        default = ast.literal_eval(default_node)
                    except ValueError:
                        default = ast.unparse(default_node)
            typ = wrapper if wrapper in ("int", "float", "str", "bool") else ""
            _merge(found, key, typ, default)
    return found


def _defaults_dict(node: ast.AST, globs: dict[str, Any]) -> dict[str, Any]:
    """A module-level dict merged with the options: ``{**_OPTIONS, **options}`` or ``set(_OPTIONS)``."""
    names: list[ast.expr] = []
    if isinstance(node, ast.Dict) and any(k is None and _holder(v) for k, v in zip(node.keys, node.values)):
        names = [v for k, v in zip(node.keys, node.values) if k is None]
    elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "set":
        names = list(node.args)
    out: dict[str, Any] = {}
    for n in names:
        if isinstance(n, ast.Name) and isinstance(globs.get(n.id), dict):
            out.update(globs[n.id])
    return out


def _merge(found: dict[str, tuple[str, Any]], key: str, typ: str, default: Any) -> None:
    """Keep the first type and the first default seen that are not empty."""
    old_t, old_d = found.get(key, ("", None))
    d = old_d if old_d is not None else default
    found[key] = (old_t or typ or _py_type(d), d)


def _py_type(v: Any) -> str:
    return "" if v is None else type(v).__name__


def declared_option_docs(cls: type) -> dict[str, str] | None:
    """name -> doc of the options ``cls`` accepts (its ``option_docs``; None if it declares none)."""
    docs = getattr(cls, "option_docs", None)
    return None if docs is None else dict(docs)


def experiment_rows(cls: type) -> list[Row]:
    if dataclasses.is_dataclass(cls):
        from teachbot.config import describe

        return describe(cls)
    read = read_options(cls)
    docs = declared_option_docs(cls)
    rows: list[Row] = []
    for name, doc in (docs or {}).items():
        if name.endswith(".") or name.startswith("<"):  # a prefix ("agent.") or a family of names
            rows.append((name + "<field>" if name.endswith(".") else name, "", "", doc))
            continue
        typ, default = read.get(name, ("", None))
        rows.append((name, typ, default, doc))
    # read in the code but not declared: shown without a doc (the test flags them)
    prefixes = tuple(n for n in docs or {} if n.endswith("."))
    for name, (typ, default) in read.items():
        if name not in (docs or {}) and not (prefixes and name.startswith(prefixes)):
            rows.append((name, typ, default, ""))
    return rows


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
            cls = getattr(e.factory, "config_cls", None)
            rows = describe(cls) if isinstance(cls, type) and dataclasses.is_dataclass(cls) else []
            td = getattr(e.factory, "trainer_defaults", {})
            how = "teachbot train --set agent.<field>=VALUE"
            if td:
                how += f"  (this agent's trainer defaults: {td})"
            return kind, rows, how
        if kind == "env":
            return kind, env_rows(e.factory, name), "teachbot train --set env.<kwarg>=VALUE"
        if kind == "experiment":
            fac = e.factory
            rows = experiment_rows(fac) if isinstance(fac, type) else []
            return kind, rows, f"teachbot experiment {name} --set <option>=VALUE"
        return kind, env_rows(e.factory), "robot kwargs (used by envs and commands that build this robot)"
    known = ", ".join(["trainer"] + [n for k in ("agent", "env", "experiment", "robot") for n in entries(k)])
    raise UnknownNameError(f"config show {name!r}: not an agent, env, experiment or robot; known: {known}")


def format_rows(rows: list[Row]) -> str:
    def shown(t: str, d: Any) -> str:
        if d == "(required)" or (t == "" and d == ""):  # a required kwarg; a prefix row (no default)
            return str(d)
        return repr(d)

    cells = [(n, t, shown(t, d), doc) for n, t, d, doc in rows]
    w = [max([len(h)] + [len(str(c[i])) for c in cells]) for i, h in enumerate(("field", "type", "default"))]
    head = f"{'field':<{w[0]}}  {'type':<{w[1]}}  {'default':<{w[2]}}  doc"
    lines = [head, "-" * len(head)]
    lines += [f"{n:<{w[0]}}  {t:<{w[1]}}  {d:<{w[2]}}  {doc or '–'}" for n, t, d, doc in cells]
    return "\n".join(lines)


def cmd_config_show(args: argparse.Namespace) -> int:
    from teachbot.registry import Kind, entries

    kind, rows, how = rows_for(args.name)
    desc = "" if kind == "trainer" else entries(cast(Kind, kind))[args.name].description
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
