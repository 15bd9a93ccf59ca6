"""What the re-run of the hostile-input set (benchmarks/hostile_inputs.py) found, each pinned with
its hand-checked message: a refusal is one line naming the bad value or file, exit 2, and nothing
is changed or left behind."""

from __future__ import annotations

import hashlib
import json
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from teachbot.cli import main

TRAIN = ["train", "--env", "point-reach", "--agent", "random", "--set", "progress=false"]
TRAIN += ["--set", "eval_episodes=1", "--set", "checkpoint_every=5"]
ANN = (
    '{"format": "teachbot-hitl-annotations/1", "readings_cm": %s, "labels": %s, "annotator": "", "meta": {}}'
)


def digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
        for p in sorted(root.rglob("*"))
        if p.name != "run.lock"
    }


def refused(argv: list[str], capsys) -> str:
    """The one error line of a refused command (exit 2, no traceback)."""
    rc = main([str(a) for a in argv])
    err = capsys.readouterr().err
    lines = [x for x in err.strip().splitlines() if x.strip()]
    assert rc == 2 and len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.fixture(scope="module")
def pristine(tmp_path_factory) -> Path:
    """A trained run and a recorded dataset, copied per test."""
    root = tmp_path_factory.mktemp("pristine")
    assert main([*TRAIN, "--steps", "10", "--out", str(root / "run")]) == 0
    rec = ["record", "--robot", "sim", "--camera", "none", "--drive", "ik", "--episodes", "1", "--steps", "3"]
    assert main([*rec, "--out", str(root / "ds")]) == 0
    return root


@pytest.fixture
def box(pristine, tmp_path, monkeypatch) -> Path:
    work = tmp_path / "work"
    shutil.copytree(pristine, work)
    (work / "user").mkdir()
    (work / "user" / "notes.txt").write_text("a user's file")
    monkeypatch.chdir(work)
    return work


def test_force_with_a_bad_agent_setting_keeps_the_earlier_run(box, capsys):
    """Before: --force removed the run, then the agent refused its setting: the run was lost."""
    before = digest(box / "run")
    line = refused([*TRAIN, "--steps", "5", "--out", "run", "--force", "--set", "agent.nope=1"], capsys)
    assert line == "teachbot train: error: unknown config key 'agent.nope'; known: none (it has no settings)"
    assert digest(box / "run") == before


def test_an_env_refusing_a_setting_is_one_line(box, capsys):
    line = refused(["train", "--env", "arena", "--agent", "random", "--set", "env.start=nowhere"], capsys)
    assert line == (
        "teachbot train: error: env 'arena': start='nowhere': must be one of bottom-left, bottom-centre, "
        "bottom-right, centre"
    )
    assert not (box / "runs").exists()


@pytest.mark.parametrize(
    "name, text, message",
    [
        ("c.json", "[1, 2]", "config file 'c.json' holds a JSON list, not an object of tables"),
        ("c.toml", "[run]\nenv = 5\n", "--config c.toml: [run] env = 5: must be a name (text)"),
        ("c.toml", "run = 3\n", "--config c.toml: [run] must be a table"),
    ],
)
def test_config_files_that_are_not_tables(name, text, message, box, capsys):
    (box / name).write_text(text)
    line = refused(["train", "--config", name, "--steps", "5", "--out", "new"], capsys)
    assert message in line, line
    assert not (box / "new").exists()


def test_an_edited_config_json_is_named(box, capsys):
    cfg = json.loads((box / "run" / "config.json").read_text())
    (box / "run" / "config.json").write_text(json.dumps({**cfg, "trainer": [1]}))
    line = refused(["eval", "run", "--episodes", "1"], capsys)
    assert line == (
        "teachbot eval: error: run config 'run/config.json': trainer is list [1], not an object (config.json edited?)"
    )
    (box / "run" / "config.json").write_text(
        json.dumps({**cfg, "trainer": {**cfg["trainer"], "batch_size": "x"}})
    )
    before = digest(box / "run")
    line = refused(["train", "--resume", "run", "--steps", "20"], capsys)
    assert line == (
        "teachbot train: error: run config 'run/config.json': batch_size='x': expected int (config.json edited?)"
    )
    assert digest(box / "run") == before


