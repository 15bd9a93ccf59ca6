"""Buffer-less camera capture (Teaching Real Robots §2.3): a reader thread keeps only the newest frame.

The Teaching Real Robots paper (§2.3) notes that a learning loop needs "a buffer-less video capture class (instead of an
ordinary video capture class from OpenCV)": ``cv2.VideoCapture.read()`` returns the *oldest*
frame queued by the driver, so a loop that runs slower than the camera sees the past. Here a
daemon thread grabs frames as fast as the source delivers them and overwrites one slot;
:meth:`BufferlessCamera.read_latest` returns that slot (the newest frame) with its timestamp.

Sources (``BufferlessCamera(source)``):

* ``int`` — an OpenCV device index (``/dev/video0`` is 0);
* ``str`` — a video file path or a stream URL (``rtsp://``, ``http://.../mjpg``), through OpenCV;
* any object with ``open()``, ``grab() -> frame | None`` (blocking until the next frame; None at
  the end of the stream) and ``close()`` — the hook for fakes and custom hardware.

Fakes: :class:`VideoFileCamera` plays a file at its own fps (as a live camera would) and
:class:`RenderCamera` calls a render function (e.g. the sim arm's renderer) at a fixed fps.

Frames are (H, W, 3) uint8 **RGB** (OpenCV's BGR is converted), timestamps are
``time.monotonic()`` at the grab, the same clock as :class:`~teachbot.robots.base.RobotState`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from teachbot.robots.base import RobotError, RobotTimeout


class FrameSource(Protocol):
    """What the reader thread pulls from. ``grab`` blocks until the next frame (None: stream ended)."""

    def open(self) -> None: ...

    def grab(self) -> np.ndarray | None: ...

    def close(self) -> None: ...


class OpenCVSource:
    """cv2.VideoCapture over a device index, file or URL; BGR -> RGB; driver queue set to 1 frame."""

    def __init__(
        self,
        source: int | str,
        width: int | None = None,
        height: int | None = None,
        fps: float | None = None,
        rgb: bool = True,
    ):
        self.source, self.width, self.height, self.fps, self.rgb = source, width, height, fps, rgb
        self.cap: Any = None

    def open(self) -> None:
        import cv2

        src = self.source
        if isinstance(src, str) and "://" not in src and not Path(src).exists():
            raise RobotError(f"camera: no such video file {src!r} (and not a stream URL)")
        self.cap = cv2.VideoCapture(src)
        if not self.cap.isOpened():
            raise RobotError(f"camera: OpenCV could not open {src!r}")
        # Drivers that honour it keep at most one queued frame; the reader thread does the rest.
        self.cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)
        if self.width:
            self.cap.set(cv2.CAP_PROP_FRAME_WIDTH, self.width)
        if self.height:
            self.cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self.height)
        if self.fps:
            self.cap.set(cv2.CAP_PROP_FPS, self.fps)

    def native_fps(self) -> float:
        import cv2

        f = float(self.cap.get(cv2.CAP_PROP_FPS)) if self.cap is not None else 0.0
        return f if np.isfinite(f) and f > 0 else 30.0

    def grab(self) -> np.ndarray | None:
        ok, frame = self.cap.read()
        if not ok or frame is None:
            return None
        if self.rgb and frame.ndim == 3 and frame.shape[2] == 3:
            frame = frame[:, :, ::-1]
        return np.ascontiguousarray(frame)

    def close(self) -> None:
        if self.cap is not None:
            self.cap.release()
            self.cap = None


class _Paced:
    """Wraps a grab function so frames come at ``fps`` on a fixed schedule (like a real sensor)."""

    def __init__(self, fps: float):
        if not fps > 0:
            raise ValueError(f"fps={fps}: must be > 0")
        self.period = 1.0 / fps
        self.next_t = 0.0

    def wait(self, stop: threading.Event) -> bool:
        now = time.monotonic()
        if self.next_t == 0.0:
            self.next_t = now
        delay = self.next_t - now
        if delay > 0 and stop.wait(delay):
            return False
        # Keep the schedule, but if we fell far behind (a slow render) do not burst to catch up.
        self.next_t = max(self.next_t + self.period, time.monotonic() - self.period)
        return True


class BufferlessCamera:
    """A camera whose reads always give the newest frame (Teaching Real Robots §2.3).

    ``read_latest(max_age, timeout)`` returns ``(frame, timestamp)``: the newest frame, waiting at
    most ``timeout`` seconds for one at most ``max_age`` seconds old (``max_age=None``: any frame);
    :class:`RobotTimeout` says why when none comes (no frame yet, stream ended, source failed).
    ``stats()`` counts frames grabbed, read, and overwritten unread (``dropped``).
    Use as a context manager, or call ``start()`` / ``close()``.
    """

    def __init__(
        self,
        source: int | str | FrameSource,
        *,
        width: int | None = None,
        height: int | None = None,
        fps: float | None = None,
        name: str | None = None,
        reconnect_s: float = 0.0,
    ):
        if isinstance(source, (int, str)):
            self.source: FrameSource = OpenCVSource(source, width, height, fps)
        else:
            self.source = source
        self.name = name or (repr(source) if isinstance(source, (int, str)) else type(source).__name__)
        self.reconnect_s = reconnect_s  # > 0: reopen a stream that dropped, after this pause
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._frame: np.ndarray | None = None
        self._ts = 0.0
        self._seq = 0
        self._read_seq = 0
        self._dropped = 0
        self._error: BaseException | None = None
        self._ended = False
        self._thread: threading.Thread | None = None

    # -- lifecycle -------------------------------------------------------------------------
    def start(self) -> BufferlessCamera:
        if self._thread is not None:
            return self
        self.source.open()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"camera-{self.name}", daemon=True)
        self._thread.start()
        return self

    def close(self, timeout: float = 2.0) -> None:
        """Stop the reader thread (joined within ``timeout``) and release the source."""
        self._stop.set()
        with self._cond:
            self._cond.notify_all()
        t, self._thread = self._thread, None
        if t is not None:
            t.join(timeout)
        try:
            self.source.close()
        except Exception:  # noqa: BLE001 - a failing release must not mask the caller's error
            pass

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def __enter__(self) -> BufferlessCamera:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- reader thread ---------------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.is_set():
            err: BaseException | None = None
            try:
                frame = self.source.grab()
            except Exception as e:  # noqa: BLE001 - reported to the reader via read_latest
                frame, err = None, e
            if self._stop.is_set():
                break
            if frame is None:
                if self.reconnect_s > 0 and self._reopen():
                    continue
                with self._cond:
                    self._error, self._ended = err, True
                    self._cond.notify_all()
                return
            ts = time.monotonic()
            with self._cond:
                if self._seq > self._read_seq:
                    self._dropped += 1  # the previous frame was never read: overwritten, not queued
                self._frame, self._ts = frame, ts
                self._seq += 1
                self._cond.notify_all()

    def _reopen(self) -> bool:
        if self._stop.wait(self.reconnect_s):
            return False
        try:
            self.source.close()
            self.source.open()
            return True
        except Exception:  # noqa: BLE001 - keep trying until closed
            return not self._stop.is_set()

    # -- reading ---------------------------------------------------------------------------
    def read_latest(self, max_age: float | None = None, timeout: float = 2.0) -> tuple[np.ndarray, float]:
        """The newest frame and its ``time.monotonic()`` timestamp.

        Waits up to ``timeout`` s for a frame no older than ``max_age`` s; raises RobotTimeout
        naming the reason (never started, no frame yet, stream ended, source error, too old).
        """
        if self._thread is None:
            raise RobotError(
                f"camera {self.name}: read_latest() before start() (use it as a context manager)"
            )
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                now = time.monotonic()
                fresh = self._frame is not None and (max_age is None or now - self._ts <= max_age)
                if fresh:
                    assert self._frame is not None
                    self._read_seq = self._seq
                    return self._frame, self._ts
                if self._ended or now >= deadline:
                    raise RobotTimeout(self._why(now, max_age, timeout))
                self._cond.wait(min(deadline - now, 0.05))

    def read_next(self, timeout: float = 2.0) -> tuple[np.ndarray, float]:
        """The first frame grabbed after this call (for callers that must not see a frame twice)."""
        with self._cond:
            seq = self._seq
        deadline = time.monotonic() + timeout
        with self._cond:
            while self._seq == seq:
                now = time.monotonic()
                if self._ended or now >= deadline:
                    raise RobotTimeout(self._why(now, None, timeout))
                self._cond.wait(min(deadline - now, 0.05))
            assert self._frame is not None
            self._read_seq = self._seq
            return self._frame, self._ts

    def _why(self, now: float, max_age: float | None, timeout: float) -> str:
        head = f"camera {self.name}:"
        if self._error is not None:
            return f"{head} source failed: {type(self._error).__name__}: {self._error}"
        if self._ended:
            return f"{head} stream ended (end of file or device lost) after {self._seq} frames"
        if self._frame is None:
            return f"{head} no frame within {timeout:.2f} s"
        return f"{head} newest frame is {now - self._ts:.3f} s old (> max_age {max_age} s) after waiting {timeout:.2f} s"

    def stats(self) -> dict[str, int]:
        with self._cond:
            return {"grabbed": self._seq, "dropped": self._dropped, "last_read": self._read_seq}


class _FileSource(OpenCVSource):
    """A video file played at its own fps (or ``fps``), looping if asked: a live-camera stand-in."""

    def __init__(self, path: str | Path, fps: float | None, loop: bool, stop: threading.Event):
        super().__init__(str(path))
        self.play_fps, self.loop, self._stop = fps, loop, stop
        self.pacer: _Paced | None = None
        self.index = -1  # index in the file of the frame last grabbed (tests read it)

    def open(self) -> None:
        super().open()
        self.pacer = _Paced(self.play_fps or self.native_fps())
        self.index = -1

    def grab(self) -> np.ndarray | None:
        assert self.pacer is not None
        if not self.pacer.wait(self._stop):
            return None
        frame = super().grab()
        if frame is None and self.loop:
            import cv2

            self.cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
            frame = super().grab()
            self.index = -1
        if frame is not None:
            self.index += 1
        return frame


class VideoFileCamera(BufferlessCamera):
    """Fake camera: plays ``path`` at its fps (or ``fps``) in real time; ``loop`` restarts it."""

    def __init__(self, path: str | Path, fps: float | None = None, loop: bool = False):
        stop = threading.Event()
        super().__init__(_FileSource(path, fps, loop, stop), name=f"file:{Path(path).name}")
        self._stop = stop  # shared with the source so close() interrupts its pacing sleep


class _RenderSource:
    def __init__(self, render_fn: Callable[[], np.ndarray], fps: float, stop: threading.Event):
        self.render_fn, self.fps, self._stop = render_fn, fps, stop
        self.pacer = _Paced(fps)

    def open(self) -> None:
        self.pacer = _Paced(self.fps)

    def grab(self) -> np.ndarray | None:
        if not self.pacer.wait(self._stop):
            return None
        return np.asarray(self.render_fn())

    def close(self) -> None:
        pass


class RenderCamera(BufferlessCamera):
    """Fake camera: calls ``render_fn() -> (H, W, 3) uint8`` at ``fps`` (e.g. the sim arm's renderer).

    ``render_fn`` runs on the reader thread; a renderer that is not thread-safe (MuJoCo's
    ``Renderer`` shares the model with the stepping thread) should be guarded by the caller's lock.
    """

    def __init__(self, render_fn: Callable[[], np.ndarray], fps: float = 30.0, name: str = "render"):
        stop = threading.Event()
        super().__init__(_RenderSource(render_fn, fps, stop), name=name)
        self._stop = stop


def open_camera(spec: str | int | None, **kwargs: Any) -> BufferlessCamera | None:
    """A camera from a CLI string: ``"0"`` (device index), a file path or URL; None/"" -> None."""
    if spec is None or spec == "":
        return None
    if isinstance(spec, int) or (isinstance(spec, str) and spec.isdigit()):
        return BufferlessCamera(int(spec), **kwargs)
    return BufferlessCamera(spec, **kwargs)
