"""LeRobotDataset v3.0 on disk, written and read with pyarrow + PyAV (the ``[lerobot]`` extra).

The official ``lerobot`` package does not join this install: its releases for Python 3.11 (up to
0.4.4) require ``torch<2.11`` (this project pins the CPU torch 2.13.0); 0.5+ need Python 3.12 and
bring torchvision, torchcodec and Hugging Face ``datasets``. So this module writes and reads the
published v3.0 layout itself (LeRobot's ``CODEBASE_VERSION = "v3.0"``), one chunk and one file per
stream. ``scripts/lerobot_interop.sh`` checks it against the official loader in a side venv
(``lerobot`` 0.7.1, Python 3.12): what this module writes loads in ``lerobot``'s
``LeRobotDataset``, and ``tests/fixtures/lerobot_official`` (written by ``lerobot``'s own
``LeRobotDataset.create``) is read here in CI::

    meta/info.json                      codebase_version, fps (an integer), features, path templates, totals
    meta/stats.json                     per-feature min/max/mean/std/count (over all frames)
    meta/tasks.parquet                  task text (pandas index) -> task_index
    meta/episodes/chunk-000/file-000.parquet   per episode: length, tasks, row and video ranges
    data/chunk-000/file-000.parquet     one row per frame: observation.state, action, timestamp,
                                        frame_index, episode_index, index, task_index, next.reward, next.done
    videos/<key>/chunk-000/file-000.mp4 every episode's frames back to back (H.264, yuv420p);
                                        episode e spans [from_timestamp, to_timestamp) of it

Episodes are given as dicts: ``state`` (T, n), ``action`` (T, m), optionally ``reward`` (T,),
``done`` (T,) and ``frames`` (T, H, W, 3) uint8 for the camera ``observation.images.<camera>``.
:func:`from_teachbot_dataset` converts what ``teachbot record``/``deploy`` wrote (and is what their
``--format lerobot`` runs at the end); :func:`transitions` turns episodes into
(obs, action, reward, next_obs, terminated) arrays for pre-filling a replay buffer (PETS/DDPG).
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from teachbot.extras import require
from teachbot.io import atomic_write_json

VERSION = "v3.0"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"


class LeRobotFormatError(ValueError):
    """A folder is not a readable LeRobotDataset v3.0; the message names the file."""


def check_fps(fps: float, what: str = "fps") -> int:
    """LeRobot's ``info.json`` fps is an integer (its timestamps are ``frame_index / fps``)."""
    f = float(fps)
    if not np.isfinite(f) or f <= 0 or abs(f - round(f)) > 1e-9:
        raise LeRobotFormatError(f"{what} {fps!r}: a LeRobotDataset needs a positive integer fps")
    return int(round(f))


def check_target(root: str | Path) -> Path:
    """Refuse, before anything is recorded, a LeRobot output folder that exists and is not empty
    (a dataset is never written over, nor into a folder of other files)."""
    root = Path(root)
    if (root / "meta" / "info.json").exists():
        raise LeRobotFormatError(f"{root} already holds a LeRobot dataset (meta/info.json)")
    if root.exists() and (not root.is_dir() or any(root.iterdir())):
        raise LeRobotFormatError(
            f"{root} exists and is not an empty folder: pick a new LeRobot output folder"
        )
    return root


def _vec_feature(arr: np.ndarray, names: list[str] | None) -> dict[str, Any]:
    return {"dtype": "float32", "shape": [int(arr.shape[1])], "names": names}


def _stats(x: np.ndarray) -> dict[str, Any]:
    x = np.asarray(x, float).reshape(len(x), -1)
    return {
        "min": x.min(0).tolist(),
        "max": x.max(0).tolist(),
        "mean": x.mean(0).tolist(),
        "std": x.std(0).tolist(),
        "count": [len(x)],
    }


def write_lerobot_dataset(
    root: str | Path,
    episodes: list[dict[str, Any]],
    fps: float,
    task: str = "",
    robot_type: str = "",
    camera: str = "camera",
    state_names: list[str] | None = None,
    action_names: list[str] | None = None,
) -> Path:
    """Write ``episodes`` as a LeRobotDataset v3.0 at ``root`` (new, or an empty folder).

    It is written into a hidden sibling folder that is renamed to ``root`` at the end, so a failure
    leaves no half dataset (and removes only that sibling, which this call made)."""
    require("pyarrow", "LeRobot datasets")
    root = check_target(root)
    fps_i = check_fps(fps)
    if not episodes:
        raise LeRobotFormatError(f"{root}: no episodes to write")
    tmp = root.with_name(f".{root.name}.tmp-{os.getpid()}")
    if tmp.exists():
        raise LeRobotFormatError(f"{tmp} exists (left by an earlier run of this process id?): remove it")
    try:
        _write(tmp, episodes, fps_i, task, robot_type, camera, state_names, action_names)
        if root.is_dir():
            root.rmdir()  # empty (check_target)
        os.replace(tmp, root)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    return root


