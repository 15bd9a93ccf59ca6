"""The episode dataset format of demonstrations (``teachbot record``) and deployments (``teachbot deploy``).

Everything is written as it happens, so a crash, a kill or a pulled cable loses at most the step
in flight::

    DIR/
      dataset.json             {"format": "teachbot-episodes", "version": 1, "episodes": [...], ...}
      videos/episode_0000.mp4  encoded when the episode ends (the perception pipeline reads DIR/videos)
      episode_0000/
        meta.json              {"status": "recording"|"ok"|"error"|"lockdown"|"interrupted"|"timeout",
                                "reason", "started", "ended", "n_steps", "fps", ...}   (atomic rewrite)
        steps.jsonl            one JSON object per step, flushed + fsync'd per step:
                               {"i", "t", "positions", "velocities", "currents", "frame", "frame_t", ...}
        frames/000000.png      each camera frame as it arrives (RGB saved as PNG)
        states.npz             at the end: each numeric field of steps.jsonl stacked over steps

``t`` and ``frame_t`` are ``time.monotonic()`` seconds (joint reading and camera grab times), so
frames and states can be aligned; ``frame`` is the index of the PNG / video frame (or null).
:func:`load_episode` reads ``states.npz`` or, for an episode cut short, ``steps.jsonl`` (a torn
last line is skipped); :func:`finalize_episode` rebuilds ``states.npz`` and the video of such an
episode.
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from teachbot.io import atomic_savez, atomic_write_json

FORMAT = "teachbot-episodes"
VERSION = 1
END_STATES = ("ok", "error", "lockdown", "interrupted", "timeout")


def _jsonable(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return v


class EpisodeWriter:
    """Writes one episode folder; ``add`` one step at a time; ``close(status, reason)`` at the end.

    Used as a context manager, an exception closes the episode with status ``error``
    (``interrupted`` for Ctrl-C) and the exception's text as the reason, then propagates.
    """

    def __init__(
        self,
        path: str | Path,
        meta: dict[str, Any] | None = None,
        fps: float = 20.0,
        save_frames: bool = True,
        video: Path | None = None,
        fsync: bool = True,
        on_close: Any = None,
    ):
        self.path = Path(path)
        (self.path / "frames").mkdir(parents=True, exist_ok=True)
        self.fps, self.save_frames, self.video, self.fsync, self.on_close = (
            fps,
            save_frames,
            video,
            fsync,
            on_close,
        )
        self.meta: dict[str, Any] = {
            "status": "recording",
            "reason": "",
            "started": time.time(),
            "ended": None,
            "n_steps": 0,
            "n_frames": 0,
            "fps": fps,
            **_jsonable(meta or {}),
        }
        self.n_steps = self.n_frames = 0
        self.closed = False
        self._f = (self.path / "steps.jsonl").open("a", encoding="utf-8")
        atomic_write_json(self.path / "meta.json", self.meta)

    def add_frame(self, frame: np.ndarray) -> int:
        """Save a frame now (PNG); returns its index."""
        import cv2

        i = self.n_frames
        if self.save_frames:
            f = np.asarray(frame)
            bgr = f[:, :, ::-1] if f.ndim == 3 and f.shape[2] == 3 else f
            if not cv2.imwrite(str(self.path / "frames" / f"{i:06d}.png"), bgr):
                raise OSError(f"could not write frame {i} to {self.path / 'frames'}")
        self.n_frames += 1
        return i

    def add(
        self, state: Any = None, frame: np.ndarray | None = None, frame_t: float | None = None, **fields: Any
    ) -> None:
        """Append one step: a RobotState's positions/velocities/currents/timestamp, a frame, extra fields."""
        row: dict[str, Any] = {"i": self.n_steps, "t": time.monotonic()}
        if state is not None:
            row["t"] = float(state.timestamp)
            row["positions"] = state.positions
            row["velocities"] = state.velocities
            if state.efforts is not None:
                row["currents"] = state.efforts
        if frame is not None:
            row["frame"] = self.add_frame(frame)
            row["frame_t"] = frame_t
        row.update(fields)
        self._f.write(json.dumps(_jsonable(row), allow_nan=True) + "\n")
        self._f.flush()
        if self.fsync:
            os.fsync(self._f.fileno())
        self.n_steps += 1

    def update_meta(self, **kv: Any) -> None:
        self.meta.update(_jsonable(kv))
        atomic_write_json(self.path / "meta.json", self.meta)

    def close(self, status: str = "ok", reason: str = "") -> None:
        if self.closed:
            return
        self.closed = True
        self._f.close()
        if status not in END_STATES:
            raise ValueError(f"status {status!r}: one of {END_STATES}")
        finalize_episode(self.path, self.video, self.fps)
        self.update_meta(
            status=status, reason=reason, ended=time.time(), n_steps=self.n_steps, n_frames=self.n_frames
        )
        if self.on_close is not None:
            self.on_close(self)

    def __enter__(self) -> EpisodeWriter:
        return self

    def __exit__(self, et: Any, e: BaseException | None, tb: Any) -> None:
        if et is None:
            self.close("ok")
        elif issubclass(et, KeyboardInterrupt):
            self.close("interrupted", "KeyboardInterrupt (Ctrl-C)")
        else:
            self.close("error", f"{et.__name__}: {e}")


