"""`teachbot train` killed with kill -9 halfway and resumed continues exactly where it stopped."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from teachbot.io import CheckpointError, load_torch

# random: fast, many checkpoints; ddpg: a learning agent, so weights, optimiser state, observation
# normaliser and noise RNG must all come back for the resumed run to equal the uninterrupted one.
CASES = {
    "random": (6000, ["--agent", "random", "--set", "checkpoint_every=400", "--set", "eval_every=2000"]),
    "ddpg": (
        1500,
        [
            "--agent",
            "ddpg",
            "--set",
            "checkpoint_every=200",
            "--set",
            "eval_every=500",
            "--set",
            "learning_starts=300",
            "--set",
            "batch_size=64",
        ],
    ),
}


def _args(case: str) -> tuple[int, list[str]]:
    steps, extra = CASES[case]
    common = ["--env", "point-reach", "--steps", str(steps), "--seed", "3", "--set", "eval_episodes=3"]
    return steps, [*common, "--set", "progress=false", *extra]


def _train(*args: str, **kw) -> subprocess.Popen:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(
        [sys.executable, "-m", "teachbot.cli", "train", *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("case", sorted(CASES))
def test_kill_9_then_resume_continues_without_lost_or_duplicated_rows(tmp_path, case):
    steps_total, args = _args(case)
    # an uninterrupted reference run with the same seed
    ref = tmp_path / "ref"
    p = _train(*args, "--out", str(ref))
    assert p.wait(timeout=900) == 0, p.stderr.read()

    run = tmp_path / "run"
    p = _train(*args, "--out", str(run))
    ck = run / "checkpoints" / "last.pt"
    deadline = time.time() + 900
    killed_at = None
    while time.time() < deadline:  # wait until it is past halfway with a checkpoint on disk
        if ck.exists() and (run / "episodes.csv").exists():
            rows = _rows(run / "episodes.csv")
            if rows and int(rows[-1]["step"]) > steps_total // 2:
                os.kill(p.pid, signal.SIGKILL)
                killed_at = int(rows[-1]["step"])
                break
        time.sleep(0.002)
    p.wait(timeout=30)
    assert killed_at is not None and killed_at < steps_total, "the run finished before it could be killed"
    ck_step = load_torch(ck)["trainer"]["step"]
    assert 0 < ck_step <= killed_at

    r = _train("--resume", str(run))
    out, err = r.communicate(timeout=900)
    assert r.returncode == 0, err
    assert f"resuming {run} at step {ck_step}" in out

    rows, ref_rows = _rows(run / "episodes.csv"), _rows(ref / "episodes.csv")
    steps = [int(x["step"]) for x in rows]
    assert steps == sorted(set(steps)), "duplicated or out-of-order rows"
    assert [int(x["episode"]) for x in rows] == list(range(1, len(rows) + 1)), "missing episodes"
    assert steps[-1] == steps_total
    # same seed, restored RNG states: the resumed run is the uninterrupted run
    assert rows == ref_rows  # every column: returns, successes and (ddpg) losses
    evals = [int(x["step"]) for x in _rows(run / "eval.csv")]
    assert evals == [int(x["step"]) for x in _rows(ref / "eval.csv")]

    with np.load(run / "buffer.npz") as z, np.load(ref / "buffer.npz") as zr:
        assert int(z["meta"][2]) == steps_total  # every transition kept
        np.testing.assert_array_equal(z["action"], zr["action"])
        np.testing.assert_array_equal(z["obs/observation"], zr["obs/observation"])
    assert (run / "report.md").exists() and (run / "plots" / "learning_curve.png").exists()


def test_corrupt_checkpoint_is_a_clear_error(tmp_path):
    bad = tmp_path / "last.pt"
    bad.write_bytes(b"not a checkpoint at all")
    try:
        load_torch(bad)
    except CheckpointError as e:
        assert str(bad) in str(e)
    else:
        raise AssertionError("corrupt checkpoint loaded")
    run = tmp_path / "run"
    p = _train(
        "--env",
        "point-reach",
        "--agent",
        "random",
        "--steps",
        "100",
        "--out",
        str(run),
        "--set",
        "progress=false",
    )
    assert p.wait(timeout=120) == 0
    ck = run / "checkpoints" / "last.pt"
    ck.write_bytes(ck.read_bytes()[: len(ck.read_bytes()) // 2])  # torn file
    r = _train("--resume", str(run))
    _, err = r.communicate(timeout=120)
    assert r.returncode == 2 and "corrupt" in err and "last.pt" in err


def test_checkpoint_never_runs_code(tmp_path):
    import pickle

    class Evil:
        def __reduce__(self):
            return (os.system, (f"touch {tmp_path / 'pwned'}",))

    path = tmp_path / "evil.pt"
    path.write_bytes(pickle.dumps({"agent": Evil()}))
    try:
        load_torch(path)
    except CheckpointError:
        pass
    assert not (tmp_path / "pwned").exists()
