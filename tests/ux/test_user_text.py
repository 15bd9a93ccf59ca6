"""What a user reads is about teachbot, not about how it was built.

No issue numbers, development rounds, sessions, helpers, stop rules, timestamps of the project's
own work or "what I would try next" in README.md, docs/**, benchmarks/README.md, any ``--help``,
``teachbot list``, any ``teachbot config show``, the reports a run writes, or the docstrings under
src/teachbot. The papers are named by title (with the section, equation or figure), never "seed 00N"
nor a path outside the repository: not in the docs, the CLI, the reports, nor anywhere in the
sources under src/teachbot, benchmarks/ and configs/ (docstrings, comments, help strings). A doc
path named anywhere must exist.

This list is a floor, not the goal: a synonym for a development round is the same defect. The
negative controls at the bottom show each pattern catches what it is for.
"""

from __future__ import annotations

import re

import pytest
from user_text import ROOT, cli_outputs, doc_lines, docstrings, help_texts, report_texts

#: (name, pattern) -- case-insensitive; each names one way development history leaks into user text
FORBIDDEN: list[tuple[str, str]] = [
    ("issue number", r"(?<![a-z])issues?[ _-]?#?\d+|(?<![\w&/#])#\d{1,3}\b"),
    (
        "development round",
        r"(?<![a-z])round[ _-]?\d+(?!\d)|\bround (?:one|two|three|four|five)\b|\b(?:this|last|previous|next|earlier|later|first|second|third|fourth|fifth) round\b|_r\d(?![\d])",
    ),
    # the project's work sessions; a user's labelling or recording session is ordinary English
    (
        "session",
        r"\b(?:previous|last|next|earlier|later|first|second|third|fourth|fifth|several) sessions?\b|\bsessions? \d|\bover (?:two|several) sessions\b",
    ),
    (
        "helper (a project worker)",
        r"\b(?:other|another) helpers?\b|\bhelpers?'s\b|\bthe [\w-]+ helper\b(?! (?:functions?|modules?|class|methods?))",
    ),
    ("stop rule", r"\bstop rule\b"),
    ("timestamp of the work", r"\b\d{1,2}:\d{2}(?::\d{2})? ?UTC\b|\bUTC\b"),
    (
        "lab notebook",
        r"what I would try next|\bkey API\b|for other helpers|\bthe lead\b|\bsprint\b|\bmilestone\b",
    ),
    (
        "change history",
        r"\b(?:before|after) this change\b|\bthis change\b|\bused to (?:need|be|give|make)\b",
    ),
    ("pre-registration by issue", r"\bprereg/|pre-?registration[s]? (?:of|in|for) issue|\bdocs/prereg\b"),
]
#: a paper cited by the project's own shorthand instead of its title
PAPER_SHORTHAND = ("paper as 'seed 00N'", r"\bseeds? 00\d\b|\bseed-00\d\b")
#: what the docs and the CLI must not say either
FORBIDDEN_USER = FORBIDDEN + [
    PAPER_SHORTHAND,
    ("path outside the repository", r"\.\./shared|shared/seeds"),
]
DOC_PATH = re.compile(r"\bdocs/[\w./-]+\.md\b")


def _hits(texts, patterns) -> list[str]:
    out = []
    for where, text in texts:
        for name, pat in patterns:
            m = re.search(pat, text, flags=re.I)
            if m:
                out.append(f"{where}: {name}: {m.group(0)!r} in {text.strip()[:160]!r}")
    return out


def test_docs_say_nothing_about_the_work_history():
    hits = _hits(doc_lines(), FORBIDDEN_USER)
    assert not hits, "\n".join(hits)


def test_cli_help_list_and_config_show_say_nothing_about_the_work_history():
    texts = {**help_texts(), **cli_outputs()}
    hits = _hits(((w, line) for w, t in texts.items() for line in t.splitlines()), FORBIDDEN_USER)
    assert not hits, "\n".join(hits)


def test_docstrings_say_nothing_about_the_work_history():
    hits = _hits(docstrings(), FORBIDDEN)
    assert not hits, "\n".join(hits)


