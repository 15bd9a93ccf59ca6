"""Consistent checkpoints (checkpoint + buffer + logs as one snapshot), one writer per run, a
failed command never rewrites config.json or leaves a half-made folder, and never a write or a
delete through a symbolic link."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from teachbot.cli import main
from teachbot.rundir import NEXT, SNAPSHOT, read_snapshot

TRAIN = ["train", "--env", "point-reach", "--agent", "random", "--set", "progress=false"]
TRAIN += ["--set", "eval_episodes=1", "--set", "checkpoint_every=10"]


def run(argv, capsys) -> tuple[int, str]:
    rc = main([str(a) for a in argv])
    return rc, capsys.readouterr().err


def digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.fixture
def trained(tmp_path, capsys) -> Path:
    out = tmp_path / "run"
    assert run(TRAIN + ["--steps", "20", "--out", out], capsys)[0] == 0
    return out


def test_a_snapshot_names_its_files_and_rows(trained):
    m = read_snapshot(trained)
    assert m["step"] == 20 and m["state"] == "done"
    assert m["files"]["buffer.npz"] == digest(trained / "buffer.npz")
    assert m["files"]["checkpoints/last.pt"] == digest(trained / "checkpoints" / "last.pt")
    assert m["rows"]["episodes"] >= 1
    assert not any((trained / NEXT).iterdir())


def test_kill_before_the_commit_keeps_the_previous_snapshot(trained, capsys):
    """Buffer written, checkpoint not (the old order's bug): the half-made snapshot is discarded."""
    before = read_snapshot(trained)
    nxt = trained / NEXT
    (nxt / "buffer.npz").write_bytes(b"a newer buffer that never got its checkpoint")
    rc, err = run(["train", "--resume", trained, "--steps", "30"], capsys)
    assert rc == 0, err
    m = read_snapshot(trained)
    assert m["step"] == 30 and before["step"] == 20


def test_kill_after_the_commit_is_completed_on_resume(trained, capsys):
    m = read_snapshot(trained)
    nxt = trained / NEXT
    # as if killed just after the manifest of a new snapshot: its files still in next/
    (nxt / "buffer.npz").write_bytes((trained / "buffer.npz").read_bytes())
    (nxt / "last.pt").write_bytes((trained / "checkpoints" / "last.pt").read_bytes())
    (trained / "buffer.npz").write_bytes(b"the old buffer, half replaced")
    (trained / SNAPSHOT).write_text(json.dumps({**m, "state": "moving"}))
    rc, err = run(["train", "--resume", trained, "--steps", "30"], capsys)
    assert rc == 0, err
    assert read_snapshot(trained)["step"] == 30


def test_a_buffer_that_does_not_match_its_checkpoint_is_refused(trained, tmp_path, capsys):
    other = tmp_path / "other"
    assert run(TRAIN + ["--steps", "10", "--out", other, "--set", "seed=5"], capsys)[0] == 0
    (trained / "buffer.npz").write_bytes((other / "buffer.npz").read_bytes())  # a valid zip, not ours
    cfg = (trained / "config.json").read_bytes()
    rc, err = run(["train", "--resume", trained, "--steps", "30"], capsys)
    assert rc == 2 and "buffer.npz does not match the snapshot at step 20" in err
    assert (trained / "config.json").read_bytes() == cfg


def test_a_log_that_lost_rows_is_refused(trained, capsys):
    csv = trained / "episodes.csv"
    csv.write_text(csv.read_text().splitlines()[0] + "\n")  # header only
    rc, err = run(["train", "--resume", trained, "--steps", "30"], capsys)
    assert rc == 2 and "episodes.csv has 0 rows up to step 20" in err


def test_a_second_writer_is_refused_naming_the_first(trained, capsys):
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time\nfrom teachbot.rundir import lock_run\n"
            "lock_run(sys.argv[1]); print('held', flush=True); time.sleep(60)",
            str(trained),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        before = {p: digest(p) for p in trained.rglob("*") if p.is_file() and p.name != "run.lock"}
        rc, err = run(["train", "--resume", trained, "--steps", "30"], capsys)
        assert rc == 2 and f"being written by another teachbot process (pid {holder.pid})" in err
        rc, err = run(TRAIN + ["--steps", "20", "--out", trained, "--force"], capsys)
        assert rc == 2 and "another teachbot process is writing this run" in err
        after = {p: digest(p) for p in trained.rglob("*") if p.is_file() and p.name != "run.lock"}
        assert after == before
    finally:
        holder.kill()
        holder.wait()
    time.sleep(0.1)
    assert run(["train", "--resume", trained, "--steps", "30"], capsys)[0] == 0  # the lock died with it


def test_a_failed_resume_never_rewrites_config_json(trained, capsys):
    cfg = (trained / "config.json").read_bytes()
    for steps in ("10", "0", "-5"):
        rc, err = run(["train", "--resume", trained, "--steps", steps], capsys)
        assert rc == 2 and f"--steps {steps}" in err
    assert (trained / "config.json").read_bytes() == cfg
    assert run(["train", "--resume", trained, "--steps", "30"], capsys)[0] == 0  # a plain resume works


def test_a_failed_validation_leaves_no_folder(tmp_path, capsys):
    out = tmp_path / "new"
    rc, err = run(TRAIN + ["--steps", "20", "--out", out, "--set", "env.max_episode_steps=-3"], capsys)
    assert rc == 2 and "max_episode_steps" in err and "-3" in err
    assert not out.exists()
    assert run(TRAIN + ["--steps", "20", "--out", out], capsys)[0] == 0  # the corrected command runs


def test_symlinked_plots_folder_is_replaced_never_written_through(trained, tmp_path, capsys):
    user = tmp_path / "user_plots"
    user.mkdir()
    (user / "learning_curve.png").write_bytes(b"the user's own picture")
    import shutil

    shutil.rmtree(trained / "plots")
    (trained / "plots").symlink_to(user)
    rc, err = run(TRAIN + ["--steps", "20", "--out", trained, "--force"], capsys)
    assert rc == 0, err
    assert (user / "learning_curve.png").read_bytes() == b"the user's own picture"
    assert not (trained / "plots").is_symlink() and (trained / "plots" / "learning_curve.png").is_file()


def test_force_keeps_a_user_file_with_a_teachbot_like_name(trained, capsys):
    mine = trained / "tb" / "events.out.tfevents.my-own-notes"
    mine.write_text("a user's file that only looks like TensorBoard's")
    rc, err = run(TRAIN + ["--steps", "20", "--out", trained, "--force"], capsys)
    assert rc == 0, err
    assert mine.read_text().startswith("a user's file")


def test_a_log_that_is_a_link_is_replaced_not_appended_through(trained, tmp_path, capsys):
    user = tmp_path / "notes.csv"
    user.write_text("step,note\n1,mine\n")
    csv = trained / "episodes.csv"
    rows = csv.read_text()
    csv.unlink()
    csv.symlink_to(user)
    # the log points elsewhere: the snapshot's row check refuses (never reads the user's file as ours)
    rc, err = run(["train", "--resume", trained, "--steps", "30"], capsys)
    assert user.read_text() == "step,note\n1,mine\n"
    if rc == 0:  # (a log with the same rows would pass: then it was replaced, not written through)
        assert not csv.is_symlink()
    csv.unlink()
    csv.write_text(rows)


def test_a_symlinked_videos_folder_is_replaced_by_eval(trained, tmp_path, capsys):
    user = tmp_path / "my_videos"
    user.mkdir()
    (user / "holiday.mp4").write_bytes(b"a user's video")
    (trained / "videos").symlink_to(user)
    rc, err = run(["eval", trained, "--episodes", "1", "--video", "1"], capsys)
    assert rc == 0, err
    assert [p.name for p in user.iterdir()] == ["holiday.mp4"]
    assert not (trained / "videos").is_symlink() and any((trained / "videos").iterdir())


def test_a_file_where_a_run_folder_should_be_is_refused_before_training(trained, capsys):
    import shutil

    shutil.rmtree(trained / "plots")
    (trained / "plots").write_text("not a folder")
    before = digest(trained / "buffer.npz")
    rc, err = run(["train", "--resume", trained, "--steps", "30"], capsys)
    assert rc == 2 and "plots" in err and "is a file" in err
    assert digest(trained / "buffer.npz") == before  # refused before any training
