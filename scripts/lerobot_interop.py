"""Check teachbot's LeRobotDataset v3.0 files against the official ``lerobot`` package, both ways.

Run by ``scripts/lerobot_interop.sh`` (which builds the side venv); each phase runs in its own venv
and writes ``WORK/<phase>.json``; the criteria are in docs/real_robots.md ("LeRobotDataset interop"):

    make WORK            (teachbot venv) record (sim arm, a synthetic camera video, --drive ik) and
                         deploy (ik on the in-process fake arm server), both --format lerobot;
                         WORK/expected.npz holds what was written (teachbot's own arrays)
    check-official WORK  (lerobot venv) load both with lerobot's LeRobotDataset: counts, features,
                         every frame's state/action/reward/done/indices/task, decoded video frames,
                         a delta_timestamps query; then write WORK/official with lerobot's own
                         LeRobotDataset.create / add_frame / save_episode / finalize
    read-official WORK   (teachbot venv) read WORK/official (or --root DIR) with
                         teachbot.lerobot_format.read_lerobot_dataset and transitions
    report WORK OUT      merge the phases into OUT (benchmarks/results/lerobot_interop.json)

The official dataset is a formula (:func:`official_values`), so its reader test
(tests/ux/test_lerobot_official_fixture.py) checks values, not only shapes.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

#: the pass criteria (pre-registered in docs/real_robots.md before the first run)
PREREG = "52cd1d1: the criteria in docs/real_robots.md (LeRobotDataset v3.0), committed before the first run"
MAX_FRAME_MAE = 4.0  # mean |decoded - written| per frame, in 0..255 grey levels (H.264/AV1 are lossy)
KEY = "observation.images.camera"
OFFICIAL_FPS, OFFICIAL_LENGTHS, OFFICIAL_TASKS = 10, (4, 6), ("pick the cube", "place the cube")
OFFICIAL_HW = (24, 32)


def official_values(e: int, t: int) -> dict[str, Any]:
    """Frame t of episode e of the official fixture: every value is a formula of (e, t)."""
    h, w = OFFICIAL_HW
    img = np.zeros((h, w, 3), np.uint8)
    img[..., 0] = 20 * t + 40
    img[..., 1] = 80 * e + 40
    img[..., 2] = 100
    return {
        "observation.state": np.array([e, t, 0.5 * t, -t], np.float32),
        "action": np.array([t / 10, -e], np.float32),
        "next.reward": np.array([-1.0 + t / 10], np.float32),
        "next.done": np.array([t == OFFICIAL_LENGTHS[e] - 1], bool),
        KEY: img,
        "task": OFFICIAL_TASKS[e],
    }


def _usage() -> dict[str, float]:
    r = resource.getrusage(resource.RUSAGE_SELF)
    c = resource.getrusage(resource.RUSAGE_CHILDREN)
    return {"cpu_s": round(r.ru_utime + r.ru_stime + c.ru_utime + c.ru_stime, 2)}


def _save(work: Path, phase: str, res: dict[str, Any]) -> None:
    res.update(_usage(), python=platform.python_version(), load=os.getloadavg())
    (work / f"{phase}.json").write_text(json.dumps(res, indent=1, default=str))
    bad = [c for c in res.get("checks", []) if not c["ok"]]
    for c in res.get("checks", []):
        print(f"  {'ok  ' if c['ok'] else 'FAIL'} {c['name']}: {c['detail']}")
    print(f"{phase}: {len(res.get('checks', [])) - len(bad)}/{len(res.get('checks', []))} checks passed")


class Checks:
    def __init__(self) -> None:
        self.items: list[dict[str, Any]] = []

    def add(self, name: str, ok: bool, detail: Any = "") -> bool:
        self.items.append({"name": name, "ok": bool(ok), "detail": str(detail)})
        return bool(ok)


# -- teachbot side -------------------------------------------------------------------------------


def make(work: Path) -> None:
    import cv2

    from teachbot.cli import main
    from teachbot.lerobot_format import teachbot_episodes

    work.mkdir(parents=True, exist_ok=True)
    cam = work / "cam.avi"  # a camera whose 16 frames differ in every channel (~13 levels per frame)
    w = cv2.VideoWriter(str(cam), cv2.VideoWriter.fourcc(*"MJPG"), 30.0, (33, 25))
    for i in range(16):
        w.write(np.dstack([np.full((25, 33), v, np.uint8) for v in (8 * i + 60, 240 - 16 * i, 16 * i)]))
    w.release()
    rec = work / "record"
    argv = ["record", "--robot", "sim", "--camera", str(cam), "--out", str(rec), "--episodes", "2"]
    argv += ["--steps", "12", "--hz", "30", "--drive", "ik", "--format", "lerobot", "--task", "reach"]
    rc_rec = main(argv)
    dep = work / "deploy"
    argv = ["deploy", "ik", "--robot", "fake", "--episodes", "2", "--out", str(dep), "--format", "lerobot"]
    rc_dep = main(argv + ["--task", "reach the goal"])
    arrays: dict[str, np.ndarray] = {}
    for name, src in (("record", rec), ("deploy", dep / "robot")):
        eps, fps = teachbot_episodes(src)
        arrays[f"{name}/fps"] = np.array(fps)
        for i, e in enumerate(eps):
            for k, v in e.items():
                arrays[f"{name}/{i}/{k}"] = np.asarray(v)
    np.savez(work / "expected.npz", **arrays)
    _save(work, "make", {"rc_record": rc_rec, "rc_deploy": rc_dep, "record": str(rec / "lerobot")})


def read_official(work: Path, root: Path | None) -> None:
    from teachbot.lerobot_format import read_lerobot_dataset, transitions

    root = root or work / "official"
    ck = Checks()
    eps = read_lerobot_dataset(root)
    ck.add(
        "episodes", [len(e["state"]) for e in eps] == list(OFFICIAL_LENGTHS), [len(e["state"]) for e in eps]
    )
    worst = 0.0
    for e_i, ep in enumerate(eps):
        want = [official_values(e_i, t) for t in range(OFFICIAL_LENGTHS[e_i])]
        ck.add(f"ep{e_i} tasks", ep["tasks"] == [OFFICIAL_TASKS[e_i]], ep["tasks"])
        for k, col in (("state", "observation.state"), ("action", "action")):
            ck.add(
                f"ep{e_i} {k}", np.array_equal(ep[k], np.stack([w[col] for w in want])), ep[k][:2].tolist()
            )
        ck.add(
            f"ep{e_i} reward/done",
            np.allclose(ep["reward"], [w["next.reward"][0] for w in want])
            and np.array_equal(ep["done"], [w["next.done"][0] for w in want]),
            (ep["reward"].tolist(), ep["done"].tolist()),
        )
        frames = ep[KEY]
        ok_shape = frames.shape == (OFFICIAL_LENGTHS[e_i], *OFFICIAL_HW, 3)
        mae = (
            [float(np.abs(f.astype(float) - w[KEY]).mean()) for f, w in zip(frames, want)]
            if ok_shape
            else [1e9]
        )
        worst = max(worst, *mae)
        ck.add(
            f"ep{e_i} video frames",
            ok_shape and max(mae) <= MAX_FRAME_MAE,
            f"{frames.shape}, MAE {max(mae):.2f}",
        )
        if ok_shape:  # negative control: each frame against the next frame's formula must miss
            shifted = [float(np.abs(f.astype(float) - w[KEY]).mean()) for f, w in zip(frames[:-1], want[1:])]
            ck.add(
                f"ep{e_i} negative control: shifted frames miss", min(shifted) > MAX_FRAME_MAE, min(shifted)
            )
    tr = transitions(eps)
    n = sum(OFFICIAL_LENGTHS) - len(OFFICIAL_LENGTHS)
    ck.add(
        "transitions",
        tr["obs"].shape == (n, 4) and tr["reward"].shape == (n,),
        {k: v.shape for k, v in tr.items()},
    )
    info = json.loads((root / "meta" / "info.json").read_text())
    codec = info["features"][KEY].get("info", {}).get("video.codec")
    _save(
        work,
        "read_official",
        {"root": str(root), "checks": ck.items, "worst_frame_mae": worst, "codec": codec},
    )


# -- lerobot side --------------------------------------------------------------------------------


def _load(name: str, root: Path, **kw: Any) -> Any:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(f"teachbot/{name}", root=root, **kw)


def check_official(work: Path) -> None:
    import lerobot
    import torch
    from lerobot.utils.import_utils import get_safe_default_video_backend

    exp = dict(np.load(work / "expected.npz"))
    ck = Checks()
    default = get_safe_default_video_backend()  # torchcodec where it finds FFmpeg's libraries, else pyav
    backends = [default] + [b for b in ("pyav",) if b != default]
    roots = {"record": work / "record" / "lerobot", "deploy": work / "deploy" / "robot" / "lerobot"}
    worst = max(_check_datasets(roots, exp, ck, b) for b in backends)
    # negative control: episode 1 pointed at episode 0's part of the video must fail the frame check
    mutant, ck_m = _mutant(roots["record"], work / "mutant"), Checks()
    _check_datasets({"record": mutant}, exp, ck_m, default)
    caught = [c for c in ck_m.items if "every frame" in c["name"] and not c["ok"]]
    ck.add(
        "negative control: a wrong video segment is caught",
        bool(caught),
        caught[0]["detail"] if caught else "",
    )
    official = work / "official"
    try:
        write_official(official)
        ck.add("official writer: LeRobotDataset.create", True, official)
    except Exception as e:  # noqa: BLE001 - the failure is the result
        ck.add("official writer: LeRobotDataset.create", False, f"{type(e).__name__}: {e}")
    res = {"lerobot": lerobot.__version__, "torch": torch.__version__, "video_backends": backends}
    res.update(checks=ck.items, worst_frame_mae=worst)
    _save(work, "check_official", res)


def _mutant(src: Path, dst: Path) -> Path:
    import shutil

    import pyarrow as pa
    import pyarrow.parquet as pq

    shutil.copytree(src, dst)
    f = dst / "meta" / "episodes" / "chunk-000" / "file-000.parquet"
    rows = pq.read_table(f).to_pylist()
    for k in ("from_timestamp", "to_timestamp"):
        rows[1][f"videos/{KEY}/{k}"] = rows[0][f"videos/{KEY}/{k}"]
    pq.write_table(pa.Table.from_pylist(rows), f)
    return dst


def _check_datasets(roots: dict[str, Path], exp: dict[str, np.ndarray], ck: Checks, backend: str) -> float:
    """record's and deploy's datasets through LeRobotDataset, videos decoded by ``backend``;
    returns the worst frame MAE."""
    worst = 0.0
    for name, root in roots.items():
        tag = f"{name} [{backend}]"
        try:
            ds = _load(name, root, video_backend=backend)
        except Exception as e:  # noqa: BLE001 - the failure is the result
            ck.add(f"{tag}: LeRobotDataset loads", False, f"{type(e).__name__}: {e}")
            continue
        n_eps = sum(1 for k in exp if k.startswith(f"{name}/") and k.endswith("/state"))
        lengths = [len(exp[f"{name}/{i}/state"]) for i in range(n_eps)]
        ck.add(f"{tag}: LeRobotDataset loads", True, f"{ds.num_episodes} episodes, {ds.num_frames} frames")
        ck.add(f"{tag}: counts", (ds.num_episodes, ds.num_frames) == (n_eps, sum(lengths)), lengths)
        ck.add(f"{tag}: fps", ds.fps == int(exp[f"{name}/fps"]), ds.fps)
        want_keys = {"observation.state", "action", "next.reward", "next.done"}
        has_video = f"{name}/0/frames" in exp
        if has_video:
            want_keys.add(KEY)
        ck.add(f"{tag}: features", want_keys <= set(ds.features), sorted(ds.features))
        bad: list[str] = []
        i = 0
        for e_i, t_len in enumerate(lengths):
            for t in range(t_len):
                try:
                    item = ds[i]
                except Exception as e:  # noqa: BLE001
                    bad.append(f"ds[{i}]: {type(e).__name__}: {e}")
                    break
                for col, k in (("observation.state", "state"), ("action", "action")):
                    if not np.allclose(item[col].numpy(), exp[f"{name}/{e_i}/{k}"][t], atol=1e-6):
                        bad.append(f"ds[{i}] {col}")
                if (int(item["episode_index"]), int(item["frame_index"]), int(item["index"])) != (e_i, t, i):
                    bad.append(f"ds[{i}] indices {int(item['episode_index'])},{int(item['frame_index'])}")
                if abs(float(item["timestamp"]) - t / ds.fps) > 1e-4:
                    bad.append(f"ds[{i}] timestamp {float(item['timestamp'])}")
                if f"{name}/{e_i}/reward" in exp and not np.isclose(
                    float(item["next.reward"]), exp[f"{name}/{e_i}/reward"][t]
                ):
                    bad.append(f"ds[{i}] next.reward")
                if "task" not in item or not isinstance(item["task"], str):
                    bad.append(f"ds[{i}] task")
                if has_video:
                    img = item[KEY]  # (C, H, W) float in [0, 1]
                    got = (img.permute(1, 2, 0).numpy() * 255.0).round()
                    want = exp[f"{name}/{e_i}/frames"][t].astype(float)
                    hh, ww = want.shape[:2]
                    mae = float(np.abs(got[:hh, :ww] - want).mean()) if got.shape[0] >= hh else 1e9
                    worst = max(worst, mae)
                    if mae > MAX_FRAME_MAE:
                        bad.append(f"ds[{i}] frame MAE {mae:.1f}")
                i += 1
        ck.add(f"{tag}: every frame's values", not bad, bad[:5] or f"{i} frames")
        if has_video:
            dt = 1 / ds.fps  # a policy's query: the previous and the current state and image
            dts = {"observation.state": [-dt, 0.0], KEY: [-dt, 0.0]}
            item = _load(name, root, video_backend=backend, delta_timestamps=dts)[3]
            prev_ok = np.allclose(item["observation.state"][0].numpy(), exp[f"{name}/0/state"][2], atol=1e-6)
            shape_ok = tuple(item[KEY].shape[:2]) == (2, 3)
            ck.add(f"{tag}: delta_timestamps query", prev_ok and shape_ok, tuple(item[KEY].shape))
    return worst


def write_official(root: Path) -> None:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    v0 = official_values(0, 0)
    features = {
        "observation.state": {"dtype": "float32", "shape": (4,), "names": ["e", "t", "half_t", "minus_t"]},
        "action": {"dtype": "float32", "shape": (2,), "names": ["t_tenth", "minus_e"]},
        "next.reward": {"dtype": "float32", "shape": (1,), "names": None},
        "next.done": {"dtype": "bool", "shape": (1,), "names": None},
        KEY: {"dtype": "video", "shape": v0[KEY].shape, "names": ["height", "width", "channels"]},
    }
    ds = LeRobotDataset.create(
        "teachbot/official_tiny", OFFICIAL_FPS, features, root=root, robot_type="openmanipulator-x"
    )
    for e, t_len in enumerate(OFFICIAL_LENGTHS):
        for t in range(t_len):
            ds.add_frame(official_values(e, t))
        ds.save_episode()
    ds.finalize()


def _git_head() -> str:
    import subprocess

    r = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False)
    mine = ["src/teachbot/lerobot_format.py", "src/teachbot/datasets.py", "scripts"]
    mine += [f"src/teachbot/commands/{c}.py" for c in ("record", "deploy", "dataset")]
    dirty = subprocess.run(
        ["git", "status", "--porcelain", "--", *mine], capture_output=True, text=True
    ).stdout
    return r.stdout.strip() + (f" (+ uncommitted: {dirty.split()[1::2]})" if dirty.strip() else "")


def report(work: Path, out: Path) -> None:
    phases = {
        p: json.loads((work / f"{p}.json").read_text()) for p in ("make", "check_official", "read_official")
    }
    checks = [dict(c, phase=p) for p, r in phases.items() for c in r.get("checks", [])]
    res = {
        "what": "teachbot's LeRobotDataset v3.0 vs the official lerobot package, both directions",
        "criteria": f"every check ok; decoded video frames within mean |error| <= {MAX_FRAME_MAE} grey levels",
        "preregistered": PREREG,
        "code_commit": _git_head(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
        "passed": all(c["ok"] for c in checks)
        and phases["make"]["rc_record"] == phases["make"]["rc_deploy"] == 0,
        "n_checks": len(checks),
        "n_failed": sum(not c["ok"] for c in checks),
        "phases": phases,
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=1) + "\n")
    print(f"{out}: passed={res['passed']} ({res['n_checks'] - res['n_failed']}/{res['n_checks']} checks)")


if __name__ == "__main__":
    cmd, work = sys.argv[1], Path(sys.argv[2])
    if cmd == "make":
        make(work)
    elif cmd == "check-official":
        check_official(work)
    elif cmd == "read-official":
        read_official(work, Path(sys.argv[3]) if len(sys.argv) > 3 else None)
    elif cmd == "report":
        report(work, Path(sys.argv[3]))
    else:
        raise SystemExit(f"unknown phase {cmd!r}: make, check-official, read-official, report")
