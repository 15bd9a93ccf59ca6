"""Issue 16, run directories: no command may delete or alter a user's files (the critical cases),
resume continues exactly or refuses, atomic writes respect the umask and leave no temp files."""

from __future__ import annotations

import errno
import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from teachbot.cli import main
from teachbot.io import atomic_write_text, clean_stale_tmp
from teachbot.rundir import RunDirError, check_experiment_out, is_run

TRAIN = ["train", "--env", "point-reach", "--agent", "random", "--steps", "20", "--set", "progress=false"]
TRAIN += ["--set", "eval_episodes=2"]


def snapshot(d: Path) -> dict[str, str]:
    return {
        str(p.relative_to(d)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(d.rglob("*"))
        if p.is_file()
    }


def run(argv: list[str], capsys) -> tuple[int, str]:
    rc = main([str(a) for a in argv])
    err = capsys.readouterr().err
    return rc, err


def one_line(err: str) -> str:
    lines = [x for x in err.strip().splitlines() if x.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.fixture
def project(tmp_path: Path) -> Path:
    """A user's project folder that happens to hold a config.json and an episodes.csv."""
    p = tmp_path / "proj"
    (p / "src").mkdir(parents=True)
    (p / "config.json").write_text('{"my": "settings"}\n')
    (p / "episodes.csv").write_text("episode,note\n1,my data\n")
    (p / "src" / "main.py").write_text("print('hi')\n")
    return p


def test_force_never_deletes_a_folder_that_is_not_a_run(project, capsys):
    before = snapshot(project)  # before: shutil.rmtree(out) because out/config.json existed
    rc, err = run(TRAIN + ["--out", project, "--force"], capsys)
    assert rc == 2 and "not a teachbot run" in one_line(err) and str(project) in err
    assert snapshot(project) == before


def test_out_into_a_non_run_folder_is_refused_and_nothing_changes(project, capsys):
    before = snapshot(project)  # before: config.json overwritten, episodes.csv merged, exit 0
    rc, err = run(TRAIN + ["--out", project], capsys)
    assert rc == 2 and str(project) in one_line(err)
    assert snapshot(project) == before


@pytest.mark.parametrize("where", [".", "~", "/"])
def test_force_refuses_cwd_home_and_root_even_when_they_are_runs(tmp_path, monkeypatch, capsys, where):
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.chdir(home)
    assert run(TRAIN + ["--out", home], capsys)[0] == 0  # make home (= cwd) a real run ...
    (home / "thesis.tex").write_text("years of work\n")
    before = snapshot(home)
    out = os.path.expanduser(where)
    rc, err = run(TRAIN + ["--out", out, "--force"], capsys)
    assert rc == 2 and "--force refuses" in one_line(err)  # ... --force still refuses it
    assert snapshot(home) == before


def test_force_on_a_run_removes_only_what_teachbot_wrote(tmp_path, capsys):
    out = tmp_path / "run"
    assert run(TRAIN + ["--out", out], capsys)[0] == 0
    (out / "notes.md").write_text("my notes\n")
    (out / "plots" / "photo.jpg").write_bytes(b"\xff\xd8 mine")
    rc, err = run(TRAIN + ["--out", out], capsys)
    assert rc == 2 and "--force" in one_line(err)  # without --force: refused
    assert run(TRAIN + ["--out", out, "--force", "--seed", "1"], capsys)[0] == 0
    assert (out / "notes.md").read_text() == "my notes\n" and (out / "plots" / "photo.jpg").exists()
    import csv

    steps = [int(float(r["step"])) for r in csv.DictReader((out / "episodes.csv").open())]
    assert steps == sorted(set(steps)) and steps[-1] == 20  # the new run's rows only, none merged
    assert json.loads((out / "config.json").read_text())["trainer"]["seed"] == 1
    assert is_run(out) and "episodes.csv" in json.loads((out / "run.json").read_text())["files"]


def test_resume_refuses_what_it_cannot_continue_exactly(tmp_path, capsys):
    out = tmp_path / "run"
    assert run(TRAIN + ["--out", out], capsys)[0] == 0
    rc, err = run(["train", "--resume", out, "--set", "batch_size=8", "--seed", "3"], capsys)
    assert rc == 2 and "--seed, --set cannot change it" in one_line(err)  # before: silently ignored
    buf = (out / "buffer.npz").read_bytes()
    (out / "buffer.npz").write_bytes(buf[: len(buf) // 2])  # truncated by a full disk or a kill
    rc, err = run(["train", "--resume", out, "--steps", "40"], capsys)
    assert rc == 2 and "buffer.npz" in one_line(err) and "truncated or corrupt" in err
    (out / "buffer.npz").write_bytes(buf)
    (out / "checkpoints" / "last.pt").unlink()  # killed before its first checkpoint
    rows = (out / "episodes.csv").read_text()
    rc, err = run(["train", "--resume", out, "--steps", "40"], capsys)
    assert rc == 2 and "no checkpoint" in one_line(err)  # before: restarted at 0, duplicated rows
    assert (out / "episodes.csv").read_text() == rows
    (out / "config.json").write_text('{"env": "point-reach", ')  # corrupt
    rc, err = run(["train", "--resume", out], capsys)
    assert rc == 2 and "config.json" in one_line(err) and "corrupt" in err
    rc, err = run(["train", "--resume", tmp_path / "nope"], capsys)
    assert rc == 2 and "nope" in one_line(err)


def test_full_disk_is_one_line_and_leaves_no_temp_file(tmp_path, monkeypatch, capsys):
    out = tmp_path / "run"

    def full(fd: int) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr("teachbot.io.os.fsync", full)
    rc, err = run(TRAIN + ["--out", out], capsys)
    assert rc == 2 and "No space left on device" in one_line(err)
    assert not [p for p in tmp_path.rglob("*.tmp")]


def test_atomic_writes_respect_the_umask_and_keep_a_files_mode(tmp_path):
    old = os.umask(0o022)
    try:
        assert os.stat(atomic_write_text(tmp_path / "a.txt", "x")).st_mode & 0o777 == 0o644  # was 0600
        os.umask(0o077)
        assert os.stat(atomic_write_text(tmp_path / "b.txt", "x")).st_mode & 0o777 == 0o600
        os.chmod(tmp_path / "a.txt", 0o640)
        assert os.stat(atomic_write_text(tmp_path / "a.txt", "y")).st_mode & 0o777 == 0o640
    finally:
        os.umask(old)


def test_temp_files_are_removed_on_failure_and_after_a_kill(tmp_path):
    from teachbot.io import atomic_write

    def boom(f) -> None:
        f.write(b"half")
        raise RuntimeError("writer failed")

    with pytest.raises(RuntimeError):
        atomic_write(tmp_path / "c.json", boom)
    assert list(tmp_path.iterdir()) == []
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    stale = tmp_path / f".c.json.{int(dead.stdout)}.k3x_9a.tmp"  # what a kill -9 mid-write leaves
    stale.write_bytes(b"torn")
    mine = tmp_path / f".c.json.{os.getpid()}.zz.tmp"  # a live writer's (this process): kept
    mine.write_bytes(b"in progress")
    atomic_write_text(tmp_path / "c.json", "{}")
    assert not stale.exists() and mine.exists() and clean_stale_tmp(tmp_path / "c.json") == 0


def test_experiment_rerun_into_a_folder_with_earlier_seeds(tmp_path, capsys):
    out = tmp_path / "exp"
    (out / "seeds" / "5").mkdir(parents=True)
    (out / "experiment.json").write_text('{"name": "trivial", "seeds": 6}')
    (out / "seeds" / "5" / "result.json").write_text("{}")
    (out / "README.txt").write_text("mine\n")
    with pytest.raises(RunDirError, match="earlier run's results"):
        check_experiment_out(out)  # before: seeds 0-5 of the old run mixed into the new report
    rc, err = run(["experiment", "trivial", "--seeds", "2", "--workers", "1", "--out", out], capsys)
    assert rc == 2 and "earlier run" in one_line(err)
    check_experiment_out(out, force=True)
    assert not (out / "seeds").exists() and (out / "README.txt").read_text() == "mine\n"
    user = tmp_path / "mine"
    user.mkdir()
    (user / "data.csv").write_text("1\n")
    with pytest.raises(RunDirError, match="not an experiment"):
        check_experiment_out(user, force=True)
