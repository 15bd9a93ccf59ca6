"""`teachbot eval` on a run directory, and Ctrl-C saving a final checkpoint."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time

from teachbot.io import load_torch


def _cli(*args, **kw):
    return subprocess.run(
        [sys.executable, "-m", "teachbot.cli", *args], capture_output=True, text=True, timeout=300, **kw
    )


def test_eval_prints_and_saves_figures(tmp_path):
    run = tmp_path / "run"
    assert (
        _cli(
            "train",
            "--env",
            "point-reach",
            "--agent",
            "random",
            "--steps",
            "200",
            "--out",
            str(run),
            "--set",
            "progress=false",
        ).returncode
        == 0
    )
    r = _cli("eval", str(run), "--episodes", "6")
    assert r.returncode == 0, r.stderr
    printed = json.loads(r.stdout)
    saved = json.loads(next(run.glob("eval_point-reach_*.json")).read_text())
    assert printed["success_rate"] == saved["success_rate"] and len(saved["returns"]) == 6
    assert next(run.glob("plots/eval_point-reach_*.png")).stat().st_size > 1000
    # evaluating on another env with the same spaces, with an env override
    r = _cli("eval", str(run), "--episodes", "3", "--env", "point-reach", "--set", "max_episode_steps=5")
    assert r.returncode == 0 and json.loads(r.stdout)["length_mean"] == 5.0


def test_ctrl_c_saves_a_checkpoint_at_the_step_reached(tmp_path):
    run = tmp_path / "run"
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "teachbot.cli",
            "train",
            "--env",
            "point-reach",
            "--agent",
            "random",
            "--steps",
            "100000000",
            "--out",
            str(run),
            "--set",
            "progress=false",
            "--set",
            "checkpoint_every=100000000",
            "--set",
            "eval_every=0",
            "--set",
            "buffer_size=50000",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # wait until training runs (a logged episode): a Ctrl-C before the trainer's handler is
    # installed stops at once, and the CLI then says no checkpoint was written (tested below)
    csv_path = run / "episodes.csv"
    while not (csv_path.exists() and len(csv_path.read_text().splitlines()) >= 2):
        assert p.poll() is None, p.communicate()[1]
        time.sleep(0.05)
    os.kill(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130 and "last checkpoint saved: " in err, err
    with (run / "episodes.csv").open() as f:
        rows = list(csv.DictReader(f))
    ck = load_torch(run / "checkpoints" / "last.pt")["trainer"]
    assert ck["step"] == int(rows[-1]["step"]) > 0  # the checkpoint holds exactly what the CSV shows
    assert ck["episode"] == int(rows[-1]["episode"]) == len(rows)
    # the signal lands mid-episode (then the cut episode is logged, marked) or between episodes
    last = rows[-1]
    assert last.get("interrupted") == "1" or int(last["length"]) == 20, last


def test_ctrl_c_before_training_runs_does_not_claim_a_checkpoint(tmp_path, monkeypatch, capsys):
    """A Ctrl-C that lands before the trainer's handler (e.g. while TensorBoard imports) stops at
    once; the CLI must not say a checkpoint was saved when none was (issue 20)."""
    from teachbot import train as train_mod
    from teachbot.cli import main

    def interrupted_at_once(self):  # type: ignore[no-untyped-def]
        raise KeyboardInterrupt

    monkeypatch.setattr(train_mod.Trainer, "train", interrupted_at_once)
    code = main(
        ["train", "--env", "point-reach", "--agent", "random", "--steps", "50", "--out", str(tmp_path / "r")]
    )
    err = capsys.readouterr().err
    assert code == 130
    assert "checkpoint saved" not in err and "no checkpoint written now" in err
    assert not (tmp_path / "r" / "checkpoints" / "last.pt").exists()
