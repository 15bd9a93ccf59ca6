"""Recording demonstrations from the page: the files ``teachbot record`` writes.

An episode starts and stops on the page's buttons. Each tick (``hz``) stores the newest robot
reading and camera frame through :class:`teachbot.datasets.DatasetWriter` with the same dataset
and episode metadata as :func:`teachbot.commands.record.record` (``hz``, ``robot``, ``camera``;
``episode``, ``drive``), so the folder is the one ``teachbot record --out DIR`` would have written:
``DIR/episode_NNNN/`` (steps flushed as they come), ``DIR/videos/episode_NNNN.mp4`` when an episode
ends (what ``teachbot teach --videos DIR`` reads), and, on request, a LeRobotDataset v3.0 of the
recorded episodes (:func:`teachbot.commands.record.write_lerobot`).

A second start while an episode records is refused with a message (nothing changes); a robot
that stops answering, or the page that controls the recording going away, closes the episode
with status ``error`` / ``interrupted`` and the reason; everything recorded so far stays.
The goal image (:meth:`Recorder.capture_goal`) is the camera's newest frame as ``DIR/goal.png``.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

from teachbot.panel.robot import Link


class RecordingError(RuntimeError):
    """A recording request that cannot be done now (message for the page)."""


class Recorder:
    def __init__(self, link: Link, camera: Any, root: Path, meta: dict[str, Any], hz: float = 10.0):
        self.link, self.camera, self.root, self.meta, self.hz = link, camera, Path(root), meta, float(hz)
        self.lock = threading.Lock()
        self.log: Any = None  # the EpisodeWriter of the episode being recorded
        self.owner = ""
        self.started = 0.0
        self.episodes: list[Path] = []  # episodes recorded in this panel session
        self.last: dict[str, Any] = {}
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._end: tuple[str, str] = ("ok", "")

    def folder(self, name: str) -> Path:
        if not name or len(name) > 64 or not all(c.isalnum() or c in "-_." for c in name) or name[0] == ".":
            raise RecordingError(
                f"dataset name {name[:70]!r}: letters, digits, '-', '_' and '.' only (at most 64)"
            )
        return self.root / name

    @property
    def recording(self) -> bool:
        return self.log is not None

    def start(self, name: str, owner: str, task: str = "") -> dict[str, Any]:
        from teachbot.datasets import DatasetWriter

        with self.lock:
            if self._stop.is_set() and self.log is not None:
                raise RecordingError(
                    f"{self.log.path.name} is still being saved (its video is written); "
                    "this click changed nothing: try again in a moment"
                )
            if self.log is not None:
                raise RecordingError(
                    f"already recording {self.log.path.name} (for {time.monotonic() - self.started:.1f} s); "
                    "this click changed nothing: press 'Stop episode' to end it"
                )
            self.link.recording_state(max_age=2.0)  # refuse now, not after an empty episode
            out = self.folder(name)
            save_frames = bool(getattr(self.camera, "present", False))
            ds = DatasetWriter(out, {"hz": self.hz, **self.meta}, fps=self.hz, save_frames=save_frames)
            ep = len(ds.index["episodes"])
            self.log = ds.episode({"episode": ep, "drive": "panel", "task": task})
            self.owner, self.started = owner, time.monotonic()
            self.dataset = out
            self._stop.clear()
            self._end = ("ok", "")
            self.link.record_hz = self.hz
            self._thread = threading.Thread(target=self._run, name="panel-record", daemon=True)
            self._thread.start()
            self.link.messages.add("info", f"recording {out.name}/{self.log.path.name}")
            return {"episode": str(self.log.path.relative_to(self.root)), "dataset": out.name}

    def _run(self) -> None:
        log = self.log
        period = 1.0 / self.hz
        next_t = time.monotonic()
        status, reason = "ok", ""
        try:
            while not self._stop.is_set():
                state = self.link.recording_state(max_age=2.0)  # a robot silent for 2 s ends it
                frame, frame_t = self.camera.frame(max_age=0.5) if self.camera is not None else (None, None)
                extra: dict[str, Any] = {}
                if self.link.kind != "arm":
                    extra = {f"sensor_{k}": v for k, v in state.sensors.items()}
                log.add(state, frame, frame_t, **extra)
                next_t += period
                self._stop.wait(max(0.0, next_t - time.monotonic()))
            status, reason = self._end
        except Exception as e:  # noqa: BLE001 - the episode is closed with the reason, files kept
            status, reason = "error", f"{type(e).__name__}: {e}"
            self.link.messages.add("error", f"recording stopped: {reason} (the steps so far are kept)")
        finally:
            try:
                log.close(status, reason)
            finally:
                with self.lock:
                    self.episodes.append(log.path)
                    self.last = {
                        "episode": str(log.path.relative_to(self.root)),
                        "status": status,
                        "reason": reason,
                        "steps": log.n_steps,
                        "frames": log.n_frames,
                        "video": str(log.video.relative_to(self.root))
                        if log.video and log.video.exists()
                        else None,
                    }
                    self.log = None
                    self.owner = ""
                    self.link.record_hz = 0.0

    def stop(self, status: str = "ok", reason: str = "") -> dict[str, Any]:
        with self.lock:
            if self.log is None:
                raise RecordingError("no episode is recording (press 'Start episode' first)")
            self._end = (status, reason)
            self._stop.set()
            t = self._thread
        if t is not None:
            t.join(60.0)  # the video is encoded when the episode ends
        if status == "ok":
            video = f", video {self.last['video']}" if self.last.get("video") else ""
            self.link.messages.add(
                "info", f"saved {self.last.get('episode')}: {self.last.get('steps')} steps{video}"
            )
        else:
            self.link.messages.add(
                "warn", f"episode {self.last.get('episode')} closed: {reason} (its steps are kept)"
            )
        return dict(self.last)

    def abandon(self, reason: str) -> None:
        """The controlling page went away: close the episode (status interrupted), keep its files."""
        if self.log is not None:
            try:
                self.stop("interrupted", reason)
            except RecordingError:
                pass

    def capture_goal(self, name: str) -> dict[str, Any]:
        import cv2

        if self.camera is None or not getattr(self.camera, "present", False):
            raise RecordingError(
                "no camera: the goal image needs one (--camera, or an arm that serves /camera.jpg)"
            )
        frame, _ = self.camera.frame(max_age=1.0)
        if frame is None:
            raise RecordingError("no fresh camera frame (is the camera running?)")
        out = self.folder(name)
        out.mkdir(parents=True, exist_ok=True)
        path = out / "goal.png"
        if not cv2.imwrite(str(path), frame[:, :, ::-1]):
            raise RecordingError(f"could not write {path}")
        self.link.messages.add("info", f"goal image saved: {path.relative_to(self.root)}")
        return {"goal": str(path.relative_to(self.root))}

    def export_lerobot(self, name: str, task: str) -> dict[str, Any]:
        """The episodes recorded since the panel started, of dataset ``name`` as a LeRobotDataset v3.0 in ``name/lerobot``
        (what ``teachbot record --format lerobot`` writes; the ``[lerobot]`` extra)."""
        from teachbot.extras import require
        from teachbot.lerobot_format import LeRobotFormatError, check_fps, check_target, from_teachbot_dataset

        src = self.folder(name)
        only = [p.name for p in self.episodes if p.parent == src]
        if not only:
            raise RecordingError(f"no episode of {name} was recorded in this panel session")
        require("pyarrow", "a LeRobotDataset")
        require("av", "a LeRobotDataset (H.264 videos)")
        robot = "openmanipulator-x" if self.link.kind == "arm" else "rover"
        try:
            check_fps(self.hz, "the recording rate")
            target = check_target(src / "lerobot")
            out = from_teachbot_dataset(src, target, task=task, only=only, robot_type=robot, fps=self.hz)
        except LeRobotFormatError as e:
            raise RecordingError(f"{e} (the episodes stay in {name})") from None
        self.link.messages.add(
            "info", f"wrote a LeRobotDataset v3.0 of {len(only)} episode(s): {name}/lerobot"
        )
        return {"lerobot": str(Path(out).relative_to(self.root))}

    def summary(self) -> dict[str, Any]:
        log = self.log
        return {
            "recording": log is not None,
            "episode": None if log is None else str(log.path.relative_to(self.root)),
            "steps": 0 if log is None else log.n_steps,
            "seconds": 0.0 if log is None else round(time.monotonic() - self.started, 1),
            "last": self.last,
            "count": len(self.episodes),
        }