class DatasetWriter:
    """A dataset folder of numbered episodes; ``episode(meta)`` starts the next one."""

    def __init__(
        self,
        root: str | Path,
        meta: dict[str, Any] | None = None,
        fps: float = 20.0,
        save_frames: bool = True,
        fsync: bool = True,
    ):
        self.root = Path(root)
        existing = check_dataset_out(self.root, strict=False)  # before anything is written there
        self.root.mkdir(parents=True, exist_ok=True)
        self.fps, self.save_frames, self.fsync = fps, save_frames, fsync
        idx = self.root / "dataset.json"
        self.index = (
            existing
            if existing is not None
            else {
                "format": FORMAT,
                "version": VERSION,
                "created": time.time(),
                "episodes": [],
                **_jsonable(meta or {}),
            }
        )
        atomic_write_json(idx, self.index)

    def episode(self, meta: dict[str, Any] | None = None) -> EpisodeWriter:
        name = f"episode_{len(self.index['episodes']):04d}"
        while (self.root / name).exists():  # an earlier run crashed before indexing it
            name = f"episode_{int(name.split('_')[1]) + 1:04d}"
        self.index["episodes"].append(name)
        atomic_write_json(self.root / "dataset.json", self.index)
        video = self.root / "videos" / f"{name}.mp4" if self.save_frames else None
        return EpisodeWriter(self.root / name, meta, self.fps, self.save_frames, video, self.fsync)


def read_steps(path: str | Path) -> list[dict[str, Any]]:
    """Rows of an episode's steps.jsonl; a torn last line (a kill mid-write) is skipped."""
    rows: list[dict[str, Any]] = []
    p = Path(path) / "steps.jsonl"
    if not p.is_file():
        return rows
    for line in p.read_text(encoding="utf-8").splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return rows


def stack_steps(rows: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    """Each field numeric in every row (and of one shape) -> an array over steps."""
    out: dict[str, np.ndarray] = {}
    keys = dict.fromkeys(k for r in rows for k in r)
    for k in keys:
        vals = [r.get(k) for r in rows]
        if any(v is None or isinstance(v, (str, dict)) for v in vals):
            continue
        try:
            a = np.asarray(vals, dtype=np.float64)
        except (TypeError, ValueError):
            continue
        out[k] = a
    return out


def finalize_episode(path: str | Path, video: Path | None = None, fps: float = 20.0) -> dict[str, np.ndarray]:
    """Write states.npz (and the video from the PNGs, if ``video``) of an episode folder."""
    p = Path(path)
    arrays = stack_steps(read_steps(p))
    atomic_savez(p / "states.npz", **arrays)
    pngs = sorted((p / "frames").glob("*.png"))
    if video is not None and pngs:
        write_video(pngs, video, fps)
    return arrays


def _imread(path: Path) -> np.ndarray:
    import cv2

    img = cv2.imread(str(path))
    if img is None:
        raise OSError(f"cannot read image {path}")
    return np.asarray(img)


def write_video(pngs: list[Path], out: Path, fps: float) -> Path:
    """The episode's PNG frames as an H.264/yuv420p mp4 (browser-playable; PyAV, the [video] extra).

    Without PyAV it falls back to OpenCV's ``mp4v`` (OpenCV reads it back; browsers do not play it)
    and says so once on stderr.
    """
    import cv2

    from teachbot.extras import MissingExtraError

    h, w = _imread(pngs[0]).shape[:2]
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        from teachbot.video import Mp4Writer

        mw = Mp4Writer(out, fps)
        try:
            for f in pngs:
                img = _imread(f)
                img = img if img.shape[:2] == (h, w) else cv2.resize(img, (w, h))
                mw.write(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))
        except BaseException:
            mw.abort()
            raise
        return mw.close()
    except MissingExtraError as exc:
        global _WARNED_MP4V
        if not _WARNED_MP4V:
            print(f"note: {exc}; writing mp4v videos, which browsers cannot play", file=sys.stderr)
            _WARNED_MP4V = True
    tmp = out.with_name(f".{out.stem}.tmp{out.suffix}")
    vw = cv2.VideoWriter(str(tmp), cv2.VideoWriter.fourcc(*"mp4v"), float(fps), (w, h))
    if not vw.isOpened():
        raise OSError(f"OpenCV cannot write {out} (mp4v codec missing)")
    for f in pngs:
        img = _imread(f)
        vw.write(img if img.shape[:2] == (h, w) else cv2.resize(img, (w, h)))
    vw.release()
    os.replace(tmp, out)
    return out


