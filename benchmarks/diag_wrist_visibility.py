"""How much of the goal pose does the camera see? The wrist's visibility at each benchmark goal.

``teach`` reads the goal pose from the goal image by matching it against the arm's own frames
(:mod:`teachbot.perception.calibrate`). A pose the image barely distinguishes from the goal cannot
be told apart by any match. This measures, at the goals of ``bench_teach_goals.py``'s ``any`` and
``fresh`` sets and under its three camera conditions (clean, ``Randomization`` draws 101 and 102),
how many pixels of the 64 x 64 goal image change when only the wrist (joint 4) turns by
``WRIST`` rad from the goal configuration (which moves the tool about 4.8 cm), and the angle
between the gripper (joint 4 -> tool) and the camera's line of sight: a gripper seen end-on
barely changes the image when it tilts.

    python benchmarks/diag_wrist_visibility.py   -> benchmarks/results/teach_any_goal/wrist_visibility.{json,png}

Second part (``ranking``), at the cases where ``teach``'s goal estimate missed (``any`` goal 0 under
the moved cameras, ``fresh`` goal 0 clean) and two goals on the left for contrast: 400 poses
drawn uniformly within +-0.25 rad of the goal configuration per joint (``default_rng(0)``) and the
wrist-turned pose are compared with the goal image by the pixel distance at several resolutions
(the match's 24-px thumbnails, 32 and 48 px, the full 64 px, blurred 0-2 px): does the
wrist-turned pose rank first, and how far is the best-ranked pose's tool from the goal?

No learner runs; about two minutes of one core.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
OUT = ROOT / "benchmarks" / "results" / "teach_any_goal" / "wrist_visibility"
WRIST = 0.38  # [rad] the wrist error of the camera set's worst case
CHANGED = 20  # a pixel counts as changed when a channel moves by more than this (0-255)


@contextlib.contextmanager
def goal_view(
    goal: np.ndarray, camera_seed: int | None
) -> Iterator[tuple[Any, Any, np.ndarray, dict[str, Any]]]:
    """The simulated arm at ``goal``'s pose and the 64-px camera (moved by ``camera_seed``, or the
    default view): yields (robot, camera, the goal's joint angles, the camera's view)."""
    from teachbot.perception.demos import CAMERA, Randomization, arm_camera, goal_configuration

    with arm_camera(64) as (robot, cam):
        view = (
            CAMERA
            if camera_seed is None
            else cam.randomize(Randomization(), np.random.default_rng(camera_seed))
        )
        q = goal_configuration(goal)
        robot.reset(q)
        yield robot, cam, q, view


def measure(goal: np.ndarray, camera_seed: int | None) -> dict[str, Any]:
    from teachbot.robots.arm.kinematics import fk_points

    with goal_view(goal, camera_seed) as (robot, cam, q, view):
        img, tool = cam().astype(int), robot.read().sensors["tool"]
        changed, moved = [], []
        for sign in (1, -1):
            robot.reset(q + [0, 0, 0, sign * WRIST])
            changed.append(int((np.abs(cam().astype(int) - img).max(-1) > CHANGED).sum()))
            moved.append(float(np.linalg.norm(robot.read().sensors["tool"] - tool)))
    az, el = np.radians(view["azimuth"]), np.radians(view["elevation"])
    sight = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    pts = fk_points(q[None])[0]
    grip = pts[3] - pts[2]
    angle = float(np.degrees(np.arccos(abs(grip @ sight) / np.linalg.norm(grip))))
    return {
        "pixels_changed": changed,
        "tool_moved_m": moved,
        "gripper_to_line_of_sight_deg": angle,
    }


#: (set, goal, camera) of the ranking part: the estimate's misses, then two left goals
RANKING_CASES = (
    ("any", 0, "moved-101"),
    ("any", 0, "moved-102"),
    ("fresh", 0, "clean"),
    ("any", 5, "moved-101"),
    ("fresh", 6, "clean"),
)
RESOLUTIONS = ((24, 1.0), (32, 1.0), (48, 1.0), (64, 0.0), (64, 1.0), (64, 2.0))


def ranking(goal: np.ndarray, camera_seed: int | None, n: int = 400) -> dict[str, Any]:
    import cv2

    rng = np.random.default_rng(0)
    with goal_view(goal, camera_seed) as (robot, cam, q, _view):
        goal_img = cam()
        poses = [q + [0, 0, 0, WRIST], q + [0, 0, 0, -WRIST]] + [
            q + rng.uniform(-0.25, 0.25, 4) for _ in range(n)
        ]
        frames, tools = [], []
        for p in poses:
            robot.reset(p)
            frames.append(cam())
            tools.append(robot.read().sensors["tool"])
    dist = np.linalg.norm(np.stack(tools) - goal, axis=1)
    out = {}
    for size, blur in RESOLUTIONS:

        def prep(f: np.ndarray, size: int = size, blur: float = blur) -> np.ndarray:
            x = f.astype(np.float32)
            if size != 64:
                x = cv2.resize(x, (size, size), interpolation=cv2.INTER_AREA)
            return (cv2.GaussianBlur(x, (0, 0), blur) if blur else x).ravel()

        g = prep(goal_img)
        d = np.array([np.linalg.norm(prep(f) - g) for f in frames])
        order = np.argsort(d)
        out[f"{size}px_blur{blur:g}"] = {
            "wrist_turned_rank": int(min(np.flatnonzero(order == 0)[0], np.flatnonzero(order == 1)[0])) + 1,
            "best_tool_error_m": float(dist[order[0]]),
        }
    return {"poses": n + 2, "by_resolution": out}


def main() -> int:
    os.environ.setdefault("MUJOCO_GL", "osmesa")
    from bench_teach_goals import CAMERA_CONDITIONS, any_goals, fresh_goals
    from teachbot.io import atomic_write_json

    rows = []
    for name, goals in (("any", any_goals()), ("fresh", fresh_goals())):
        for k, g in enumerate(goals):
            for cam_name, cs in CAMERA_CONDITIONS:
                r = {"set": name, "goal": k, "goal_xyz": np.round(g, 4).tolist(), "camera": cam_name}
                r["azimuth_deg"] = float(np.degrees(np.arctan2(g[1], g[0])))
                r.update(measure(g, cs))
                rows.append(r)
                print(
                    f"{name} goal {k} ({r['azimuth_deg']:+.0f} deg, {g[2]:.2f} m) {cam_name}: "
                    f"{min(r['pixels_changed'])} px of 4096 change for a {WRIST} rad wrist turn (tool "
                    f"{100 * min(r['tool_moved_m']):.1f} cm); gripper {r['gripper_to_line_of_sight_deg']:.0f} "
                    "deg from the line of sight",
                    flush=True,
                )
    sets, cams = {"any": any_goals(), "fresh": fresh_goals()}, dict(CAMERA_CONDITIONS)
    ranks = []
    for name, k, cam_name in RANKING_CASES:
        r = {"set": name, "goal": k, "camera": cam_name, **ranking(sets[name][k], cams[cam_name])}
        ranks.append(r)
        print(
            f"ranking, {name} goal {k} {cam_name}: "
            + "; ".join(
                f"{res}: wrist-turned pose ranks {v['wrist_turned_rank']}, best {100 * v['best_tool_error_m']:.1f} cm"
                for res, v in r["by_resolution"].items()
            ),
            flush=True,
        )
    OUT.mkdir(parents=True, exist_ok=True)
    atomic_write_json(
        OUT / "summary.json",
        {"wrist_rad": WRIST, "changed_threshold": CHANGED, "rows": rows, "ranking": ranks},
    )
    plot(rows, OUT / "pixels_by_azimuth.png")
    print(f"wrote {OUT / 'summary.json'}")
    return 0


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from teachbot.plots import savefig

    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    for cam, marker in (("clean", "o"), ("moved-101", "^"), ("moved-102", "s")):
        rs = [r for r in rows if r["camera"] == cam]
        ax.scatter(
            [r["azimuth_deg"] for r in rs], [min(r["pixels_changed"]) for r in rs], marker=marker, label=cam
        )
    ax.set(
        xlabel="goal azimuth about joint 1 [deg] (right -, left +)",
        ylabel=f"pixels changed by a {WRIST} rad wrist turn",
        title="the wrist in the 64 x 64 goal image (camera looks along -60 deg)",
    )
    ax.legend(fontsize=7)
    savefig(fig, path)


if __name__ == "__main__":
    raise SystemExit(main())
