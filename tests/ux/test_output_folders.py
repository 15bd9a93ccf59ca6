"""Issue 20 (6): output folders of documented command sequences never collide.

Default run folders are numbered (``runs/<env>-<agent>-s<seed>``, then ``-2``, ``-3``, …), so
the docs/hitl.md sequence (three ``teachbot train --env arena --agent hitl`` in a row) runs; this
is checked with the same defaults on the tiny point env (three hitl runs cost ~30 s of CPU; measured by
hand: the second failed with "already holds a teachbot run" before, and now writes ``-2``). The
docs' explicit ``--out`` folders are checked statically: no folder is written by two different
commands (``record`` and ``perception make-demos`` both used ``runs/demos``), and no two ``train``
examples of one page write the same folder.
"""

from __future__ import annotations

import subprocess
import sys
from collections import defaultdict

from test_doc_examples import _argv, doc_commands


def test_default_train_folders_are_numbered(tmp_path):
    outs = []
    for _ in range(2):
        r = subprocess.run(
            [sys.executable, "-m", "teachbot.cli", "train", "--env", "point-reach", "--agent", "random",
             "--steps", "20", "--set", "progress=false"],
            capture_output=True, text=True, timeout=300, cwd=tmp_path,
        )  # fmt: skip
        assert r.returncode == 0, r.stderr[-2000:]
        outs.append(r.stdout.rsplit("run directory: ", 1)[1].split()[0])
    assert outs == ["runs/point-reach-random-s0", "runs/point-reach-random-s0-2"]
    assert all((tmp_path / o / "config.json").is_file() for o in outs)
    # an explicit --out is never renumbered: an existing run there is still an error
    r = subprocess.run(
        [sys.executable, "-m", "teachbot.cli", "train", "--env", "point-reach", "--agent", "random",
         "--steps", "20", "--out", outs[0]],
        capture_output=True, text=True, timeout=300, cwd=tmp_path,
    )  # fmt: skip
    assert r.returncode == 2 and "already holds a teachbot run" in r.stderr


def _writer(argv: list[str]) -> str | None:
    """The command that writes into --out (None: it does not write a folder there)."""
    if not argv or "--out" not in argv:
        return None
    if argv[0] == "perception" and argv[1] == "train":
        return None  # --out is a model file
    if argv[0] == "annotate":
        return None  # --out is a JSON file
    return " ".join(argv[:2]) if argv[0] in ("perception", "robot", "rover") else argv[0]


def test_documented_output_folders_do_not_collide():
    by_folder: dict[str, set[str]] = defaultdict(set)
    trains: dict[tuple[str, str], list[str]] = defaultdict(list)
    for where, cmd in doc_commands():
        argv = _argv(cmd)
        w = _writer(argv)
        if w is None:
            continue
        out = argv[argv.index("--out") + 1].rstrip("/")
        by_folder[out].add(w)
        if w == "train":
            trains[(where.split(":")[0], out)].append(where)
    shared = {f: ws for f, ws in by_folder.items() if len(ws) > 1}
    assert not shared, f"folders written by different commands in the docs: {shared}"
    twice = {k: v for k, v in trains.items() if len(v) > 1}
    assert not twice, f"two train examples on one page write the same --out: {twice}"