def _write(
    root: Path,
    episodes: list[dict[str, Any]],
    fps: int,
    task: str,
    robot_type: str,
    camera: str,
    state_names: list[str] | None,
    action_names: list[str] | None,
) -> None:
    pa = require("pyarrow", "LeRobot datasets")
    pq = require("pyarrow.parquet", "LeRobot datasets")
    pd = require("pandas", "LeRobot datasets (meta/tasks.parquet)")
    key = f"observation.images.{camera}"
    has_video = all(e.get("frames") is not None for e in episodes)
    cols: dict[str, list[Any]] = {k: [] for k in ("observation.state", "action", "timestamp", "frame_index")}
    cols.update({k: [] for k in ("episode_index", "index", "task_index", "next.reward", "next.done")})
    ep_rows: list[dict[str, Any]] = []
    index = 0
    video_t = 0.0
    writer = None
    if has_video:
        from teachbot.video import Mp4Writer

        writer = Mp4Writer(root / VIDEO_PATH.format(video_key=key, chunk_index=0, file_index=0), fps)
    try:
        for e_i, ep in enumerate(episodes):
            s = np.asarray(ep["state"], np.float32).reshape(len(ep["state"]), -1)
            a = np.asarray(ep["action"], np.float32).reshape(len(ep["action"]), -1)
            t = len(s)
            if len(a) != t:
                raise LeRobotFormatError(f"episode {e_i}: {t} states but {len(a)} actions")
            r = np.asarray(ep.get("reward", np.zeros(t)), np.float32)
            d = np.asarray(ep.get("done", np.arange(t) == t - 1), bool)
            cols["observation.state"] += s.tolist()
            cols["action"] += a.tolist()
            cols["timestamp"] += (np.arange(t) / fps).astype(np.float32).tolist()
            cols["frame_index"] += list(range(t))
            cols["episode_index"] += [e_i] * t
            cols["index"] += list(range(index, index + t))
            cols["task_index"] += [0] * t
            cols["next.reward"] += r.tolist()
            cols["next.done"] += d.tolist()
            row: dict[str, Any] = {
                "episode_index": e_i,
                "tasks": [task],
                "length": t,
                "data/chunk_index": 0,
                "data/file_index": 0,
                "dataset_from_index": index,
                "dataset_to_index": index + t,
                "meta/episodes/chunk_index": 0,
                "meta/episodes/file_index": 0,
            }
            if writer is not None:
                frames = np.asarray(ep["frames"])
                if len(frames) != t:
                    raise LeRobotFormatError(f"episode {e_i}: {t} states but {len(frames)} frames")
                for f in frames:
                    writer.write(f)
                row.update(
                    {
                        f"videos/{key}/chunk_index": 0,
                        f"videos/{key}/file_index": 0,
                        f"videos/{key}/from_timestamp": video_t,
                        f"videos/{key}/to_timestamp": video_t + t / fps,
                    }
                )
                video_t += t / fps
            ep_rows.append(row)
            index += t
    except BaseException:
        if writer is not None:
            writer.abort()
        raise
    shape = None
    if writer is not None:
        writer.close()
        h, w, c = np.asarray(episodes[0]["frames"]).shape[1:]
        shape = [h + h % 2, w + w % 2, c]  # the mp4's size: yuv420p pads odd sizes by one row/column
    s_all, a_all = np.asarray(cols["observation.state"]), np.asarray(cols["action"])
    features: dict[str, Any] = {
        "observation.state": _vec_feature(s_all, state_names),
        "action": _vec_feature(a_all, action_names),
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        "frame_index": {"dtype": "int64", "shape": [1], "names": None},
        "episode_index": {"dtype": "int64", "shape": [1], "names": None},
        "index": {"dtype": "int64", "shape": [1], "names": None},
        "task_index": {"dtype": "int64", "shape": [1], "names": None},
        "next.reward": {"dtype": "float32", "shape": [1], "names": None},
        "next.done": {"dtype": "bool", "shape": [1], "names": None},
    }
    if shape is not None:
        features[key] = {
            "dtype": "video",
            "shape": shape,
            "names": ["height", "width", "channels"],
            "info": {"video.fps": fps, "video.codec": "h264", "video.pix_fmt": "yuv420p", "has_audio": False},
        }
    table = pa.table(
        {
            "observation.state": pa.array(cols["observation.state"], pa.list_(pa.float32())),
            "action": pa.array(cols["action"], pa.list_(pa.float32())),
            "timestamp": pa.array(cols["timestamp"], pa.float32()),
            **{
                k: pa.array(cols[k], pa.int64())
                for k in ("frame_index", "episode_index", "index", "task_index")
            },
            "next.reward": pa.array(cols["next.reward"], pa.float32()),
            "next.done": pa.array(cols["next.done"], pa.bool_()),
        }
    )
    data_file = root / DATA_PATH.format(chunk_index=0, file_index=0)
    data_file.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, data_file)
    (root / EPISODES_PATH).parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.Table.from_pylist(ep_rows), root / EPISODES_PATH)
    tasks = pd.DataFrame({"task_index": [0]}, index=pd.Index([task], name="task"))
    tasks.to_parquet(root / "meta" / "tasks.parquet")
    stats = {"observation.state": _stats(s_all), "action": _stats(a_all)}
    stats["next.reward"] = _stats(np.asarray(cols["next.reward"]))
    atomic_write_json(root / "meta" / "stats.json", stats)
    info = {
        "codebase_version": VERSION,
        "robot_type": robot_type,
        "total_episodes": len(episodes),
        "total_frames": index,
        "total_tasks": 1,
        "chunks_size": 1000,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 500,
        "fps": fps,
        "splits": {"train": f"0:{len(episodes)}"},
        "data_path": DATA_PATH,
        "video_path": VIDEO_PATH if shape is not None else None,
        "features": features,
    }
    atomic_write_json(root / "meta" / "info.json", info)


