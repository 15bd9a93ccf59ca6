"""``teachbot config show`` prints every field of every registered agent, env, experiment and
robot, of the trainer and of every command with options, with its type, a readable default and a
doc line.

The expected field names come from the objects themselves (dataclass fields, factory signatures,
the options an experiment declares or reads in its source), not from the printer, and an
experiment's declared options are checked against what it really accepts: a declared name must
construct, an undeclared one must be refused.
"""

from __future__ import annotations

import dataclasses
import inspect
import re

import pytest

from teachbot.cli import main
from teachbot.commands.config import declared_option_docs, read_options, rows_for, shown_default
from teachbot.registry import entries


def _table(capsys, name: str) -> dict[str, str]:
    """``config show NAME``'s rows: first column -> the whole line."""
    assert main(["config", "show", name]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    if "(no configurable fields)" in lines:
        return {}
    body = lines[lines.index(next(ln for ln in lines if ln.startswith("-----"))) + 1 :]
    return {ln.split(" ")[0]: ln for ln in body if ln.strip()}


@pytest.mark.parametrize("name", sorted(entries("env")))
def test_every_env_kwarg_shown_with_type_default_and_doc(capsys, name):
    table = _table(capsys, name)
    fac = entries("env")[name].factory
    for p in inspect.signature(fac).parameters.values():
        if p.kind is p.VAR_KEYWORD:
            assert f"**{p.name}" not in table, f"{name}: **{p.name} not expanded into what it accepts"
            continue
        row = table.get(p.name)
        assert row is not None, f"{name}.{p.name} missing from config show"
        if p.default is not p.empty:
            assert shown_default("", p.default) in row, (name, p.name, row)
    for field, _typ, _default, doc in rows_for(name)[1]:
        assert doc.strip(), f"env {name}: kwarg {field!r} has no doc line"


def test_env_var_keyword_rows_are_real_kwargs(capsys):
    """The expanded ``**kwargs`` rows are names the env accepts (built for real, cheap ones)."""
    from teachbot.registry import make_env

    rest = _table(capsys, "arm-reach-rest")
    assert "read_retries" in rest and "3" in rest["read_retries"]  # a RestArmConfig field
    with pytest.raises(Exception, match="timeot"):  # a misspelt driver field is refused by name
        make_env("arm-reach-rest", timeot=1.0)
    real = _table(capsys, "arm-reach-real")
    assert "goal_mode" in real and "dynamics_randomization" not in real  # refused by arm-reach-real
    env = make_env("arm-reach-real", goal_mode="front", render_size=(48, 64))
    env.close()


@pytest.mark.parametrize("name", sorted(entries("experiment")))
def test_every_experiment_option_shown_with_doc_and_accepted(capsys, name):
    cls = entries("experiment")[name].factory
    table = _table(capsys, name) if declared_option_docs(cls) else {}
    docs = declared_option_docs(cls)
    assert docs is not None, f"{name}: declares no option_docs"
    rows = rows_for(name)[1]
    for field, _typ, _default, doc in rows:
        assert doc.strip(), f"experiment {name}: option {field!r} is read in its source but has no doc"
    for opt in docs:
        shown = opt + "<field>" if opt.endswith(".") else opt
        assert shown in table, f"{name}: {shown} missing from config show"
    # every name it reads in its source is declared (an undeclared read option has no doc, above)
    prefixes = tuple(o for o in docs if o.endswith("."))
    assert all(k in docs or (prefixes and k.startswith(prefixes)) for k in read_options(cls))
    # a declared option with a known default is accepted; an unknown name is refused
    for field, _typ, default, _doc in rows:
        placeholder = field.startswith("<") or field.endswith("<field>")
        if field in docs and not placeholder and isinstance(default, (int, float, str)):
            cls(**{field: default})
    with pytest.raises(Exception, match="no_such_option"):
        cls(no_such_option=1)


def test_experiment_defaults_read_from_source(capsys):
    """Defaults from ``options.get(name, self.attr)`` and module-level dicts, per subclass."""
    assert "70" in _table(capsys, "hitl-e")["steps"]  # HitlE.steps = 70 (HitlExperiment.steps = 50)
    assert "50" in _table(capsys, "hitl-a")["steps"]
    pvd = _table(capsys, "pets-vs-ddpg")
    assert "'arm'" in pvd["preset"] and "20000" in pvd["ddpg_steps"]  # from _OPTIONS
    assert "'1,5,8,50'" in _table(capsys, "pets-step-response")["iterations"]  # o.pop(..., default)
    assert "500" in _table(capsys, "idk-grid10")["epochs"]


def test_every_agent_field_has_a_doc(capsys):
    for name, e in entries("agent").items():
        cls = e.factory.config_cls
        if not dataclasses.is_dataclass(cls):
            continue
        table = _table(capsys, name)
        for f in dataclasses.fields(cls):
            assert f.name in table, f"{name}.{f.name}"
            assert f.metadata.get("doc"), f"agent {name}: field {f.name} has no doc line"


def _all_names() -> list[str]:
    from user_text import config_show_names

    return config_show_names()


@pytest.mark.parametrize("name", _all_names())
def test_every_setting_of_everything_is_readable(capsys, name):
    """Every row of every ``config show``: a doc line, no reST markup, no source expression as a
    default, numbers as a person writes them (no 4.199999999999999)."""
    kind, rows, _how = rows_for(name)
    for field, typ, default, doc in rows:
        shown = shown_default(typ, default)
        assert doc.strip() and doc.strip() != "–", f"{name}: {field} has no doc line"
        assert "``" not in doc and ":mod:" not in doc and ":func:" not in doc, (name, field, doc)
        assert not doc.rstrip().endswith((";", ":", "(e.g.")), (name, field, doc)
        assert not re.search(r"\d\.\d{7,}", shown), (name, field, shown)  # unrounded float
        assert not re.search(r"\b(?:if quick else|max\(|min\(|//)\b", shown.replace("steps // 6", "")), (
            name,
            field,
            shown,
        )
    assert main(["config", "show", *name.split()]) == 0
    out = capsys.readouterr().out
    assert " –" not in out.replace("- –", "")  # an empty doc cell


def test_conditional_defaults_are_written_as_their_cases(capsys):
    pa = _table(capsys, "perception-arm")
    assert "1500 (200 with --quick)" in pa["steps"] and "'distance'" in pa["reward"]
    assert "steps // 6, at least 50" in pa["eval_every"]
    assert "40 (8 with --quick)" in _table(capsys, "ebnn-static")["max_episodes"]
    # a class attribute inside the expression (8 if quick else self.default_episodes) is read per class
    assert "20 (8 with --quick)" in _table(capsys, "ebnn-obstacles")["max_episodes"]
    assert " 4.2 " in _table(capsys, "arm-reach")["effort_limit"]


def test_commands_with_options_are_shown(capsys):
    teach = _table(capsys, "teach")
    assert "--learner" in teach and "--goal" in teach
    assert main(["config", "show", "robot", "serve-fake"]) == 0
    out = capsys.readouterr().out
    assert "--port" in out and "8765" in out
    assert main(["config", "show", "robot"]) == 2  # a command with sub-commands names them
    assert "robot serve-fake" in capsys.readouterr().err
