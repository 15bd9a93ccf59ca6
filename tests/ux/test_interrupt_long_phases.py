"""Issue 20 (6): the long perception phases stop on the FIRST Ctrl-C / SIGTERM and say truly what
was saved (exit 130), run as a user runs them: ``teachbot`` in a subprocess, signalled mid-phase.

* ``perception make-demos``: the first SIGINT finishes the present video, then writes the goal image
  and a ``demos.json`` that lists exactly the videos on disk;
* ``perception pretrain``: SIGINT while rendering, SIGTERM while training: no weights file appears
  (the final write is atomic), and the pose cache is reported as not written / complete.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

TEACHBOT = [sys.executable, "-m", "teachbot.cli"]


def _start(args: list[str]) -> subprocess.Popen:
    env = {**os.environ, "MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa", "TEACHBOT_DEVICE": "cpu"}
    env["PYTHONFAULTHANDLER"] = "1"  # a child that hangs is sent SIGABRT: its threads' stacks go to stderr
    return subprocess.Popen(
        [*TEACHBOT, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
    )


def _wait_for(path: Path, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    t0 = time.monotonic()
    while not path.exists():
        assert proc.poll() is None, f"exited early: {proc.communicate()}"
        assert time.monotonic() - t0 < timeout, f"{path} not written in {timeout} s"
        time.sleep(0.05)


def _stop(proc: subprocess.Popen, sig: int, within: float = 30.0) -> tuple[int, str, str]:
    proc.send_signal(sig)
    try:
        out, err = proc.communicate(timeout=within)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        pytest.fail(f"still running {within} s after the first {signal.Signals(sig).name}")
    return proc.returncode, out, err


def test_make_demos_first_ctrl_c_keeps_finished_videos_with_their_index(tmp_path):
    out = tmp_path / "demos"
    n = 200  # far more than can finish before the signal
    p = _start(
        ["perception", "make-demos", "--out", str(out), "--n", str(n), "--frames", "20"]
        + ["--size", "32", "--no-progress"]
    )
    _wait_for(out / "demo_001.mp4", p)
    rc, _, err = _stop(p, signal.SIGINT)
    assert rc == 130, err
    info = json.loads((out / "demos.json").read_text())
    k = len(info["videos"])
    assert info["interrupted"] is True and 2 <= k < n
    assert f"interrupted (SIGINT) after {k} of {n} demos" in err and "demos.json" in err
    assert "last checkpoint saved" not in err
    on_disk = sorted(f.name for f in out.glob("demo_*.mp4"))
    assert on_disk == info["videos"] == [f"demo_{i:03d}.mp4" for i in range(k)]
    assert len(info["starts"]) == len(info["final_error_m"]) == k
    assert (out / "goal.png").is_file() and (out / "goal.json").is_file()


def test_complete_demos_removes_only_the_truncated_video(tmp_path, capsys):
    """The second-Ctrl-C path: which videos are complete is read back from the files themselves."""
    from teachbot.commands.perception import _complete_demos
    from teachbot.perception.video import write_video

    t0 = time.time() - 1
    frames = np.zeros((12, 16, 16, 3), np.uint8)
    write_video(tmp_path / "demo_000.mp4", frames)
    write_video(tmp_path / "demo_001.mp4", frames[:5])  # the one being written when stopped
    write_video(tmp_path / "demo_mine.mp4", frames[:3])  # the user's, not a name this run writes
    assert _complete_demos(tmp_path, ".mp4", 12, t0, 3) == ["demo_000.mp4"]
    assert (tmp_path / "demo_mine.mp4").exists()
    assert not (tmp_path / "demo_001.mp4").exists() and "5 of 12 frames" in capsys.readouterr().err
    assert _complete_demos(tmp_path, ".mp4", 12, time.time() + 10, 3) == []  # older files: not this run's
    assert (tmp_path / "demo_000.mp4").exists()


class _Stderr:
    """Collects a child's stderr in a thread (its progress bars mark which phase it is in)."""

    def __init__(self, proc: subprocess.Popen):
        self.text = ""
        self._t = threading.Thread(target=self._read, args=(proc,), daemon=True)
        self._t.start()

    def _read(self, proc: subprocess.Popen) -> None:
        assert proc.stderr is not None
        for chunk in iter(lambda: proc.stderr.read(1), ""):
            self.text += chunk

    def wait_for(self, marker: str, proc: subprocess.Popen, timeout: float = 120.0) -> None:
        t0 = time.monotonic()
        while marker not in self.text:
            assert proc.poll() is None, f"exited early: {self.text[-2000:]}"
            assert time.monotonic() - t0 < timeout, f"{marker!r} not seen in {timeout} s"
            time.sleep(0.05)

    def rest(self) -> str:
        self._t.join(timeout=10)
        return self.text


