"""Every ``teachbot …`` example of README.md, docs/**/*.md and ``--help`` is RUN.

``test_doc_examples.py`` parses and resolves each example; this file executes them. Each doc's
examples (fenced code blocks and inline prose examples, as that file extracts them) run in doc
order in a fresh working directory holding only ``configs/`` (the repository root as a user has
it), so a ``train`` followed by ``eval runs/…`` runs as a sequence, and a documented sequence
whose outputs collide fails (an explicit ``--out`` an earlier example filled; default folders are
numbered by the CLI). Each command is the documented one with the budget rewritten by
:data:`SMOKE` (one table, one rule per command family) and nothing else changed, so a renamed
flag, field, config file or default output folder in the docs fails here.

Servers (``robot serve-fake``, ``rover serve-fake``, …) start in the background as the docs'
``&`` or "serving on" says, on a free port / their own pty; the later commands of that doc are
pointed at them (``127.0.0.1:8765`` -> the port it bound, ``/dev/pts/N`` -> its pty). What CI
cannot run (a real serial device, a Ray cluster address, a placeholder) is in :data:`NOT_RUN`
with the reason, and the test checks that list is exact: an example neither run nor listed,
or a listed one no doc holds any more, fails.
"""

from __future__ import annotations

import io
import os
import re
import select
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_doc_examples import ROOT, _argv, _help_examples, doc_commands, doc_files, inline_commands, page

from teachbot.cli import build_parser, main

DOCS = doc_files()

# Examples that are not run, (file, command as written) -> why. Must match the docs exactly.
NOT_RUN: dict[tuple[str, str], str] = {
    ("README.md", "teachbot robot serve-dynamixel --port /dev/ttyUSB0"): "a real U2D2 serial port "
    "(the --fake-bus variant in docs/hardware/openmanipulator-x.md runs)",
    (
        "docs/hardware/openmanipulator-x.md",
        "teachbot robot serve-dynamixel --port /dev/ttyUSB0 [--baud 1000000] [--ids 11,12,13,14] "
        "[--calibration my_arm.json] [--token T] [--http-port 8765] [--watchdog 1.0]",
    ): "a real U2D2 serial port",
    ("docs/hardware/openmanipulator-x.md", "teachbot robot serve-dynamixel --port /dev/ttyUSB0"): (
        "a real U2D2 serial port"
    ),
    ("docs/hardware/rover.md", "teachbot rover ping /dev/ttyACM0"): "a real rover on a USB serial port",
    (
        "docs/hardware/rover.md",
        "teachbot train --env arena --agent hitl --set env.robot=serial:/dev/ttyACM0",
    ): ("a real rover on a USB serial port (the /dev/pts/N variant above it runs on the fake rover)"),
    ("docs/hardware/openmanipulator-x.md", "teachbot robot serve-dynamixel"): "a heading naming the "
    "command (the real arm needs --port; the --fake-bus example below it runs)",
    ("docs/reference/cli.md", "teachbot experiment her-reach --seeds 20 --address $HEAD_IP:6379"): (
        "a multi-node Ray cluster (tests/cluster runs --address on a loopback `ray start --head`)"
    ),
}

# Examples that are broken in a doc this test does not own: each must FAIL here (an entry that
# starts to pass fails the test: remove it), and the doc's sequence goes on after it.
BROKEN: dict[tuple[str, str], str] = {}

