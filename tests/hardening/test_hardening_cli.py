"""Issue 16, clear errors everywhere: a sweep of the issue's bad-input cases through the CLI. Each
must exit 2 with one line naming the file / field / value, no traceback, and no user file changed."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

from teachbot.cli import main


def snapshot(d: Path) -> dict[str, str]:
    return {
        str(p.relative_to(d)): hashlib.sha256(p.read_bytes()).hexdigest() for p in d.rglob("*") if p.is_file()
    }


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("cli") / "run"
    argv = ["train", "--env", "point-reach", "--agent", "random", "--steps", "20", "--out", str(out)]
    assert main(argv + ["--set", "progress=false", "--set", "eval_episodes=2"]) == 0
    return out


@pytest.fixture
def user(tmp_path, monkeypatch) -> Path:
    """The user's working folder, with their own files; every case runs in it."""
    (tmp_path / "notes.txt").write_text("mine\n")
    (tmp_path / "walk.json").write_text('{"readings": [1, 2')  # a malformed annotation file
    (tmp_path / "other.json").write_text('{"format": "something-else"}')
    monkeypatch.chdir(tmp_path)
    return tmp_path


DDPG = ["train", "--env", "point-reach", "--agent", "ddpg", "--steps", "30", "--set", "progress=false"]
CASES = {
    # name: (argv, words the one line must contain)
    "huge batch": (
        DDPG + ["--set", "learning_starts=5", "--set", "batch_size=1e12", "--out", "r1"],
        ["allocate"],
    ),
    "huge buffer": (DDPG + ["--set", "buffer_size=1e12", "--out", "r2"], ["allocate"]),
    "negative steps": (
        ["train", "--env", "point-reach", "--agent", "ddpg", "--set", "steps=-5"],
        ["steps=-5"],
    ),
    "typo key": (DDPG + ["--set", "batchsize=8", "--out", "r4"], ["batchsize"]),
    "eval 0 episodes": (["eval", "{run}", "--episodes", "0"], ["--episodes 0"]),
    "eval missing run": (["eval", "nope"], ["nope"]),
    "make-demos n 0": (["perception", "make-demos", "--n", "0", "--out", "demos"], ["--n 0"]),
    "annotate malformed": (["annotate", "show", "walk.json"], ["walk.json"]),
    "annotate foreign": (["annotate", "label", "other.json", "--rule"], ["other.json"]),
    "experiment seeds 0": (["experiment", "trivial", "--seeds", "0"], ["--seeds 0"]),
    "experiment workers 0": (["experiment", "trivial", "--workers", "0"], ["--workers 0"]),
    "experiment unknown": (["experiment", "trivail"], ["trivail"]),
    "experiment misspelt option": (["experiment", "trivial", "--set", "bogus=1"], ["bogus"]),
    "ebnn misspelt option": (["experiment", "ebnn-static", "--set", "max_episode=3"], ["max_episode"]),
    "report not a run": (["report", "."], ["neither a run"]),
    "resume with flags": (["train", "--resume", "{run}", "--env", "arena"], ["--env"]),
}


@pytest.mark.parametrize("name", list(CASES))
def test_bad_input_is_one_line_exit_2_and_changes_nothing(name, user, trained, capsys):
    argv, words = CASES[name]
    argv = [a.replace("{run}", str(trained)) for a in argv]
    before, run_before = snapshot(user), snapshot(trained)
    rc = main(argv)
    err = capsys.readouterr().err
    lines = [x for x in err.strip().splitlines() if x.strip() and "%|" not in x]  # tqdm bars aside
    assert rc == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert all(w in lines[0] for w in words), lines[0]
    after = snapshot(user)
    assert {k: v for k, v in after.items() if k in before} == before  # no user file changed
    assert snapshot(trained) == run_before  # the run a bad eval/resume named is untouched


def test_the_installed_command_prints_one_line_too(user):
    """Through a real process (``python -m teachbot.cli``): before, commands' UsageError was a
    different class there than the one main() catches, and a traceback was printed."""
    env = {**os.environ, "MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa"}
    p = subprocess.run(
        [sys.executable, "-m", "teachbot.cli", "annotate", "show", "walk.json"],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert p.returncode == 2 and "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1
    assert "walk.json" in p.stderr


def test_every_experiment_refuses_an_option_it_does_not_read():
    """A misspelt ``--set`` must never be silently ignored, whichever experiment it goes to."""
    from teachbot import registry

    for name in registry.names("experiment"):
        with pytest.raises(ValueError, match="bogus_option"):
            registry.get("experiment", name).factory(bogus_option=1)
