"""The buffer-less camera returns the newest frame, not a queued one, when the reader falls behind."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest

from teachbot.robots.base import RobotError, RobotTimeout
from teachbot.robots.camera import BufferlessCamera, RenderCamera, VideoFileCamera, open_camera


def _counter_frames():
    """A render function whose frame i has every pixel = i % 256 and which records i."""
    n = {"i": -1}
    lock = threading.Lock()

    def render() -> np.ndarray:
        with lock:
            n["i"] += 1
            return np.full((8, 8, 3), n["i"] % 256, np.uint8)

    return render, n


def test_render_camera_gives_newest_frame_when_reader_is_slow():
    render, n = _counter_frames()
    with RenderCamera(render, fps=100.0) as cam:
        first, _ = cam.read_latest(timeout=2.0)
        time.sleep(0.5)  # the reader falls ~50 frames behind
        frame, ts = cam.read_latest(max_age=0.1)
        produced = n["i"]
        got = int(frame[0, 0, 0])
        # A queued capture would hand out frame first+1; the newest is within 1-2 frames of the producer.
        assert got >= produced - 2, (got, produced)
        assert got >= int(first[0, 0, 0]) + 20
        assert time.monotonic() - ts < 0.1
        st = cam.stats()
        assert st["dropped"] >= 20 and st["grabbed"] >= produced - 1
    assert not cam.running


def _write_numbered_video(path: Path, n: int, fps: float) -> None:
    import cv2

    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (32, 32))
    assert w.isOpened()
    for i in range(n):
        w.write(np.full((32, 32, 3), (i * 4) % 256, np.uint8))  # frame i has grey value 4 i
    w.release()


def test_video_file_camera_plays_in_real_time_and_skips_stale_frames(tmp_path):
    path = tmp_path / "count.avi"
    _write_numbered_video(path, 60, fps=50.0)
    with VideoFileCamera(path) as cam:
        f0, t0 = cam.read_latest(timeout=2.0)
        time.sleep(0.4)  # 20 frames at 50 fps
        f1, t1 = cam.read_latest(max_age=0.1)
        i0, i1 = round(float(f0.mean()) / 4), round(float(f1.mean()) / 4)
        # Real-time playback: the frame index advanced with wall time (~20), not by one queued frame.
        assert 12 <= i1 - i0 <= 28, (i0, i1)
        assert cam.source.index == pytest.approx(i1, abs=2)  # type: ignore[attr-defined]


def test_plain_opencv_capture_of_file_reads_sequentially(tmp_path):
    """The baseline the seed warns about: an ordinary read() hands out the next queued frame."""
    import cv2

    path = tmp_path / "count.avi"
    _write_numbered_video(path, 30, fps=50.0)
    cap = cv2.VideoCapture(str(path))
    ok, a = cap.read()
    time.sleep(0.2)
    ok2, b = cap.read()
    cap.release()
    assert ok and ok2 and round(float(b.mean()) / 4) - round(float(a.mean()) / 4) == 1


def test_stream_end_and_stale_frames_raise_robot_timeout(tmp_path):
    path = tmp_path / "short.avi"
    _write_numbered_video(path, 5, fps=100.0)
    with VideoFileCamera(path) as cam:
        t = time.monotonic()
        with pytest.raises(RobotTimeout, match="stream ended|old"):
            for _ in range(50):
                cam.read_latest(max_age=0.02, timeout=0.5)
                time.sleep(0.03)
        assert time.monotonic() - t < 3.0


def test_no_frame_timeout_and_errors_are_clear():
    never = threading.Event()

    class Silent:
        def open(self):
            pass

        def grab(self):
            never.wait(5.0)
            return None

        def close(self):
            never.set()

    cam = BufferlessCamera(Silent())
    with pytest.raises(RobotError, match="before start"):
        cam.read_latest()
    with cam:
        t = time.monotonic()
        with pytest.raises(RobotTimeout, match="no frame within 0.20"):
            cam.read_latest(timeout=0.2)
        assert time.monotonic() - t < 0.5

    class Broken(Silent):
        def grab(self):
            raise OSError("usb unplugged")

    with BufferlessCamera(Broken()) as cam2, pytest.raises(RobotTimeout, match="usb unplugged"):
        cam2.read_latest(timeout=1.0)


def test_open_camera_parses_cli_specs(tmp_path):
    assert open_camera(None) is None and open_camera("") is None
    cam = open_camera("3")
    assert isinstance(cam.source.source, int) and cam.source.source == 3  # type: ignore[union-attr]
    with pytest.raises(RobotError, match="no such video file"):
        open_camera(str(tmp_path / "missing.mp4")).start()  # type: ignore[union-attr]


def test_close_joins_reader_thread_quickly():
    render, _ = _counter_frames()
    cam = RenderCamera(render, fps=5.0).start()
    cam.read_latest(timeout=1.0)
    t = time.monotonic()
    cam.close()
    assert time.monotonic() - t < 0.5 and not cam.running