# The smoke budget, one rule per command family (the first tokens of the command):
#   flags: value given to the flag (replaced where the example has it, else added; a number is
#          only ever lowered: min(documented, smoke));
#   sets:  the same for `--set KEY=VALUE` keys (trainer/experiment budget keys);
#   switches: flags added (experiments' --quick).
# Nothing else of an example is changed.
SMOKE: dict[tuple[str, ...], dict[str, dict[str, str] | tuple[str, ...]]] = {
    ("train",): {
        "flags": {"--steps": "100"},
        "sets": {"eval_every": "0", "eval_episodes": "1", "checkpoint_every": "50"},
    },
    ("eval",): {"flags": {"--episodes": "2"}},
    ("experiment",): {"flags": {"--seeds": "1", "--workers": "1"}, "switches": ("--quick",)},
    ("deploy",): {"flags": {"--episodes": "1"}},
    ("record",): {"flags": {"--episodes": "1", "--steps": "10"}},
    ("sweep",): {"flags": {"--steps": "100", "--workers": "1"}},
    ("annotate", "walk"): {"flags": {"--steps": "30"}},
    ("perception", "make-demos"): {"flags": {"--n": "4", "--frames": "40"}},  # teach needs >= 34
    ("perception", "train"): {"flags": {"--holdout": "1"}, "sets": {"steps": "20"}},
    ("perception", "score"): {"flags": {"--poses": "20"}},
    ("perception", "pretrain"): {"sets": {"steps": "20", "poses": "12"}},
    ("teach",): {
        "flags": {"--steps": "100", "--eval-episodes": "1", "--holdout": "1"},
        "sets": {"steps": "20"},
    },
}
# Per agent (train): planners cost seconds per action at the documented sizes.
SMOKE_AGENT_SETS = {
    "pets": {
        "agent.population": "20",
        "agent.particles": "5",
        "agent.horizon": "5",
        "agent.elites": "4",
        "agent.iterations": "1",
        "agent.max_train_steps": "5",
        "env.max_episode_steps": "20",
    },
    # the action models are trained on exploration data first (3,000 transitions: most of a run)
    "ebnn": {"agent.models_examples": "300"},
    "qlambda": {"agent.models_examples": "300"},
}
# Experiment options that are budgets (only lowered where an example sets them).
SMOKE_EXPERIMENT_SETS = {"steps": "200", "goals": "3", "epochs": "1", "episodes": "2", "n_batches": "2"}
SMOKE_EXPERIMENT_SETS |= {"pets_steps": "100", "ddpg_steps": "200", "max_steps": "50"}
# Budget options added per experiment where --quick alone takes over ~10 s. her-reach's --quick
# (3 epochs of 4-8 episodes) is larger than these options (which win over it), so --quick is not
# added there (an example's own --quick stays).
SMOKE_EXPERIMENT_ADD = {
    "her-reach": {
        "epochs": "1",
        "episodes": "1",
        "sphere_factor": "1",
        "n_batches": "2",
        "eval_episodes": "1",
    },
    "idk-grid20": {"epochs": "4"},
    **{  # the six EBNN experiments: action models, training episodes and tests, below --quick's
        f"ebnn-{x}": {"max_episodes": "4", "model_examples": "300", "test_episodes": "4"}
        for x in ("static", "obstacles", "moving", "lifelong", "transfer", "attention")
    },
    "idk-grid10": {"epochs": "4"},
    "idk-undecidable": {"epochs": "4"},
    "pets-step-response": {"iterations": "1,2"},  # PETS iterations = episodes (1..50); --quick keeps them
}
NO_QUICK = {"her-reach"}

# Long-running servers: started in the background, ready when they print this (group 1: url/pty).
SERVERS = {
    ("robot", "serve-fake"): (r"fake arm: serving on (http://\S+)", "--port"),
    ("robot", "serve-dynamixel"): (r"dynamixel arm: serving on (http://\S+)", "--http-port"),
    ("rover", "serve-fake"): (r"fake rover serving on (/dev/pts/\d+)", None),
    ("rover", "serve-firmware"): (r"serving on (/dev/pts/\d+)", None),
    ("panel",): (r"teachbot panel: open (http://\S+)", "--port"),
}
# Interactive commands read these answers from stdin (label 2, undo 1, take the suggestion, quit).
STDIN = {("annotate", "label"): "f\nb\nu\n\nq\n"}


def doc_sequence(f: Path) -> list[tuple[str, str]]:
    """(file:line, command) of one doc, code-block and inline examples merged in line order."""
    inline = [c for c in inline_commands()[0] if c[0].split(":")[0] == page(f)]
    block = [c for c in doc_commands() if c[0].split(":")[0] == page(f)]
    return sorted(block + inline, key=lambda c: int(c[0].split(":")[1]))