@pytest.mark.parametrize(
    "argv, message",
    [
        (
            ["robot", "serve-fake", "--log-level", "bogus"],
            "--log-level bogus: not a log level; one of critical, error",
        ),
        (["panel", "--log-level", "warnin"], "--log-level warnin: not a log level; one of critical, error"),
        (
            ["deploy", "ik", "--robot", "fake", "--move-ticks", "0"],
            "--move-ticks 0: must be an integer in 1..1000000",
        ),
        (
            ["deploy", "ik", "--robot", "fake", "--move-ticks", "-1"],
            "--move-ticks -1: must be an integer in 1..1000000",
        ),
        (
            ["eval", "run", "--episodes", "2", "--video", "30"],
            "--video 30: more than the 2 evaluation episode(s); at most --episodes",
        ),
    ],
)
def test_option_values_refused_up_front(argv, message, box, capsys):
    before = digest(box)
    line = refused(argv, capsys)
    assert message in line, line
    assert digest(box) == before  # no folder made (the panel's runs/panel, deploy's OUT), no file changed


def test_a_damaged_episodes_log_still_gives_a_report(box, capsys):
    (box / "run" / "episodes.csv").write_text("step,return\n1,abc\n,\n")
    assert main(["report", "run"]) == 0, capsys.readouterr().err
    text = (box / "run" / "report.md").read_text()
    assert "**Training**: 1 env steps (2 episodes)" in text


def test_an_annotation_range_beyond_the_sensor_is_refused(box, capsys):
    (box / "a.json").write_text(ANN % ("[[1e308, 2, 3, 4]]", "[null]"))
    line = refused(["annotate", "show", "a.json"], capsys)
    assert "reading 0 is [1e+308, 2.0, 3.0, 4.0]: ranges must be finite and in 0..1000 cm" in line


@pytest.mark.parametrize(
    "setup, message",
    [
        (
            lambda b: (b / "ds" / "dataset.json").write_text('{"format": "other", "episodes": []}'),
            "holds another program's dataset.json (format 'other', not 'teachbot-episodes')",
        ),
        (
            lambda b: (b / "ds" / "dataset.json").write_text(
                '{"format": "teachbot-episodes", "episodes": [1'
            ),
            "dataset index 'ds/dataset.json' is truncated or corrupt",
        ),
        (
            lambda b: shutil.rmtree(b / "ds") or shutil.copytree(b / "user", b / "ds"),
            "'ds' is a non-empty folder that is not a teachbot dataset (no dataset.json)",
        ),
    ],
)
def test_record_never_writes_over_a_foreign_or_damaged_folder(setup, message, box, capsys):
    """Before: a foreign dataset.json was rewritten, a damaged one gave a traceback, a user's
    folder got a dataset.json and episodes."""
    setup(box)
    before = digest(box / "ds")
    rec = ["record", "--robot", "sim", "--camera", "none", "--drive", "ik", "--episodes", "1", "--steps", "3"]
    line = refused([*rec, "--out", "ds"], capsys)
    assert line.startswith("teachbot record: error: --out ds: ") and message in line, line
    assert digest(box / "ds") == before


def test_deploy_refuses_a_users_folder(box, capsys):
    before = digest(box / "user")
    line = refused(["deploy", "ik", "--robot", "fake", "--episodes", "1", "--out", "user"], capsys)
    assert "--out user: a non-empty folder that is not an earlier deployment (no robot/dataset.json)" in line
    assert digest(box / "user") == before


def test_a_dataset_index_naming_a_folder_outside_is_refused(box):
    from teachbot.datasets import DatasetError, load_dataset

    idx = json.loads((box / "ds" / "dataset.json").read_text())
    (box / "ds" / "dataset.json").write_text(json.dumps({**idx, "episodes": ["../user"]}))
    with pytest.raises(
        DatasetError, match=r"names episode '\.\./user', which is not a folder of the dataset"
    ):
        load_dataset(box / "ds")


def test_a_non_numeric_fps_names_the_episode_meta(box):
    from teachbot.lerobot_format import LeRobotFormatError, from_teachbot_dataset

    meta = box / "ds" / "episode_0000" / "meta.json"
    meta.write_text(json.dumps({**json.loads(meta.read_text()), "fps": "fast"}))
    with pytest.raises(LeRobotFormatError, match=r"meta.json': fps 'fast' is not a positive number"):
        from_teachbot_dataset(box / "ds", box / "lr")


