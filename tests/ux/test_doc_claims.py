"""What the docs claim about the code and the results is true, checked against the code and the files.

* Defaults: every table whose first header cell is ``teachbot config show NAME`` lists settings of
  NAME with their defaults; each default must be what ``teachbot config show NAME`` prints (the
  code's default, formatted the same way). Prose that names a default ("the default learner is
  ``ddpg``") is checked against the code too.
* README figures: a measured figure in README.md carries a marker ``<!-- fig: FILE PATH -->`` right
  after it; the test reads ``benchmarks/results/FILE`` and checks the figure equals the value at
  PATH (dotted keys, list indices) to the shown precision. Every decimal, percentage or "×"
  figure in README's prose must have one, so a figure cannot be typed in by hand.
* Links: every relative link of README.md, benchmarks/README.md and docs/** points at a file that
  exists, and an ``#anchor`` at a heading of that page.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from user_text import ROOT, doc_files

from teachbot.commands.config import rows_for, shown_default

TABLE_HEAD = re.compile(r"^\|\s*`teachbot config show ([^`]+)`\s*\|\s*default\s*\|")
FIG = re.compile(r"\*{0,2}(-?[\d,]*\.?\d+)\*{0,2}\s*<!--\s*fig:\s*(\S+)\s+(\S+)\s*-->")


def doc_tables() -> list[tuple[str, str, str, str]]:
    """(where, name, field, documented default) for every row of every config-show table."""
    out = []
    for f in doc_files():
        name = None
        for i, line in enumerate(f.read_text().splitlines(), 1):
            m = TABLE_HEAD.match(line)
            if m:
                name = m.group(1).strip()
                continue
            if name is None:
                continue
            if not line.startswith("|"):
                name = None
                continue
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if set(cells[0]) <= set("-: ") or len(cells) < 2:
                continue
            field = cells[0].strip("`")
            out.append((f"{f.relative_to(ROOT)}:{i}", name, field, cells[1]))
    return out


TABLES = doc_tables()


def test_the_docs_have_default_tables():
    names = {n for _, n, _, _ in TABLES}
    assert {"trainer", "ddpg", "pets", "teach", "arm-reach", "her-reach"} <= names, names
    assert len(TABLES) > 150


@pytest.mark.parametrize(("where", "name", "field", "documented"), TABLES, ids=[t[0] for t in TABLES])
def test_documented_default_is_the_codes(where, name, field, documented):
    _kind, rows, _how = rows_for(name)
    row = next((r for r in rows if r[0] == field), None)
    assert row is not None, f"{where}: {name} has no setting {field!r}"
    code = shown_default(row[1], row[2])
    doc = documented.strip("`")
    assert doc == code, f"{where}: the docs say {name} {field} = {doc}, the code {code}"


def test_prose_defaults_are_the_codes():
    """Sentences that name a default of a command are checked against the code."""
    from teachbot.commands.config import command_parser

    claims = 0
    for f in doc_files():
        text = f.read_text()
        for m in re.finditer(r"default learner is `([\w-]+)`", text):
            teach = command_parser("teach")
            assert teach is not None
            learner = next(a for a in teach._actions if a.dest == "learner").default
            assert m.group(1) == learner, (
                f"{f.relative_to(ROOT)}: default learner {m.group(1)}, code {learner}"
            )
            claims += 1
    assert claims >= 1


def _value(data, path: str):
    for key in path.split("."):
        data = data[int(key)] if isinstance(data, list) else data[key]
    return data


def readme_figures() -> list[tuple[str, str, str]]:
    return [(m.group(1), m.group(2), m.group(3)) for m in FIG.finditer((ROOT / "README.md").read_text())]


def test_readme_figures_come_from_the_results():
    figs = readme_figures()
    assert figs, "README.md states no figure with a results marker"
    for shown, file, path in figs:
        data = json.loads((ROOT / "benchmarks" / "results" / file).read_text())
        value = float(_value(data, path))
        decimals = len(shown.split(".")[1]) if "." in shown else 0
        assert round(value, decimals) == float(shown.replace(",", "")), (
            f"README.md shows {shown}, {file}:{path} holds {value}"
        )


def _prose(text: str) -> str:
    """README without code blocks, inline code, link targets, HTML comments and marked figures."""
    text = re.sub(r"```.*?```", "", text, flags=re.S)
    text = FIG.sub("", text)
    text = re.sub(r"<!--.*?-->", "", text, flags=re.S)
    text = re.sub(r"`[^`]*`", "", text)
    return re.sub(r"\]\([^)]*\)", "]", text)


def test_every_readme_figure_has_a_source():
    """A decimal, a percentage or an "N×" in README's prose is a measured figure: it needs a marker.
    Versions, section, table and figure numbers are not figures."""
    prose = _prose((ROOT / "README.md").read_text())
    prose = re.sub(r"\b\d+\.\d+\.\d+\.\d+(?::\d+)?\b", "", prose)  # an address, 127.0.0.1:8765
    prose = re.sub(
        r"(?:Python|torch|mujoco|v)\s*\d+(?:\.\d+)+|§\s*\d+(?:\.\d+)*(?:[–-]\d+(?:\.\d+)*)?", "", prose
    )
    prose = re.sub(r"\b(?:Table|Fig\.|Figs|Eq\.|Algorithm)\s*\d+(?:\.\d+)*(?:[–-]\d+(?:\.\d+)*)?", "", prose)
    unsourced = re.findall(r"\d+\.\d+|\d+\s*%|\d+\s*×", prose)
    assert not unsourced, f"README.md figures without a results marker: {unsourced}"


def test_the_figure_checks_catch_a_hand_typed_figure(tmp_path):
    """Negative controls: a wrong figure, and a figure without a marker."""
    text = "reaches **0.95**<!-- fig: pets_sample_efficiency_800.json summary.median --> success"
    (shown, file, path) = next((m.group(1), m.group(2), m.group(3)) for m in FIG.finditer(text))
    value = _value(json.loads((ROOT / "benchmarks" / "results" / file).read_text()), path)
    assert round(float(value), 2) != float(shown)
    assert re.findall(r"\d+\.\d+", _prose("success 0.95 within 2 cm")) == ["0.95"]


def _anchors(page: Path) -> set[str]:
    out = set()
    for line in page.read_text().splitlines():
        if line.startswith("#"):
            t = re.sub(r"[^\w\- ]", "", line.lstrip("#").strip().lower())
            out.add(t.replace(" ", "-"))
    return out


def test_links_resolve():
    bad = []
    for f in [*doc_files(), ROOT / "benchmarks" / "README.md"]:
        for m in re.finditer(r"\]\(([^)\s]+)\)", f.read_text()):
            link = m.group(1)
            if link.startswith(("http://", "https://", "mailto:")):
                continue
            path, _, anchor = link.partition("#")
            target = (f.parent / path).resolve() if path else f.resolve()
            if not target.exists():
                bad.append(f"{f.relative_to(ROOT)}: {link} (no such file)")
            elif anchor and target.suffix == ".md" and anchor not in _anchors(target):
                bad.append(f"{f.relative_to(ROOT)}: {link} (no such heading)")
    assert not bad, "\n".join(bad)