_WARNED_MP4V = False


@dataclass
class Episode:
    """One loaded episode: ``meta`` (meta.json), ``states`` (arrays over steps), ``frame_files``."""

    path: Path
    meta: dict[str, Any]
    states: dict[str, np.ndarray]
    frame_files: list[Path]

    def frames(self) -> np.ndarray:
        """All frames as (T, H, W, 3) RGB uint8."""
        return np.stack([_imread(f)[:, :, ::-1] for f in self.frame_files])


class DatasetError(ValueError):
    """A dataset file is missing, truncated or not a teachbot dataset (the message names it)."""


def _read_json(f: Path, what: str) -> Any:
    """A dataset's JSON file, or ValueError naming the file (truncated, not UTF-8, not an object)."""
    try:
        d = json.loads(f.read_text())
    except FileNotFoundError:
        raise DatasetError(f"{what} {str(f)!r} is missing") from None
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise DatasetError(f"{what} {str(f)!r} is truncated or corrupt: {e}") from None
    if not isinstance(d, dict):
        raise DatasetError(f"{what} {str(f)!r} is not a JSON object (a {type(d).__name__})")
    return d


def check_dataset_out(root: str | Path, strict: bool = True) -> dict[str, Any] | None:
    """A folder episodes may be written to: new, empty, or a teachbot dataset (its index is
    returned, to append to). DatasetError naming the folder or file otherwise: a user's folder
    (``strict``: a command's ``--out``), a foreign or damaged ``dataset.json`` is never written
    over. ``strict=False`` (a writer whose caller chose the folder, e.g. the panel's, where the goal
    image may come first) lets other files be there."""
    r = Path(root)
    if r.is_symlink() or (r.exists() and not r.is_dir()):
        raise DatasetError(f"{str(r)!r} is {'a link' if r.is_symlink() else 'a file'}, not a dataset folder")
    idx = r / "dataset.json"
    if not (idx.exists() or idx.is_symlink()):
        if strict and r.is_dir() and any(r.iterdir()):
            raise DatasetError(
                f"{str(r)!r} is a non-empty folder that is not a teachbot dataset (no dataset.json); "
                "refusing to write into it: choose another folder"
            )
        return None
    if idx.is_symlink():
        raise DatasetError(f"dataset index {str(idx)!r} is a link; refusing to write through it")
    index = _read_json(idx, "dataset index")
    if index.get("format") != FORMAT:
        raise DatasetError(
            f"{str(r)!r} holds another program's dataset.json (format {index.get('format')!r}, not {FORMAT!r}); "
            "choose another folder"
        )
    eps = index.get("episodes")
    if not isinstance(eps, list) or not all(isinstance(n, str) and _plain_name(n) for n in eps):
        raise DatasetError(f"dataset index {str(idx)!r} has no list of episode folder names")
    return index


def _plain_name(name: str) -> bool:
    """An episode folder name inside the dataset (no path separator, no '..')."""
    return bool(name) and "/" not in name and "\\" not in name and name not in (".", "..")


def load_episode(path: str | Path) -> Episode:
    p = Path(path)
    meta = _read_json(p / "meta.json", "episode meta")
    npz = p / "states.npz"
    if meta.get("status") in END_STATES and npz.is_file():
        try:
            with np.load(npz) as z:
                states = {k: z[k] for k in z.files}
        except (OSError, ValueError, EOFError) as e:
            raise DatasetError(f"episode states {str(npz)!r} are truncated or corrupt: {e}") from None
    else:  # cut short (killed while recording): the per-step log is the truth
        states = stack_steps(read_steps(p))
    return Episode(p, meta, states, sorted((p / "frames").glob("*.png")))


def load_dataset(root: str | Path) -> list[Episode]:
    r = Path(root)
    idx = _read_json(r / "dataset.json", "dataset index")
    if not isinstance(idx.get("episodes"), list) or not all(isinstance(n, str) for n in idx["episodes"]):
        raise DatasetError(f"dataset index {str(r / 'dataset.json')!r} has no list of episode names")
    outside = [n for n in idx["episodes"] if not _plain_name(n)]
    if outside:  # an edited index must not make a converter read (or a writer write) elsewhere
        raise DatasetError(
            f"dataset index {str(r / 'dataset.json')!r} names episode {outside[0]!r}, which is not a folder "
            "of the dataset"
        )
    if idx.get("format") != FORMAT:
        raise DatasetError(f"{r} is not a {FORMAT} dataset (dataset.json format {idx.get('format')!r})")
    return [load_episode(r / name) for name in idx["episodes"] if (r / name / "meta.json").is_file()]