def test_robot_state_reads_an_arm_that_another_client_commands(capsys):
    """Reading is not commanding: before, ``robot state`` asked for the control lease and was
    refused while a deployment (or the panel) drove the arm."""
    from teachbot.robots.arm.rest import RestArm
    from teachbot.robots.arm.server.app import ServerThread, create_app
    from teachbot.robots.arm.server.fake import FakeArm
    from teachbot.robots.point import SimPointRobot

    arm = FakeArm(SimPointRobot(), np.full(2, -1.0), np.full(2, 1.0), dt=0.05)
    try:
        with ServerThread(create_app(arm)) as srv, RestArm(srv.url, client_name="deploy") as holder:
            holder.move(np.array([0.25, -0.25]))
            assert main(["robot", "state", srv.url]) == 0
            assert json.loads(capsys.readouterr().out)["positions"] == pytest.approx([0.25, -0.25], abs=0.01)
            holder.move(np.array([0.0, 0.0]))  # the holder still commands
            assert holder.last_move is not None and holder.last_move["state"] == "reached"
    finally:
        arm.shutdown()


def test_rover_serve_fake_stops_cleanly_at_once(tmp_path):
    """SIGTERM as soon as the port is printed (a script that read it): exit 0, no traceback."""
    p = subprocess.Popen(
        [sys.executable, "-m", "teachbot.cli", "rover", "serve-fake"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    assert p.stdout is not None
    first = p.stdout.readline()
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate(timeout=30)
    assert first.startswith("fake rover serving on /dev/")
    assert p.returncode == 0 and "Traceback" not in err and "learning_starts" not in first + out, err


def test_vec_trainer_releases_its_run_locks_when_it_finishes_or_fails(tmp_path, monkeypatch):
    import teachbot.train_vec as tv
    from teachbot.rundir import _LOCKS, _lock_key

    ov = {"steps": 50, "learning_starts": 25, "batch_size": 16, "progress": False, "eval_episodes": 1}
    ov |= {"env.max_episode_steps": 25, "agent.hidden": [16, 16]}
    runs = tv.train_seeds(tmp_path / "ok", [0, 1], ov)
    assert all(_lock_key(r.run_dir) not in _LOCKS for r in runs)

    def broken(*a, **k):
        raise RuntimeError("the env failed")

    monkeypatch.setattr(tv, "rollout_batch", broken)
    vec = tv.VecTrainer("arm-reach", "ddpg", tmp_path / "bad", [0, 1], ov)
    for run in vec.runs:
        run.ensure()  # locked, as after the configs are written
    with pytest.raises(RuntimeError, match="the env failed"):
        vec.train()
    assert all(_lock_key(run.path) not in _LOCKS for run in vec.runs)


def test_record_shows_each_episode_and_names_its_folder(box, capsys):
    rec = ["record", "--robot", "sim", "--camera", "none", "--drive", "ik", "--episodes", "2", "--steps", "3"]
    assert main([*rec, "--out", "d2"]) == 0
    cap = capsys.readouterr()
    assert "episode 1/2: 3 ticks -> d2/episode_0000\nepisode 2/2: 3 ticks -> d2/episode_0001\n" in cap.out
    assert "episode 2/2" in cap.err  # the bar over each episode's ticks
    assert "recorded 2 episode(s) into d2" in cap.out


def test_perception_score_names_the_file_it_wrote(monkeypatch, tmp_path, capsys):
    import teachbot.perception.score as pe

    monkeypatch.setattr(pe, "evaluate_model", lambda *a, **k: {"rho": 0.5})
    monkeypatch.chdir(tmp_path)
    (tmp_path / "m.pt").write_bytes(b"")
    rc = main(["perception", "score", "--model", "m.pt", "--out", "score.json"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert json.loads(cap.out) == {"rho": 0.5} and "wrote: score.json" in cap.err


def test_set_steps_is_bounded_like_the_option(box, capsys):
    """Before: --set steps=1e12 was taken and trained until stopped."""
    line = refused([*TRAIN, "--out", "new", "--set", "steps=1e12"], capsys)
    assert line == "teachbot train: error: steps=1000000000000: must be in 1..1000000000 (as --steps)"
    assert not (box / "new").exists()


def test_perception_train_without_videos_makes_no_folder(box, capsys):
    line = refused(["perception", "train", "--videos", "user", "--out", "m/model.pt"], capsys)
    assert line.startswith("teachbot perception: error: video folder 'user' holds no video file (.mp4,")
    assert not (box / "m").exists()  # before: m/plots was left behind


def test_annotate_label_by_rule_names_the_file(box, capsys):
    (box / "walk.json").write_text(ANN % ("[[10, 20, 30, 40], [5, 6, 7, 8]]", "[null, null]"))
    assert main(["annotate", "label", "walk.json", "--rule"]) == 0
    out = capsys.readouterr().out
    assert out.strip().endswith("-> walk.json") and "labelled 2 readings with Algorithm 2" in out