def read_lerobot_dataset(root: str | Path, video: bool = True) -> list[dict[str, Any]]:
    """Episodes of a LeRobotDataset v3.0 folder: arrays per feature, frames decoded from the mp4s."""
    pq = require("pyarrow.parquet", "LeRobot datasets")
    root = Path(root)
    info_f = root / "meta" / "info.json"
    if not info_f.is_file():
        raise LeRobotFormatError(f"{root}: no meta/info.json (not a LeRobot dataset)")
    info = json.loads(info_f.read_text())
    if info.get("codebase_version") != VERSION:
        raise LeRobotFormatError(
            f"{info_f}: codebase_version {info.get('codebase_version')!r}, expected {VERSION}"
        )
    data = pq.read_table(sorted((root / "data").glob("chunk-*/file-*.parquet"))).to_pydict()
    eps = pq.read_table(sorted((root / "meta" / "episodes").glob("chunk-*/file-*.parquet"))).to_pylist()
    vkeys = [k for k, f in info["features"].items() if f["dtype"] == "video"] if video else []
    decoded = {}
    for k in vkeys:
        from teachbot.video import read_mp4

        files = {(e[f"videos/{k}/chunk_index"], e[f"videos/{k}/file_index"]) for e in eps}
        decoded[k] = {
            cf: read_mp4(root / info["video_path"].format(video_key=k, chunk_index=cf[0], file_index=cf[1]))
            for cf in files
        }
    fps = float(info["fps"])
    out = []
    for e in sorted(eps, key=lambda e: e["episode_index"]):
        lo, hi = e["dataset_from_index"], e["dataset_to_index"]
        ep: dict[str, Any] = {
            "episode_index": e["episode_index"],
            "tasks": e.get("tasks", []),
            "state": np.asarray(data["observation.state"][lo:hi], np.float32),
            "action": np.asarray(data["action"][lo:hi], np.float32),
            "timestamp": np.asarray(data["timestamp"][lo:hi], np.float32),
        }
        for col, name in (("next.reward", "reward"), ("next.done", "done")):
            if col in data:
                ep[name] = np.asarray(data[col][lo:hi])
        for k in vkeys:
            frames = decoded[k][(e[f"videos/{k}/chunk_index"], e[f"videos/{k}/file_index"])]
            f0 = int(round(e[f"videos/{k}/from_timestamp"] * fps))
            ep[k] = frames[f0 : f0 + (hi - lo)]
        out.append(ep)
    return out


