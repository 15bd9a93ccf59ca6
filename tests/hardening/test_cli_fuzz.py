"""A fuzzer of the whole command line (Hypothesis): options and values for every command, and
damaged run folders, datasets and annotation files.

Properties, for every generated command line:

* never a traceback: ``main()`` returns an exit code (a long run that was accepted is stopped
  by an alarm, which counts as accepted);
* never a file outside the output folder changed: a user's folder next to the sandbox, and the
  damaged inputs a refused command named, are byte for byte as before;
* each refusal (exit 2) is one line that names the bad value, option or file.

The CI profile (``cli-fuzz-ci``, the default) is derandomized and bounded to a few minutes;
``benchmarks/fuzz_cli.py`` runs the ``cli-fuzz-long`` profile (fresh cases, many more).
"""

from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import signal
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from teachbot.cli import main
from teachbot.commands import build_parser

settings.register_profile(
    "cli-fuzz-ci",
    derandomize=True,
    deadline=None,
    database=None,
    max_examples=int(os.environ.get("TEACHBOT_FUZZ_EXAMPLES", "25")),
    suppress_health_check=list(HealthCheck),
)
settings.register_profile(
    "cli-fuzz-long",
    deadline=None,
    database=None,
    max_examples=int(os.environ.get("TEACHBOT_FUZZ_EXAMPLES", "400")),
    suppress_health_check=list(HealthCheck),
)
PROFILE = settings.get_profile(os.environ.get("TEACHBOT_FUZZ_PROFILE", "cli-fuzz-ci"))
ALARM_S = 20  # an accepted command that runs longer is stopped here (it was not refused)

# commands that serve forever or drive hardware when accepted: fuzzed at the parser only
SERVE = {("robot", "serve-fake"), ("robot", "serve-dynamixel"), ("rover", "serve-fake"), ("panel",)}
SERVE |= {("rover", "ping"), ("record",), ("deploy",), ("teach",), ("experiment",), ("sweep",)}


def _commands(
    parser: argparse.ArgumentParser, path: tuple[str, ...] = ()
) -> dict[tuple[str, ...], argparse.ArgumentParser]:
    out = {}
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        return {path: parser}
    for name, p in subs[0].choices.items():
        out.update(_commands(p, (*path, name)))
    return out


COMMANDS = _commands(build_parser())
HOSTILE = [
    "-1",
    "0",
    "-5",
    "nan",
    "inf",
    "-inf",
    "1e309",
    str(2**70),
    "70000",
    "3",
    "0.5",
    "",
    " ",
    "noeq",
    "a=b",
    "agent.lr=1",
    "steps=0",
    "env.max_episode_steps=-3",
    "é" * 200,
    "x" * 300,
    "../../etc",
    "/dev/null",
    "--",
    "true",
    "1e-320",
]


class Alarm(Exception):
    pass


def _on_alarm(*_):
    raise Alarm()


def digest(root: Path) -> dict[str, str]:
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_file() and not p.is_symlink() and p.name != "run.lock":
            out[str(p.relative_to(root))] = hashlib.sha256(p.read_bytes()).hexdigest()
        elif p.is_symlink():
            out[str(p.relative_to(root))] = "link->" + os.readlink(p)
    return out


@pytest.fixture(scope="module")
def pristine(tmp_path_factory) -> Path:
    """A trained run, an annotation file and a dataset, made once and copied per example."""
    root = tmp_path_factory.mktemp("pristine")
    assert (
        main(
            [
                "train",
                "--env",
                "point-reach",
                "--agent",
                "random",
                "--steps",
                "10",
                "--out",
                str(root / "run"),
                "--set",
                "progress=false",
                "--set",
                "eval_episodes=1",
                "--set",
                "checkpoint_every=5",
            ]
        )
        == 0
    )
    ann = '{"format": "teachbot-hitl-annotations/1", "readings_cm": [[10, 20, 30, 40], [5, 6, 7, 8]], '
    (root / "walk.json").write_text(ann + '"labels": [null, "forward"], "annotator": "", "meta": {}}')
    ds = root / "ds"
    (ds / "ep0").mkdir(parents=True)
    (ds / "dataset.json").write_text('{"format": "teachbot-dataset/1", "episodes": ["ep0"]}')
    (ds / "ep0" / "meta.json").write_text('{"status": "ok", "fps": 10}')
    return root


@pytest.fixture
def sandbox(pristine, tmp_path, monkeypatch):
    """``fresh()`` gives each example its own copy of the inputs and a user's folder beside it."""
    old = signal.signal(signal.SIGALRM, _on_alarm)
    n = [0]

    def fresh() -> tuple[Path, Path]:
        n[0] += 1
        base = tmp_path / f"ex{n[0]}"
        work, user = base / "work", base / "user"
        shutil.copytree(pristine, work, symlinks=True)
        user.mkdir()
        (user / "notes.txt").write_text("a user's file")
        (user / "learning_curve.png").write_bytes(b"a user's picture")
        monkeypatch.chdir(work)
        return work, user

    yield fresh
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)


def _value(draw, action: argparse.Action, work: Path) -> str:
    if action.choices and draw(st.booleans()):
        return str(draw(st.sampled_from(list(action.choices))))
    files = ["run", "walk.json", "ds", "nope", "run/config.json", "ds/ep0/meta.json"]
    return draw(st.sampled_from(HOSTILE + files + [draw(st.text(max_size=12))]))


