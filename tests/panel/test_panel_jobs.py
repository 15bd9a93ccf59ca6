"""Teach / train / deploy jobs of the panel: what the page may start, and what it shows."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

import pytest
from panel_util import StubLink

from teachbot.panel.app import Panel, PanelError
from teachbot.panel.jobs import Job, find_run


@pytest.fixture
def panel(tmp_path: Path):
    p = Panel(StubLink(), None, tmp_path, {"spec": "stub"})
    yield p
    p.close()


def test_teach_needs_recorded_videos_and_a_goal_image(panel, tmp_path):
    with pytest.raises(PanelError, match="no recorded videos yet"):
        panel.start_job({"kind": "teach", "dataset": "demos"})
    (tmp_path / "demos" / "videos").mkdir(parents=True)
    (tmp_path / "demos" / "videos" / "episode_0000.mp4").write_bytes(b"x")
    with pytest.raises(PanelError, match="no goal image yet"):
        panel.start_job({"kind": "teach", "dataset": "demos"})
    for bad, match in (
        ({"kind": "teach", "dataset": "../etc"}, "letters, digits"),
        ({"kind": "train", "env": "arm-reach", "agent": "ddpg", "steps": -5}, "whole number"),
        ({"kind": "train", "env": "arm-reach", "agent": "ddpg", "set": ["a=1; rm -rf /"]}, "KEY=VALUE"),
        ({"kind": "shell"}, "teach or train"),
    ):
        with pytest.raises(PanelError, match=match):
            panel.start_job(bad)
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())


def test_a_second_job_while_one_runs_is_refused(panel, tmp_path):
    job = Job("train", ["--version"], tmp_path / "runs" / "x", tmp_path, tmp_path)
    job.proc = object()  # type: ignore[assignment]  # looks running
    panel.job = job
    with pytest.raises(PanelError, match="a train job is running"):
        panel.start_job({"kind": "train", "env": "arm-reach", "agent": "ddpg"})
    panel.job = None


def test_job_output_progress_and_curve(tmp_path):
    out = tmp_path / "runs" / "r"
    job = Job("train", [], out, tmp_path, tmp_path)
    job.args = []
    code = (
        "import sys, time\n"
        "sys.stdout.write('training: 10%|#  | 1/10\\r'); sys.stdout.flush()\n"
        "sys.stdout.write('\\x1b[A training: 50%|### | 5/10\\r'); sys.stdout.flush()\n"
        "print('done')\n"
    )
    job.proc = None
    import subprocess
    import threading

    job.proc = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.STDOUT
    )
    t = threading.Thread(target=job._read)
    t.start()
    t.join(30)
    assert job.returncode == 0 and job.percent == 50.0
    lines = [ln for ln in job.lines if "training" in ln]
    assert lines == ["training: 50%|### | 5/10"]  # one line per progress bar, escapes removed
    out.mkdir(parents=True)
    (out / "episodes.csv").write_text("step,episode,return\n50,1,-50\n100,2,-40\n150,3,\n")
    (out / "eval.csv").write_text("step,success_rate\n100,0.5\n")
    (out / "report.md").write_text("# r\n")
    c = job.curve()
    assert c["return"] == [[50.0, -50.0], [100.0, -40.0]] and c["success"] == [[100.0, 0.5]]
    p = job.progress()
    assert p["status"] == "done" and p["report"] == "runs/r/report.md" and p["percent"] == 100.0


def test_find_run_needs_a_checkpoint(tmp_path):
    (tmp_path / "a" / "b").mkdir(parents=True)
    (tmp_path / "a" / "b" / "config.json").write_text("{}")
    assert find_run(tmp_path) is None
    (tmp_path / "a" / "b" / "checkpoints").mkdir()
    (tmp_path / "a" / "b" / "checkpoints" / "last.pt").write_bytes(b"")
    assert find_run(tmp_path) == tmp_path / "a" / "b"


def test_the_runs_list_leaves_out_a_folder_gone_while_it_is_read(panel, tmp_path, monkeypatch):
    """The page reads the list every few seconds while other processes write into the folder: a
    folder removed between being listed and being read is left out, the rest is still listed."""
    for name in ("a", "b"):
        (tmp_path / "runs" / name / "checkpoints").mkdir(parents=True)
        (tmp_path / "runs" / name / "checkpoints" / "last.pt").write_bytes(b"")
    (tmp_path / "runs" / "a" / "report.md").write_text("# a\n")
    (tmp_path / "runs" / "gone").mkdir()
    real_scandir = os.scandir

    def scandir(path: Any) -> Any:  # "gone" was listed, then removed before it was read
        if Path(path).name == "gone":
            raise FileNotFoundError(2, "No such file or directory", str(path))
        return real_scandir(path)

    monkeypatch.setattr(os, "scandir", scandir)
    assert panel.runs() == [{"path": "runs/a", "report": True}, {"path": "runs/b", "report": False}]


def test_policy_run_is_refused_without_a_rest_arm_or_a_trained_run(panel, tmp_path):
    with pytest.raises(PanelError, match="REST arms"):
        panel.start_policy({"run": "runs/x"}, "tab")
    panel.robot_spec = {"spec": "http://127.0.0.1:1", "url": "http://127.0.0.1:1"}
    (tmp_path / "runs" / "x").mkdir(parents=True)
    with pytest.raises(PanelError, match="no trained policy"):
        panel.start_policy({"run": "runs/x"}, "tab")
    with pytest.raises(PanelError, match="only paths inside"):
        panel.start_policy({"run": "../"}, "tab")
