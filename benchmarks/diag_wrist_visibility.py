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

No learner runs; about a minute of one core.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
OUT = ROOT / "benchmarks" / "results" / "teach_any_goal" / "wrist_visibility"
WRIST = 0.38  # [rad] the wrist error of the camera set's worst case
CHANGED = 20  # a pixel counts as changed when a channel moves by more than this (0-255)


def measure(goal: np.ndarray, camera_seed: int | None) -> dict[str, Any]:
    from teachbot.perception.demos import CAMERA, ArmCamera, Randomization, goal_configuration
    from teachbot.robots.arm.kinematics import fk_points
    from teachbot.robots.arm.sim import SimArm

    robot = SimArm()
    robot.connect()
    cam = ArmCamera(robot, 64)
    view = CAMERA
    try:
        if camera_seed is not None:
            view = cam.randomize(Randomization(), np.random.default_rng(camera_seed))
        q = goal_configuration(goal)
        robot.reset(q)
        img, tool = cam().astype(int), robot.read().sensors["tool"]
        changed, moved = [], []
        for sign in (1, -1):
            robot.reset(q + [0, 0, 0, sign * WRIST])
            changed.append(int((np.abs(cam().astype(int) - img).max(-1) > CHANGED).sum()))
            moved.append(float(np.linalg.norm(robot.read().sensors["tool"] - tool)))
    finally:
        cam.close()
        robot.close()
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
    OUT.mkdir(parents=True, exist_ok=True)
    atomic_write_json(OUT / "summary.json", {"wrist_rad": WRIST, "changed_threshold": CHANGED, "rows": rows})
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
