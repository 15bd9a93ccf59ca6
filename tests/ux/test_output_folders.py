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


def test_force_without_out_replaces_the_default_folder(tmp_path, monkeypatch, capsys):
    """``--force`` with no ``--out`` means "replace the run in the default folder", not a new
    numbered one (it made ``runs/experiments/trivial-2`` before)."""
    from teachbot.cli import main
    from teachbot.commands.common import default_out

    monkeypatch.chdir(tmp_path)
    argv = ["experiment", "trivial", "--seeds", "1", "--workers", "1", "--quick"]
    assert main(argv) == 0
    assert main([*argv, "--force"]) == 0
    assert main(argv) == 0  # without --force the next default is still numbered
    runs = sorted(p.name for p in (tmp_path / "runs" / "experiments").iterdir())
    assert runs == ["trivial", "trivial-2"], runs
    assert (tmp_path / "runs/experiments/trivial/seeds").is_dir()
    (tmp_path / "runs/x").mkdir()
    assert default_out("runs/x", force=True) == "runs/x" and default_out("runs/x") == "runs/x-2"


def test_force_removes_recorded_videos_and_keeps_user_files(tmp_path):
    """``videos/`` is a run sub-folder: what eval/the trainer recorded there goes with --force."""
    from teachbot.rundir import RunDir, prepare_new_run

    run = RunDir(tmp_path / "r")
    run.write_config({"env": "point-reach"})
    (run.path / "videos").mkdir()
    for name in ("step10_ep0.mp4", "step10_ep0_filmstrip.png", "mine.mp4"):
        (run.path / "videos" / name).write_bytes(b"x")
    run.record("videos/step10_ep0.mp4", "videos/step10_ep0_filmstrip.png")  # as video.py/evaluate.py do
    prepare_new_run(run.path, force=True)
    assert sorted(p.name for p in (run.path / "videos").iterdir()) == ["mine.mp4"]
    assert not (run.path / "config.json").exists()
