"""``teachbot config show NAME``: every setting of an agent, env, experiment, robot, the trainer
or a command, with its type, default and one doc line.

    teachbot config show ddpg            # agent fields: --set agent.<field>=...
    teachbot config show trainer         # trainer fields: --set <field>=...
    teachbot config show arm-reach       # env kwargs: --set env.<kwarg>=...
    teachbot config show her-reach       # experiment options: teachbot experiment her-reach --set <opt>=...
    teachbot config show sim-arm         # a robot driver's keyword arguments
    teachbot config show teach           # a command's options (also: config show robot serve-fake)

Agents and the trainer are frozen dataclasses with a doc per field (:func:`teachbot.config.field`).
Env and robot kwargs are the factory's parameters (type and default from its signature; the doc
is the line of :mod:`teachbot.config_docs` for that name and kwarg, else the sentence of the
factory's docstring that names it). An experiment's options are the names it declares
(``option_docs``); types and defaults are read from its source (``options.get("name", default)``
calls, a module-level defaults dict). A command's options are its argparse options.

Defaults are printed as values a person writes: floats to 4 significant digits, a default that
depends on ``--quick`` as its cases ("1500 (200 with --quick)"), a module constant as its value.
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
    ROBOT_KWARG_DOCS,
)

Row = tuple[str, str, Any, str]


def _doc_sentence(doc: str, name: str) -> str:
    text = " ".join(doc.split())
    for sent in re.split(r"(?<=[.;])\s+", text):
        if re.search(rf"``{re.escape(name)}``|\b{re.escape(name)}\b:", sent):
            return plain(sent, name)
    return ""


def plain(text: str, name: str = "") -> str:
    """A docstring sentence as a one-line doc: no reST markup, no leading ``name:``, no trailing ;."""
    text = re.sub(r":(?:mod|func|class|meth|data|attr):`~?([^`]+)`", r"\1", text)
    text = text.replace("``", "")
    if name:
        text = re.sub(rf"^{re.escape(name)}\s*[:=]\s*", "", text)
    return text.strip().rstrip(";:,").strip()


class Expr:
    """A default written in the source as an expression (shown readably, never passed as a value)."""

    def __init__(self, src: str, globs: dict[str, Any] | None = None):
        self.src, self.globs = src, globs or {}

    def __repr__(self) -> str:
        return readable(self.src, self.globs)


def readable(src: str, globs: dict[str, Any]) -> str:
    """A default's source expression as a person writes it: ``200 if quick else 1500`` ->
    ``1500 (200 with --quick)``, ``max(steps // 6, 50)`` -> ``steps // 6, at least 50``, a module
    constant -> its value."""
    try:
        node = ast.parse(src, mode="eval").body
    except SyntaxError:
        return src

    def r(n: ast.expr) -> str:
        if isinstance(n, ast.IfExp) and "quick" in ast.unparse(n.test):
            return f"{r(n.orelse)} ({r(n.body)} with --quick)"
        if isinstance(n, ast.Constant):
            return value_text(n.value)
        if isinstance(n, ast.Name) and n.id in globs and isinstance(globs[n.id], (int, float, str, bool)):
            return value_text(globs[n.id])
        if (
            isinstance(n, ast.Attribute)
            and isinstance(n.value, ast.Name)
            and n.value.id == "self"
            and isinstance(getattr(globs.get("__cls__"), n.attr, None), (int, float, str, bool))
        ):
            return value_text(getattr(globs["__cls__"], n.attr))
        if (
            isinstance(n, ast.Call)
            and isinstance(n.func, ast.Name)
            and n.func.id in ("max", "min")
            and len(n.args) == 2
        ):
            bound = "at least" if n.func.id == "max" else "at most"
            return f"{r(n.args[0])}, {bound} {r(n.args[1])}"
        return ast.unparse(n)

    return r(node)


def value_text(v: Any) -> str:
    """A default value as a person writes it (floats to 4 significant digits)."""
    if isinstance(v, bool) or v is None:
        return repr(v)
    if isinstance(v, float):
        return repr(float(f"{v:.4g}"))
    if isinstance(v, (tuple, list)):
        inner = ", ".join(value_text(x) for x in v)
        return (
            f"({inner}{',' if isinstance(v, tuple) and len(v) == 1 else ''})"
            if isinstance(v, tuple)
            else f"[{inner}]"
        )
    return repr(v)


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


def env_rows(factory: Any, name: str = "", robot: bool = False) -> list[Row]:
    """The env (or robot) factory's keyword arguments; a ``**kwargs`` passed on to another env or a
    driver config is expanded into that one's rows."""
    factory_doc = inspect.getdoc(factory) or ""
    init_doc = inspect.getdoc(getattr(factory, "__init__", None)) or "" if isinstance(factory, type) else ""
    specific = ROBOT_KWARG_DOCS if robot else ENV_SPECIFIC_DOCS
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
                rows.append((f"**{p.name}", "", "", "passed on to the underlying factory"))
            continue
        default = "(required)" if p.default is p.empty else p.default
        text = (
            specific.get((name, p.name))
            or _doc_sentence(factory_doc, p.name)
            or _doc_sentence(init_doc, p.name)
            or ("" if robot else ENV_KWARG_DOCS.get(p.name, ""))
        )
        rows.append((p.name, _type_name(p.annotation), default, text))
    return rows


#: env or robot -> what its ``**kwargs`` are passed to: another env's name, or "rest-driver" (RestArmConfig)
ENV_PASSES_KWARGS_TO = {
    "arm-reach-real": "arm-reach",
    "arm-reach-rest": "rest-driver",
    "rest-arm": "rest-driver",
    "fk-rest-arm": "rest-driver",
}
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
                    default = getattr(cls, default_node.attr, Expr(ast.unparse(default_node), globs))
                else:
                    try:
                        default = ast.literal_eval(default_node)
                    except ValueError:  # an expression; ``self.X`` in it reads the class's X
                        default = Expr(ast.unparse(default_node), {**globs, "__cls__": cls})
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


def command_rows(parser: argparse.ArgumentParser) -> list[Row]:
    """A command's arguments and options: name, type, default, help."""
    rows: list[Row] = []
    for a in parser._actions:
        if a.dest == "help" or isinstance(a, argparse._SubParsersAction):
            continue
        name = max(a.option_strings, key=len) if a.option_strings else a.dest
        if isinstance(a, (argparse._StoreTrueAction, argparse._StoreFalseAction)):
            typ = "flag"
        elif a.choices is not None:
            typ = "choice"
        elif isinstance(a, argparse._AppendAction):
            typ = "list"
        else:
            typ = getattr(a.type, "__name__", "str") if a.type else "str"
        default: Any = "(required)" if (a.required or not a.option_strings) else a.default
        doc = " ".join((a.help or "").split())
        if a.choices is not None and not all(str(c) in doc for c in a.choices):
            doc = (doc + "; " if doc else "") + "one of " + ", ".join(str(c) for c in a.choices)
        rows.append((name, typ, default, doc))
    return rows


def command_help(name: str) -> str:
    """The one-line help a command has in its parent's list of sub-commands."""
    from teachbot.commands import build_parser

    p: Any = build_parser()
    line = ""
    for word in name.split():
        subs = next((a for a in p._actions if isinstance(a, argparse._SubParsersAction)), None)
        if subs is None or word not in subs.choices:
            return ""
        line = next((c.help or "" for c in subs._choices_actions if c.dest == word), "")
        p = subs.choices[word]
    return " ".join(line.split())


def command_parser(name: str) -> argparse.ArgumentParser | None:
    """The parser of the command ``name`` ('teach', 'robot serve-fake'), or None."""
    from teachbot.commands import build_parser

    p: argparse.ArgumentParser | None = build_parser()
    for word in name.split():
        subs = next((a for a in p._actions if isinstance(a, argparse._SubParsersAction)), None) if p else None
        p = subs.choices.get(word) if subs else None
    return p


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
        how = f"a robot spec dict {{'type': '{name}', <kwarg>: VALUE}} (Python, or an [env.robot] table of a config file)"
        return kind, env_rows(e.factory, name, robot=True), how
    parser = command_parser(name) if name.strip() else None
    if parser is not None:
        if any(isinstance(a, argparse._SubParsersAction) for a in parser._actions):
            subs = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
            raise UnknownNameError(
                f"config show {name!r}: a command with sub-commands; one of: "
                + ", ".join(f"{name} {s}" for s in subs.choices)
            )
        return "command", command_rows(parser), f"teachbot {name} --OPTION VALUE"
    known = ", ".join(["trainer"] + [n for k in ("agent", "env", "experiment", "robot") for n in entries(k)])
    raise UnknownNameError(
        f"config show {name!r}: not an agent, env, experiment, robot or command; known: {known}, "
        "or a command (teach, train, robot serve-fake, ...)"
    )


def shown_default(typ: str, d: Any) -> str:
    """The default as ``config show`` prints it (and as the docs' tables write it)."""
    if (isinstance(d, str) and d == "(required)") or (typ == "" and isinstance(d, str) and d == ""):
        return str(d)  # a required argument; a prefix row (no default)
    return value_text(d) if not isinstance(d, Expr) else repr(d)


def format_rows(rows: list[Row]) -> str:
    shown = shown_default
    cells = [(n, t, shown(t, d), doc) for n, t, d, doc in rows]
    w = [max([len(h)] + [len(str(c[i])) for c in cells]) for i, h in enumerate(("field", "type", "default"))]
    head = f"{'field':<{w[0]}}  {'type':<{w[1]}}  {'default':<{w[2]}}  doc"
    lines = [head, "-" * len(head)]
    lines += [f"{n:<{w[0]}}  {t:<{w[1]}}  {d:<{w[2]}}  {doc or '–'}" for n, t, d, doc in cells]
    return "\n".join(lines)


def cmd_config_show(args: argparse.Namespace) -> int:
    from teachbot.registry import Kind, entries

    name = " ".join(args.name)
    kind, rows, how = rows_for(name)
    if kind == "trainer":
        desc = "the training loop of teachbot train (collect, update, evaluate, checkpoint, log)"
    elif kind == "command":
        desc = command_help(name)
    else:
        desc = entries(cast(Kind, kind))[name].description
    print(f"{kind} {name}" + (f": {desc}" if desc else ""))
    print(f"set with: {how}")
    print()
    print(format_rows(rows) if rows else "(no configurable fields)")
    return 0


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "config",
        help="show the settings of an agent, env, experiment, robot, the trainer or a command",
        description="Example: teachbot config show ddpg",
    )
    csub = p.add_subparsers(dest="config_command", required=True)
    s = csub.add_parser(
        "show",
        help="every setting with its type, default and doc line",
        description="Example: teachbot config show teach",
    )
    s.add_argument(
        "name",
        nargs="+",
        help="an agent, env, experiment or robot name (see teachbot list), 'trainer', or a command "
        "(teach, train, robot serve-fake, ...)",
    )
    s.set_defaults(func=cmd_config_show)