def _family(argv: list[str], table: dict) -> tuple[str, ...] | None:
    return next((k for k in table if tuple(argv[: len(k)]) == k), None)


def _lower(doc: str, smoke: str) -> str:
    try:
        return str(min(float(doc), float(smoke))).removesuffix(".0")
    except ValueError:
        return smoke


def _set_flag(argv: list[str], flag: str, value: str) -> None:
    if flag in argv:
        i = argv.index(flag) + 1
        argv[i] = _lower(argv[i], value)
    else:
        argv += [flag, value]


def _set_key(argv: list[str], key: str, value: str, opt: str = "--set") -> None:
    for i, a in enumerate(argv[:-1]):
        if a == opt and argv[i + 1].split("=", 1)[0] == key:
            argv[i + 1] = f"{key}={_lower(argv[i + 1].split('=', 1)[1], value)}"
            return
    argv += [opt, f"{key}={value}"]


def _agent(argv: list[str]) -> str | None:
    if "--agent" in argv:
        return argv[argv.index("--agent") + 1]
    if "--config" in argv:
        from teachbot.config import load_file

        return load_file(argv[argv.index("--config") + 1]).get("run", {}).get("agent")
    return None


def _lower_learning_starts(argv: list[str], agent: str) -> None:
    """learning_starts at most 50 (so the smoke run learns), where the agent's own default is higher."""
    from teachbot.config import load_file
    from teachbot.registry import get
    from teachbot.train import TrainConfig

    start = {"learning_starts": TrainConfig().learning_starts, **get("agent", agent).factory.trainer_defaults}
    if "--config" in argv:
        start |= load_file(argv[argv.index("--config") + 1]).get("trainer", {})
    if any(a.startswith("learning_starts=") for a in argv) or int(start["learning_starts"]) > 50:
        _set_key(argv, "learning_starts", "50")


def smoke(argv: list[str]) -> list[str]:
    """The example with its budget cut by :data:`SMOKE`; every other argument as documented."""
    argv = list(argv)
    fam = _family(argv, SMOKE)
    if fam is None or (fam == ("train",) and "--resume" in argv):
        return argv  # --resume continues the run as it was configured (here: with a smoke budget)
    rule = SMOKE[fam]
    for flag, v in dict(rule.get("flags", {})).items():
        _set_flag(argv, flag, v)
    for sw in rule.get("switches", ()):
        if sw not in argv and not (fam == ("experiment",) and argv[1] in NO_QUICK):
            argv.append(sw)
    for k, v in dict(rule.get("sets", {})).items():
        _set_key(argv, k, v)
    if fam == ("teach",) and "--learner" in argv and argv[argv.index("--learner") + 1].startswith("pets"):
        for k, v in SMOKE_AGENT_SETS["pets"].items():  # the planner's budget, as for train
            if k.startswith("agent."):
                _set_key(argv, k, v, opt="--learner-set")
    if fam == ("train",):
        agent = _agent(argv) or ""
        for k, v in SMOKE_AGENT_SETS.get(agent, {}).items():
            _set_key(argv, k, v)
        if agent:
            _lower_learning_starts(argv, agent)
    if fam == ("experiment",):
        for k, v in SMOKE_EXPERIMENT_SETS.items():
            if any(a.startswith(f"{k}=") for a in argv):
                _set_key(argv, k, v)
        for k, v in SMOKE_EXPERIMENT_ADD.get(argv[1], {}).items():
            _set_key(argv, k, v)
    return argv