@st.composite
def command_lines(draw, work: Path) -> list[str]:
    path = draw(st.sampled_from(sorted(COMMANDS)))
    parser = COMMANDS[path]
    argv = list(path)
    actions = [a for a in parser._actions if not isinstance(a, argparse._HelpAction)]
    for a in actions:
        if not a.option_strings:  # positionals: usually present, a file or a hostile value
            if draw(st.integers(0, 9)) > 0:
                argv.append(_value(draw, a, work))
        elif draw(st.integers(0, 3)) == 0:
            argv.append(a.option_strings[-1])
            if a.nargs != 0:
                argv.append(_value(draw, a, work))
    if draw(st.integers(0, 9)) == 0:
        argv.append(draw(st.sampled_from(["--stepz", "--step", "--out=", "-x"])))
    return argv


def _check(argv: list[str], work: Path, user: Path, capsys) -> None:
    before_user, before_work = digest(user), digest(work)
    served = any(tuple(argv[: len(k)]) == k for k in SERVE)
    if served:
        # accepted by the parser: never started here (it would serve or drive a robot); a refusal
        # must still be one line naming the value
        try:
            build_parser().parse_args(argv)
            return
        except SystemExit as e:
            rc = e.code
    else:
        signal.alarm(ALARM_S)
        try:
            rc = main(argv)
        except Alarm:
            return  # accepted and running: not a refusal
        except SystemExit as e:  # a command may exit with a code itself
            rc = e.code
        finally:
            signal.alarm(0)
    err = capsys.readouterr().err
    assert "Traceback" not in err, f"{argv}: {err[-2000:]}"
    assert isinstance(rc, int), (argv, rc)
    assert digest(user) == before_user, f"{argv} changed a file outside the sandbox"
    if rc == 2:
        lines = [x for x in err.strip().splitlines() if x.strip() and not x.startswith(" ") and "%|" not in x]
        last = lines[-1] if lines else ""
        assert "error" in last, f"{argv}: {err[-500:]}"
        shown = [a for a in argv[len(argv) and 1 :] if a.strip()] + [a.split("=", 1)[0] for a in argv]
        assert any(a[:40] in last for a in shown if len(a) > 0) or "required" in last or "expected" in last, (
            f"{argv}: the refusal names none of its values: {last}"
        )
        after = digest(work)
        changed = [k for k in before_work if after.get(k) != before_work[k]]
        assert not changed, f"{argv} was refused but changed {changed}"


@PROFILE
@given(data=st.data())
def test_fuzzed_command_lines(data, sandbox, capsys):
    work, user = sandbox()
    argv = data.draw(command_lines(work))
    _check(argv, work, user, capsys)


DAMAGES = ["truncate", "garbage", "delete", "link-out", "empty-json", "list-json", "nan-json"]
RUN_FILES = [
    "config.json",
    "run.json",
    "buffer.npz",
    "checkpoints/last.pt",
    "checkpoints/snapshot.json",
    "episodes.csv",
    "plots",
    "tb",
]


def _damage(target: Path, how: str, user: Path, rnd: bytes) -> None:
    if not target.parent.is_dir() or target.parent.is_symlink():
        return  # its folder is already gone (an earlier damage)
    if how == "delete":
        shutil.rmtree(target) if target.is_dir() and not target.is_symlink() else target.unlink(
            missing_ok=True
        )
        return
    if target.is_dir() and not target.is_symlink():
        shutil.rmtree(target)
    if how == "link-out":
        target.unlink(missing_ok=True)
        target.symlink_to(user / "learning_curve.png" if "." in target.name else user)
        return
    data = target.read_bytes() if target.is_file() else b""
    target.write_bytes(
        {
            "truncate": data[: len(data) // 3],
            "garbage": rnd,
            "empty-json": b"{}",
            "list-json": b"[1, 2]",
            "nan-json": b'{"format": NaN, "step": NaN, "env": 5, "labels": [NaN]}',
        }[how]
    )


@PROFILE
@given(
    what=st.sampled_from(["run", "annotations", "dataset"]),
    damages=st.lists(st.tuples(st.integers(0, 100), st.sampled_from(DAMAGES)), min_size=1, max_size=3),
    rnd=st.binary(max_size=64),
    cmd=st.integers(0, 3),
)
def test_damaged_inputs(what, damages, rnd, cmd, sandbox, capsys):
    work, user = sandbox()
    if what == "run":
        for i, how in damages:
            _damage(work / "run" / RUN_FILES[i % len(RUN_FILES)], how, user, rnd)
        argv = [
            ["train", "--resume", "run", "--steps", "20"],
            ["eval", "run", "--episodes", "1"],
            ["report", "run"],
            [
                "train",
                "--env",
                "point-reach",
                "--agent",
                "random",
                "--steps",
                "5",
                "--out",
                "run",
                "--force",
                "--set",
                "progress=false",
                "--set",
                "eval_episodes=1",
            ],
        ][cmd]
    elif what == "annotations":
        for _, how in damages:
            _damage(work / "walk.json", how, user, rnd)
        argv = [
            ["annotate", "show", "walk.json"],
            ["annotate", "label", "walk.json", "--rule"],
            ["annotate", "label", "walk.json", "--expr", "'forward'"],
            ["annotate", "show", "walk.json"],
        ][cmd]
    else:
        for i, how in damages:
            _damage(work / "ds" / ["dataset.json", "ep0/meta.json", "ep0"][i % 3], how, user, rnd)
        argv = [["dataset", "to-lerobot", "ds", "lr"], ["dataset", "show-lerobot", "ds"]][cmd % 2]
    _check(argv, work, user, capsys)