#: sources scanned line by line for PAPER_SHORTHAND: every docstring, comment and help string
SOURCES = ["src/teachbot/**/*.py", "benchmarks/*.py", "configs/**/*.toml", "scripts/*"]
#: PENDING: still cite "seed 00N" while they are being rewritten; remove each once it names the
#: papers by title (test_pending_sources_still_pending fails as soon as one is clean)
PENDING: set[str] = set()


def _source_files() -> dict[str, str]:
    files = {f for g in SOURCES for f in ROOT.glob(g) if f.is_file() and "__pycache__" not in f.parts}
    return {str(f.relative_to(ROOT)): f.read_text(errors="replace") for f in sorted(files)}


def test_sources_name_the_papers_by_title():
    """No "seed 00N" in any docstring, comment or help string of src/teachbot, benchmarks, configs."""
    texts = (
        (f"{rel}:{i}", line)
        for rel, text in _source_files().items()
        if rel not in PENDING
        for i, line in enumerate(text.splitlines(), 1)
    )
    hits = _hits(texts, [PAPER_SHORTHAND])
    assert not hits, "\n".join(hits)


def test_pending_sources_still_pending():
    """Every PENDING file exists and still cites "seed 00N"; a clean one leaves PENDING."""
    sources = _source_files()
    stale = sorted(
        rel for rel in PENDING if rel not in sources or not _hits([(rel, sources[rel])], [PAPER_SHORTHAND])
    )
    assert not stale, "remove from PENDING (they name the papers by title now): " + ", ".join(stale)


def test_reports_say_nothing_about_the_work_history(tmp_path):
    texts = report_texts(tmp_path)
    hits = _hits(((w, line) for w, t in texts.items() for line in t.splitlines()), FORBIDDEN_USER)
    assert not hits, "\n".join(hits)


def test_every_doc_path_named_exists():
    """``docs/…​.md`` named in the docs, the CLI text or a docstring is a page that exists."""
    texts = [*doc_lines(), *docstrings(), *((w, t) for w, t in {**help_texts(), **cli_outputs()}.items())]
    missing = sorted({f"{w}: {p}" for w, t in texts for p in DOC_PATH.findall(t) if not (ROOT / p).is_file()})
    assert not missing, "\n".join(missing)


@pytest.mark.parametrize(
    ("text", "name"),
    [
        ("the fused update (issue 17)", "issue number"),
        ("see #18 item 3", "issue number"),
        ("results/pets_planner_issue17_round2.json", "issue number"),
        ("Round 2 (previous session): diagnosis", "development round"),
        ("what round 3 tried", "development round"),
        ("ebnn_attention_r2.png", "development round"),
        ("measured in the previous session", "session"),
        ("run over two sessions with --resume", "session"),
        ("the ddpg helper's own runs train longer", "helper (a project worker)"),
        ("Stop rule: if the tuning has not finished", "stop rule"),
        ("Results (18:42-18:57 UTC, bench at ...)", "timestamp of the work"),
        ("## What I would try next", "lab notebook"),
        ("## Key API (for other helpers)", "lab notebook"),
        ("before this change it took 4.8 s", "change history"),
        ("Pre-registration `docs/prereg/issue18_table42_full.md`", "pre-registration by issue"),
    ],
)
def test_each_pattern_catches_what_it_is_for(text, name):
    assert name in [n for n, p in FORBIDDEN if re.search(p, text, flags=re.I)]


@pytest.mark.parametrize(
    "text",
    ["our seed 001 reproduction", "the papers in ../shared/seeds"],
)
def test_user_patterns_catch_seed_names_and_outside_paths(text):
    assert _hits([("x", text)], FORBIDDEN_USER)


@pytest.mark.parametrize(
    "text",
    [
        "12 alternating rounds of 50 gradient steps",  # measurement rounds are fine
        "the tool's jitter round the goal",
        "a round trip through torch.load",
        "seeds 0-19, the seed of every random source",
        "a helper function that builds the batch",
        "see [the CLI](docs/reference/cli.md#experiments)",
    ],
)
def test_ordinary_words_pass(text):
    assert not _hits([("x", text)], FORBIDDEN_USER)