class Servers:
    """The background servers of one doc; a new one of a kind replaces the running one."""

    def __init__(self) -> None:
        self.procs: dict[tuple[str, ...], tuple[subprocess.Popen, str]] = {}
        self.subst: dict[str, str] = {}  # documented address -> the running server's

    def start(self, kind: tuple[str, ...], argv: list[str], where: str) -> None:
        self.stop(kind)
        pattern, port_flag = SERVERS[kind]
        argv = list(argv)
        doc_port = None
        if port_flag:  # a free port: CI runs other servers; later commands are pointed at it
            default_port = "8770" if kind == ("panel",) else "8765"  # the panel's own default port
            doc_port = argv[argv.index(port_flag) + 1] if port_flag in argv else default_port
            _set_flag(argv, port_flag, "0")
        p = subprocess.Popen(
            [sys.executable, "-m", "teachbot.cli", *argv],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,
        )
        assert p.stdout is not None
        text, t0 = "", time.monotonic()
        while not (m := re.search(pattern, text)):
            if p.poll() is not None or time.monotonic() - t0 > 120:
                p.kill()
                pytest.fail(f"{where}: server `{' '.join(argv)}` did not start:\n{text}{p.stdout.read()}")
            if select.select([p.stdout], [], [], 0.5)[0]:
                text += p.stdout.readline()
        self.procs[kind] = (p, text)
        got = m.group(1)
        if doc_port is not None:
            self.subst[f"127.0.0.1:{doc_port}"] = got.split("//", 1)[1]
        else:
            self.subst["/dev/pts/N"] = got

    def point(self, argv: list[str]) -> list[str]:
        out = []
        for a in argv:
            for doc, real in self.subst.items():
                a = a.replace(doc, real)
            out.append(a)
        return out

    def stop(self, kind: tuple[str, ...]) -> None:
        if kind not in self.procs:
            return
        p, _ = self.procs.pop(kind)
        os.killpg(p.pid, signal.SIGTERM)
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
            pytest.fail(f"server {' '.join(kind)} ignored SIGTERM for 20 s")

    def stop_all(self) -> None:
        for kind in list(self.procs):
            self.stop(kind)


def _workdir(tmp_path: Path) -> Path:
    shutil.copytree(ROOT / "configs", tmp_path / "configs")
    return tmp_path


def run_sequence(examples: list[tuple[str, str]], tmp_path: Path, monkeypatch, capsys) -> int:
    """Run the examples in order in ``tmp_path``; each must exit 0. Returns how many ran."""
    monkeypatch.chdir(_workdir(tmp_path))
    servers, ran, done = Servers(), 0, set()
    try:
        for where, cmd in examples:
            key = (where.split(":")[0], cmd)
            if key in NOT_RUN:
                continue
            argv = servers.point(smoke(_argv(cmd)))
            try:
                same = repr(sorted(vars(build_parser().parse_args(argv)).items()))
            except SystemExit:  # --help: runs below
                same = repr(argv)
            if same in done and argv[0] == "experiment" and "--out" not in argv:
                # the same experiment again (idk.md names idk-grid20 3x) into a numbered default
                # output; anything else runs again (an explicit or fixed output collides there)
                ran += 1
                continue
            done.add(same)
            kind = _family(argv, SERVERS)
            if kind is not None:
                servers.start(kind, argv, where)
                ran += 1
                continue
            fam = _family(argv, STDIN)
            monkeypatch.setattr(sys, "stdin", io.StringIO(STDIN[fam] if fam else ""))
            t0 = time.monotonic()
            try:
                rc = main(argv)
            except SystemExit as e:  # --help
                rc = int(e.code or 0)
            out, err = capsys.readouterr()
            took = time.monotonic() - t0
            if os.environ.get("TEACHBOT_DOC_TIMES"):  # per-example wall times, for sizing the budget
                with capsys.disabled():
                    print(f"\n  {took:6.1f} s  {where}  teachbot {' '.join(argv)}", end="")
            if key in BROKEN:
                assert rc != 0, f"{where}: `{cmd}` now works: remove it from BROKEN"
                ran += 1
                continue
            assert rc == 0, f"{where}: `{cmd}` ran as `teachbot {' '.join(argv)}`: exit {rc}\n{out}\n{err}"
            ran += 1
    finally:
        servers.stop_all()
    return ran


