"""Demonstration videos: read a folder of the user's video files, write generated demos (OpenCV).

Teaching Real Robots §2.3: "the user [...] just wants to collect some video demonstrations to train the
perception system". Any container/codec OpenCV can decode works (a smartphone's .mp4 included).
Frames are returned RGB, uint8, centre-cropped to a square and resized to a small square (the
embedding model runs on CPU); goal images get the same crop and resize.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg")


class VideoError(RuntimeError):
    """A video file is missing, unreadable or empty; the message names the file."""


def center_crop(frame: np.ndarray) -> np.ndarray:
    """The largest centred square of an (H, W, ...) frame (a phone's 16:9 video keeps its middle)."""
    h, w = frame.shape[:2]
    s = min(h, w)
    top, left = (h - s) // 2, (w - s) // 2
    return frame[top : top + s, left : left + s]


def resize_frame(frame: np.ndarray, size: int | None) -> np.ndarray:
    """(H, W, 3) uint8 -> (size, size, 3) uint8: centre-cropped to a square, then resized with area
    interpolation (None: unchanged). Videos and goal images go through the same crop, so a goal
    photo of another size or aspect than the videos still shows the scene at the same scale when
    both come from the same camera."""
    import cv2

    if size is None or frame.shape[:2] == (size, size):
        return frame
    sq = center_crop(frame)
    interp = cv2.INTER_AREA if sq.shape[0] >= size else cv2.INTER_LINEAR
    return cv2.resize(np.ascontiguousarray(sq), (size, size), interpolation=interp)


def read_video(path: str | Path, size: int | None = 64, max_frames: int | None = None) -> np.ndarray:
    """All frames of one video as (T, size, size, 3) RGB uint8.

    Raises :class:`VideoError` naming ``path`` if it does not exist, OpenCV cannot open it, or it
    holds no decodable frame.
    """
    import cv2

    p = Path(path)
    if not p.is_file():
        raise VideoError(f"video file {str(p)!r} does not exist")
    cap = cv2.VideoCapture(str(p))
    try:
        if not cap.isOpened():
            raise VideoError(
                f"video file {str(p)!r} cannot be opened by OpenCV (not a video, or unknown codec)"
            )
        frames: list[np.ndarray] = []
        while max_frames is None or len(frames) < max_frames:
            ok, bgr = cap.read()
            if not ok:
                break
            frames.append(resize_frame(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), size))
    finally:
        cap.release()
    if not frames:
        raise VideoError(f"video file {str(p)!r} holds no decodable frame (empty or corrupt)")
    return np.stack(frames)


def list_videos(folder: str | Path) -> list[Path]:
    """The video files directly in ``folder``, sorted by name."""
    d = Path(folder)
    if not d.is_dir():
        raise VideoError(f"video folder {str(d)!r} does not exist or is not a folder")
    files = sorted(f for f in d.iterdir() if f.is_file() and f.suffix.lower() in VIDEO_SUFFIXES)
    if not files:
        raise VideoError(f"video folder {str(d)!r} holds no video file ({', '.join(VIDEO_SUFFIXES)})")
    return files


def read_folder(
    folder: str | Path, size: int | None = 64, min_frames: int = 2
) -> tuple[list[np.ndarray], list[str]]:
    """Every video in ``folder`` -> (list of (T_i, size, size, 3) uint8 arrays, file names)."""
    videos, names = [], []
    for f in list_videos(folder):
        v = read_video(f, size)
        if len(v) < min_frames:
            raise VideoError(
                f"video file {str(f)!r} has {len(v)} frame(s); time-contrastive training needs >= {min_frames}"
            )
        videos.append(v)
        names.append(f.name)
    return videos, names


def read_image(path: str | Path, size: int | None = 64) -> np.ndarray:
    """A goal image (any format OpenCV reads, or a video whose last frame is taken) as RGB uint8."""
    import cv2

    p = Path(path)
    if not p.is_file():
        raise VideoError(f"image file {str(p)!r} does not exist")
    if p.suffix.lower() in VIDEO_SUFFIXES:
        return read_video(p, size)[-1]
    bgr = cv2.imread(str(p), cv2.IMREAD_COLOR)
    if bgr is None:
        raise VideoError(f"image file {str(p)!r} cannot be read by OpenCV")
    return resize_frame(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), size)


def write_image(path: str | Path, rgb: np.ndarray) -> Path:
    import cv2

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(p), cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR)):
        raise VideoError(f"could not write image {str(p)!r}")
    return p


def write_video(path: str | Path, frames: Sequence[np.ndarray] | np.ndarray, fps: float = 20.0) -> Path:
    """Write RGB uint8 frames; ``.avi`` uses MJPG, anything else ``mp4v``. Raises VideoError on failure."""
    import cv2

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3 or len(frames) == 0:
        raise VideoError(f"write_video({str(p)!r}): frames must be (T, H, W, 3), got {frames.shape}")
    h, w = frames.shape[1:3]
    fourcc = cv2.VideoWriter_fourcc(  # type: ignore[attr-defined]
        *("MJPG" if p.suffix.lower() == ".avi" else "mp4v")
    )
    out = cv2.VideoWriter(str(p), fourcc, float(fps), (w, h))
    if not out.isOpened():
        raise VideoError(f"OpenCV cannot write video {str(p)!r} (codec unavailable?)")
    try:
        for f in frames:
            out.write(cv2.cvtColor(np.ascontiguousarray(f.astype(np.uint8)), cv2.COLOR_RGB2BGR))
    finally:
        out.release()
    return p


def moving_square_video(
    n_frames: int = 30,
    size: int = 32,
    square: int = 6,
    seed: int = 0,
    start: tuple[float, float] | None = None,
    end: tuple[float, float] | None = None,
    noise: float = 8.0,
) -> np.ndarray:
    """A synthetic demo: a bright square moving in a straight line on a noisy dark background.

    Used by the tests and the CPU benchmark; ``start``/``end`` are (row, col) of the square's corner
    in pixels (random from ``seed`` when None).
    """
    rng = np.random.default_rng(seed)
    hi = size - square
    s = np.asarray(start if start is not None else rng.uniform(0, hi, 2))
    e = np.asarray(end if end is not None else rng.uniform(0, hi, 2))
    bg = rng.integers(20, 60, 3)
    colour = rng.integers(180, 256, 3)
    out = np.empty((n_frames, size, size, 3), np.uint8)
    for t in range(n_frames):
        a = t / max(n_frames - 1, 1)
        r, c = np.round((1 - a) * s + a * e).astype(int)
        img = np.broadcast_to(bg, (size, size, 3)).astype(np.float64)
        img = img + rng.normal(0, noise, img.shape)
        img[r : r + square, c : c + square] = colour
        out[t] = np.clip(img, 0, 255).astype(np.uint8)
    return out
