"""Episode videos: H.264 mp4 (browser-playable), filmstrip PNGs and TensorBoard clips.

- :func:`write_mp4` encodes RGB frames with PyAV's libx264 in yuv420p (the pixel format every
  browser's H.264 decoder takes; OpenCV's pip wheels only have ``mp4v``, which browsers refuse),
  even frame sizes (4:2:0 needs them) and ``+faststart`` (the index first, so a page plays it
  while loading). Needs the ``[video]`` extra (``pip install 'teachbot[video]'``).
- :func:`write_filmstrip` lays out evenly spaced frames in one PNG, for places that show images
  but not video (a report on GitHub, a PDF); needs only matplotlib.
- :func:`tb_add_video` logs a clip to TensorBoard as an animated GIF image summary (what
  ``SummaryWriter.add_video`` writes, without its moviepy dependency).
- :class:`FrameRecorder` is a :class:`teachbot.rollout.Callback` that grabs ``env.render()``
  after each reset and step; :func:`record_episodes` runs noise-free episodes with it and writes
  one mp4 (or, without PyAV, only the filmstrip) per episode.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from teachbot.config import ConfigError
from teachbot.extras import MissingExtraError, require
from teachbot.rollout import Callback, EpisodeEnd, Step


class VideoError(ConfigError):
    """The env cannot render, or frames are malformed; the message names the env or file (exit 2)."""


def _as_frames(frames: Sequence[np.ndarray] | np.ndarray, what: str) -> np.ndarray:
    arr = np.asarray(frames)
    if arr.ndim != 4 or arr.shape[-1] != 3 or len(arr) == 0:
        raise VideoError(f"{what}: frames must be a non-empty (T, H, W, 3) array, got shape {arr.shape}")
    if arr.dtype != np.uint8:
        arr = np.clip(arr, 0, 255).astype(np.uint8)
    return arr


class Mp4Writer:
    """Stream RGB uint8 frames into an H.264/yuv420p mp4 (``+faststart``), via a temp file that
    replaces ``path`` on :meth:`close` (an error leaves no half-written video)."""

    def __init__(self, path: str | Path, fps: float = 20.0, crf: int = 23):
        self.av = require("av", "H.264 mp4 videos")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = self.path.with_name(f".{self.path.name}.tmp.mp4")
        self.fps, self.crf = fps, crf
        self.c: Any = None
        self.n = 0

    def write(self, frame: np.ndarray) -> None:
        fr = _as_frames(np.asarray(frame)[None], str(self.path))[0]
        h, w = fr.shape[:2]
        if self.c is None:
            self.size = (h + h % 2, w + w % 2)  # yuv420p needs even sizes: pad one edge row/column
            self.c = self.av.open(str(self.tmp), mode="w", options={"movflags": "+faststart"})
            self.s = self.c.add_stream("libx264", rate=int(round(self.fps)))
            self.s.width, self.s.height, self.s.pix_fmt = self.size[1], self.size[0], "yuv420p"
            self.s.options = {"crf": str(self.crf), "preset": "veryfast"}
        eh, ew = self.size
        if (h, w) != (eh, ew):
            if h > eh or w > ew:
                raise VideoError(f"{self.path}: frame {self.n} is {h}x{w}, the first was {eh}x{ew}")
            fr = np.pad(fr, ((0, eh - h), (0, ew - w), (0, 0)), mode="edge")
        for pkt in self.s.encode(self.av.VideoFrame.from_ndarray(np.ascontiguousarray(fr), format="rgb24")):
            self.c.mux(pkt)
        self.n += 1

    def close(self) -> Path:
        if self.c is None:
            raise VideoError(f"{self.path}: no frames to write")
        try:
            for pkt in self.s.encode():
                self.c.mux(pkt)
            self.c.close()
            self.tmp.replace(self.path)
        finally:
            self.tmp.unlink(missing_ok=True)
        return self.path

    def abort(self) -> None:
        if self.c is not None:
            self.c.close()
        self.tmp.unlink(missing_ok=True)


def write_mp4(path: str | Path, frames: Sequence[np.ndarray] | np.ndarray, fps: float = 20.0) -> Path:
    """Encode RGB uint8 frames to an H.264/yuv420p mp4 at ``path`` (written via a temp file)."""
    arr = _as_frames(frames, str(path))
    w = Mp4Writer(path, fps)
    try:
        for fr in arr:
            w.write(fr)
    except BaseException:
        w.abort()
        raise
    return w.close()


def probe_mp4(path: str | Path) -> dict[str, Any]:
    """Codec, pixel format, size and frame count of a video file (PyAV), for checks and tests."""
    av = require("av", "reading videos")
    with av.open(str(path)) as c:
        s = c.streams.video[0]
        n = sum(1 for _ in c.decode(s))
        return {
            "codec": s.codec_context.name,
            "pix_fmt": s.codec_context.pix_fmt,
            "width": s.codec_context.width,
            "height": s.codec_context.height,
            "frames": n,
            "format": c.format.name,
        }


def read_mp4(path: str | Path) -> np.ndarray:
    """All frames of a video as (T, H, W, 3) RGB uint8 (PyAV)."""
    av = require("av", "reading videos")
    with av.open(str(path)) as c:
        return np.stack([f.to_ndarray(format="rgb24") for f in c.decode(c.streams.video[0])])


def write_filmstrip(
    path: str | Path,
    frames: Sequence[np.ndarray] | np.ndarray,
    n: int = 8,
    title: str = "",
    fps: float = 20.0,
    step_s: float | None = None,
) -> Path:
    """``n`` evenly spaced frames side by side in one PNG, each labelled with its time: frame i at
    ``i * step_s`` (the robot's time per step, when the env's metadata gives it) else ``i / fps``."""
    import matplotlib.pyplot as plt

    from teachbot.plots import savefig

    arr = _as_frames(frames, str(path))
    idx = np.unique(np.linspace(0, len(arr) - 1, min(n, len(arr))).round().astype(int))
    fig, axes = plt.subplots(1, len(idx), figsize=(1.6 * len(idx), 1.9), squeeze=False)
    for ax, i in zip(axes[0], idx, strict=True):
        ax.imshow(arr[i])
        ax.set_title(f"t = {i * step_s if step_s else i / fps:.2f} s", fontsize=7)
        ax.axis("off")
    if title:
        fig.suptitle(title, fontsize=8)
    return savefig(fig, path)


def tb_add_video(writer: Any, tag: str, frames: np.ndarray, step: int, fps: float = 20.0) -> None:
    """Log ``frames`` to a ``SummaryWriter`` as an animated GIF (TensorBoard's Images tab plays it)."""
    from PIL import Image
    from tensorboard.compat.proto.summary_pb2 import Summary

    arr = _as_frames(frames, tag)
    buf = io.BytesIO()
    imgs = [Image.fromarray(f) for f in arr]
    imgs[0].save(buf, format="GIF", save_all=True, append_images=imgs[1:], duration=int(1000 / fps), loop=0)
    h, w = arr.shape[1:3]
    img = Summary.Image(height=h, width=w, colorspace=3, encoded_image_string=buf.getvalue())
    writer._get_file_writer().add_summary(Summary(value=[Summary.Value(tag=tag, image=img)]), step)


class FrameRecorder(Callback):
    """Collect ``env.render()`` after each reset and each step, one list of frames per episode."""

    def __init__(self, env: Any):
        if getattr(env, "render_mode", None) != "rgb_array":
            raise VideoError(f"{env!r} was not made with render_mode='rgb_array'; no video")
        self.env = env
        self.episodes: list[np.ndarray] = []
        self._frames: list[np.ndarray] = []
        self.returns: list[float] = []

    def on_episode_start(self, episode: int, obs: Any, info: dict[str, Any]) -> None:
        self._frames = [np.asarray(self.env.render())]

    def on_step(self, step: Step) -> None:
        self._frames.append(np.asarray(self.env.render()))

    def on_episode_end(self, ep: EpisodeEnd) -> None:
        self.episodes.append(np.stack(self._frames))
        self.returns.append(float(ep.ret))


def make_render_env(env_name: str, env_kwargs: dict[str, Any], probe: bool = False) -> Any:
    """``env_name`` built to render RGB frames, or a :class:`VideoError` saying it cannot.

    ``probe``: also reset it and render one frame, so a renderer that needs a missing library
    (pygame, GL) fails now, before an evaluation (``teachbot eval --video`` checks this way)."""
    from teachbot.registry import make_env

    try:
        env = make_env(env_name, **{**env_kwargs, "render_mode": "rgb_array"})
    except TypeError as exc:
        raise VideoError(f"env {env_name!r} cannot render frames (no render_mode argument): {exc}") from exc
    if getattr(env, "render_mode", None) != "rgb_array":
        env.close()
        raise VideoError(f"env {env_name!r} cannot render frames (render_mode not rgb_array)")
    if not probe:
        return env
    try:
        env.reset(seed=0)
        frame = np.asarray(env.render())
    except Exception as exc:
        env.close()
        raise VideoError(f"env {env_name!r} cannot render frames: {type(exc).__name__}: {exc}") from exc
    if frame.ndim != 3 or frame.shape[-1] != 3:
        env.close()
        raise VideoError(f"env {env_name!r} render() gave shape {frame.shape}, not (H, W, 3) RGB")
    return env


def record_episodes(
    env_name: str,
    env_kwargs: dict[str, Any],
    policy: Any,
    episodes: int,
    seed: int,
    out_dir: str | Path,
    prefix: str,
    fps: float | None = None,
    stream: int = 1,
) -> list[dict[str, Any]]:
    """Render ``episodes`` noise-free episodes (the same reset seeds as :func:`teachbot.train.evaluate`
    with ``seed``: episode i here is evaluation episode i) to ``out_dir/<prefix>_ep<i>.mp4`` plus a
    filmstrip PNG each. Without PyAV only the filmstrips are written (``"mp4": None``)."""
    from teachbot.rollout import rollout

    out = Path(out_dir)
    env = make_render_env(env_name, env_kwargs)
    fps = float(fps or env.metadata.get("render_fps", 20))
    step_s = env.metadata.get("step_s")  # robot time per step, if the video plays faster than that
    rec = FrameRecorder(env)
    try:
        rollout(env, policy, n_episodes=episodes, seed=seed, stream=stream, explore=False, callbacks=[rec])
    finally:
        env.close()
    made = []
    for i, frames in enumerate(rec.episodes):
        mp4: Path | None = out / f"{prefix}_ep{i}.mp4"
        try:
            write_mp4(mp4, frames, fps)  # type: ignore[arg-type]
        except MissingExtraError:
            mp4 = None
        strip = write_filmstrip(
            out / f"{prefix}_ep{i}_filmstrip.png",
            frames,
            title=f"{prefix} episode {i}",
            fps=fps,
            step_s=step_s,
        )
        made.append({"mp4": mp4, "filmstrip": strip, "frames": frames, "return": rec.returns[i], "fps": fps})
    return made


def log_eval_videos(trainer: Any, tb: Any) -> list[str]:
    """The trainer's ``eval_videos`` option: render that many evaluation episodes (the same reset
    seeds as the evaluation just run) to ``videos/step<N>_ep<i>.mp4`` + filmstrips, and the first
    to TensorBoard (``eval/video``). Returns the files written."""
    t = trainer
    made = record_episodes(
        t.env_name,
        t.env_kwargs,
        t.agent,
        t.cfg.eval_videos,
        t.cfg.seed,
        t.run.videos,  # a real folder inside the run (a link there is replaced)
        f"step{t.step}",
    )
    if made:
        tb_add_video(tb, "eval/video", made[0]["frames"], t.step, made[0]["fps"])
    files = [p for m in made for p in (m["mp4"], m["filmstrip"]) if p is not None]
    t.run.record(*[Path(f).relative_to(t.run.path).as_posix() for f in files])
    return [str(f) for f in files]