def _deploy_arrays(ep: Any) -> dict[str, Any] | None:
    """A ``deploy`` episode: step 0 is the reset (no action), step k the state after action k-1.
    LeRobot frame t = (state t, the action taken from it, the reward it earned); the final state,
    from which no action was taken, is not a frame. Frames of a camera are not logged by deploy."""
    from teachbot.datasets import read_steps

    rows = [r for r in read_steps(ep.path) if r.get("positions") is not None]
    if len(rows) < 2 or any(r.get("action") is None for r in rows[1:]):
        return None
    return {
        "state": np.asarray([r["positions"] for r in rows[:-1]], np.float32),
        "action": np.asarray([r["action"] for r in rows[1:]], np.float32),
        "reward": np.asarray([r.get("reward") or 0.0 for r in rows[1:]], np.float32),
        "done": np.arange(len(rows) - 1) == len(rows) - 2,
    }


def _record_arrays(ep: Any) -> dict[str, Any] | None:
    """A ``record`` episode: state = joint positions, action = the commanded target (``--drive ik``)
    or else the next step's positions (the motion a teleoperator commanded, as LeRobot's
    teleoperation datasets store it; the last repeats), frames from the episode's PNGs (steps
    without a frame are dropped from an episode with video)."""
    pos = ep.states.get("positions")
    if pos is None or len(pos) < 2:
        return None
    target = ep.states.get("target")
    action = target if target is not None and len(target) == len(pos) else np.vstack([pos[1:], pos[-1:]])
    item: dict[str, Any] = {"state": pos, "action": action}
    if ep.frame_files:
        frames = ep.frames()
        idx = ep.states.get("frame")
        if idx is not None and len(idx) == len(pos):
            keep = np.isfinite(np.asarray(idx, float))
            item = {k: np.asarray(v)[keep] for k, v in item.items()}
            item["frames"] = frames[np.asarray(idx, float)[keep].astype(int)]
        elif len(frames) == len(pos):
            item["frames"] = frames
    return item


def teachbot_episodes(src: str | Path, only: list[str] | None = None) -> tuple[list[dict[str, Any]], float]:
    """(episodes as :func:`write_lerobot_dataset` takes them, fps) of a ``record``/``deploy`` dataset;
    ``only``: those episode folder names. An episode with fewer than two steps is left out."""
    from teachbot.datasets import load_dataset

    eps, fps = [], None
    for ep in load_dataset(src):
        if only is not None and ep.path.name not in only:
            continue
        is_deploy = (ep.path / "steps.jsonl").is_file() and "action" in (
            json.loads((ep.path / "steps.jsonl").open(encoding="utf-8").readline() or "{}")
        )
        item = _deploy_arrays(ep) if is_deploy else _record_arrays(ep)
        if item is None:
            continue
        value = ep.meta.get("fps", 10.0)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < float("inf"):
            raise LeRobotFormatError(
                f"episode meta {str(ep.path / 'meta.json')!r}: fps {value!r} is not a positive number"
            )
        fps = fps or float(value)
        eps.append(item)
    return eps, fps or 10.0


def from_teachbot_dataset(
    src: str | Path,
    out: str | Path,
    task: str = "",
    camera: str = "camera",
    only: list[str] | None = None,
    robot_type: str = "",
    fps: float | None = None,
) -> Path:
    """Convert a ``teachbot record``/``deploy`` dataset (``only``: those episode folders) into a
    new LeRobotDataset v3.0 at ``out``; ``fps``: instead of the one in the episodes' meta.json."""
    eps, ep_fps = teachbot_episodes(src, only)
    if not eps:
        raise LeRobotFormatError(f"{src}: no episode with two or more joint-position steps to convert")
    return write_lerobot_dataset(out, eps, fps or ep_fps, task=task, robot_type=robot_type, camera=camera)


def transitions(episodes: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    """(obs, action, reward, next_obs, terminated) over all episodes, for a replay buffer:
    ``next_obs`` of step t is ``state[t+1]``; an episode's last step is dropped (no next state)."""
    parts: dict[str, list[np.ndarray]] = {
        k: [] for k in ("obs", "action", "reward", "next_obs", "terminated")
    }
    for ep in episodes:
        s, a = np.asarray(ep["state"]), np.asarray(ep["action"])
        r = np.asarray(ep.get("reward", np.zeros(len(s))), np.float32)
        d = np.asarray(ep.get("done", np.zeros(len(s), bool)), bool)
        parts["obs"].append(s[:-1])
        parts["action"].append(a[:-1])
        parts["reward"].append(r[:-1])
        parts["next_obs"].append(s[1:])
        parts["terminated"].append(d[:-1])
    return {k: np.concatenate(v) for k, v in parts.items()}