@pytest.mark.parametrize(
    ("sig", "phase"),
    [(signal.SIGINT, "rendering poses"), (signal.SIGTERM, "pretraining keypoints")],
    ids=["sigint-rendering", "sigterm-training"],
)
def test_pretrain_first_signal_stops_and_writes_no_weights(tmp_path, sig, phase):
    out, cache = tmp_path / "w" / "kp.safetensors", tmp_path / "poses.npz"
    poses = 2000 if phase == "rendering poses" else 12  # rendering: minutes; training: 10^6 steps
    p = _start(
        ["perception", "pretrain", "--out", str(out), "--cache", str(cache)]
        + ["--set", f"poses={poses}", "--set", "steps=1000000"]  # size 64: the net is built for it
    )
    err_reader = _Stderr(p)
    err_reader.wait_for(phase, p)  # the phase's progress bar is up
    time.sleep(0.5)
    p.send_signal(sig)
    try:
        p.wait(timeout=30)
    except subprocess.TimeoutExpired:
        p.send_signal(signal.SIGABRT)  # faulthandler: where it is stuck
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
        pytest.fail(
            f"still running 30 s after the first {signal.Signals(sig).name}:\n{err_reader.rest()[-6000:]}"
        )
    err = err_reader.rest()
    assert p.returncode == 130, err[-2000:]
    assert f"no weights written ({out} is unchanged)" in err
    assert not out.exists() and (not out.parent.exists() or not list(out.parent.iterdir()))
    if phase == "rendering poses":
        assert f"pose cache {cache}: not written" in err and not cache.exists()
    else:
        assert f"pose cache {cache}: complete ({poses} poses)" in err and cache.is_file()
    assert "last checkpoint saved" not in err


def test_perception_train_interrupt_says_no_model_was_written(tmp_path, monkeypatch, capsys):
    """``perception train`` writes its model last (atomically): a Ctrl-C before that leaves none."""
    from teachbot.cli import main
    from teachbot.perception import pipeline

    def interrupted(*a, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(pipeline, "train_from_videos", interrupted)
    videos = tmp_path / "videos"
    videos.mkdir()
    (videos / "demo.mp4").write_bytes(b"")  # the up-front check needs a video file there; training is faked
    model = tmp_path / "m.pt"
    assert main(["perception", "train", "--videos", str(videos), "--out", str(model)]) == 130
    err = capsys.readouterr().err
    assert f"no model written ({model} is unchanged)" in err and not model.exists()


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")  # the swallowed raise
def test_a_signal_whose_raise_a_finalizer_swallowed_still_stops():
    """A first Ctrl-C that lands inside a ``__del__`` (a GL context's, run by the garbage collector
    during rendering) raises there, and Python prints "Exception ignored" and goes on: pre-training
    once rendered every pose and trained on after a Ctrl-C. The loops' raise_if_signalled() stops."""
    from teachbot.interrupt import interrupt_now, raise_if_signalled

    class Finalized:
        def __del__(self) -> None:
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(10_000):  # the handler runs here, inside __del__: its raise is ignored
                pass

    before = signal.getsignal(signal.SIGINT)  # default_int_handler; SIG_IGN in an xdist worker
    with interrupt_now():
        Finalized()  # collected at once; the KeyboardInterrupt dies in its __del__
        with pytest.raises(KeyboardInterrupt, match="SIGINT received"):
            raise_if_signalled()
    raise_if_signalled()  # outside the context: nothing pending, no raise
    assert signal.getsignal(signal.SIGINT) == before  # the earlier handler is back