@pytest.mark.slow
@pytest.mark.parametrize("doc", DOCS, ids=[page(f) for f in DOCS])
def test_doc_examples_run(doc, tmp_path, monkeypatch, capsys):
    seq = doc_sequence(doc)
    ran = run_sequence(seq, tmp_path, monkeypatch, capsys)
    skipped = sum((page(doc), c) in NOT_RUN for _, c in seq)
    assert ran + skipped == len(seq)


@pytest.mark.slow
def test_help_examples_run(tmp_path, monkeypatch, capsys):
    exs = [(f"--help:{i}", c) for i, c in enumerate(_help_examples(), 1)]
    assert len(exs) >= 3
    assert run_sequence(exs, tmp_path, monkeypatch, capsys) == len(exs)


def test_not_run_list_is_exact():
    """Every listed example is in a doc (none stale), and each one has a reason."""
    documented = {(w.split(":")[0], c) for f in DOCS for w, c in doc_sequence(f)}
    stale = (set(NOT_RUN) | set(BROKEN)) - documented
    assert not stale, f"NOT_RUN/BROKEN name examples no doc holds: {stale}"
    assert all(len(r) > 10 for r in [*NOT_RUN.values(), *BROKEN.values()])


def test_smoke_rewrites_only_the_budget():
    argv = _argv("teachbot train --env arm-reach --agent ddpg --set her_strategy=future --steps 15000")
    assert smoke(argv) == [
        *["train", "--env", "arm-reach", "--agent", "ddpg", "--set", "her_strategy=future", "--steps", "100"],
        *["--set", "eval_every=0", "--set", "eval_episodes=1", "--set", "checkpoint_every=50"],
        *["--set", "learning_starts=50"],
    ]
    assert smoke(["train", "--env", "arena", "--agent", "hitl", "--steps", "50"])[5:7] == ["--steps", "50"]
    assert smoke(["train", "--resume", "runs/p"]) == ["train", "--resume", "runs/p"]
    exp = smoke(_argv("teachbot experiment sim2real --seeds 3 --workers 2 --set steps=30000 --set goals=20"))
    assert exp == ["experiment", "sim2real", "--seeds", "1", "--workers", "1", "--set", "steps=200"] + [
        "--set",
        "goals=3",
        "--quick",
    ]


def test_found_by_running_the_docs(tmp_path, monkeypatch, capsys):
    """hitl.md's serial block walked into the sim block's labelled walk.json (it was overwritten,
    labels lost) and then trained on the unlabelled file (a ValueError traceback)."""
    monkeypatch.chdir(tmp_path)
    assert main(["annotate", "walk", "--out", "walk.json", "--steps", "5"]) == 0
    before = Path("walk.json").read_text()
    assert main(["annotate", "walk", "--out", "walk.json", "--steps", "5", "--seed", "1"]) == 2
    assert "walk.json exists" in capsys.readouterr().err and Path("walk.json").read_text() == before
    argv = [
        "train",
        "--env",
        "arena",
        "--agent",
        "hitl",
        "--steps",
        "5",
        "--set",
        "agent.annotations=walk.json",
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "agent.annotations=walk.json: no labelled readings" in err and "Traceback" not in err


@pytest.mark.parametrize(
    ("seq", "why"),
    [
        (["teachbot eval runs/nope --episodes 3"], "exit 2"),  # a run no example made
        (["teachbot train --env point-reach --agent ddpg --stepz 5"], "exit 2"),  # a renamed flag
        (["teachbot train --env point-reach --agent ddpg --steps 5 --set eval_everyy=1"], "exit 2"),
        (["teachbot train --env point-reach --agent ddpg --steps 5 --out runs/a"] * 2, "exit 2"),  # collision
    ],
    ids=["missing-run", "renamed-flag", "unknown-key", "out-collision"],
)
def test_a_broken_sequence_fails(seq, why, tmp_path, monkeypatch, capsys):
    """Negative controls: the runner fails on what a stale doc would hold."""
    with pytest.raises(AssertionError, match=why):
        run_sequence([(f"x.md:{i}", c) for i, c in enumerate(seq, 1)], tmp_path, monkeypatch, capsys)
