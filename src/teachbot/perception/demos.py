"""Scripted reaching demonstrations of the simulated arm, rendered offscreen and written as videos.

Each demo starts from a varied configuration (the analytic IK of a random reachable tool position
in front of the arm, seeded) and moves in joint space along a minimum-jerk profile
s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 to the goal configuration IK(goal), arriving at the last
frame. Every command goes through the arm's safety layer. Frames come from :class:`ArmCamera`:
a fixed free camera closer to the arm than the scene's ``workspace`` camera (at 64x64 the arm
would be ~15 px there), without shadows (6x faster on CPU), with the green goal marker hidden (the goal is given by an image here,
so a marker would leak it into the frames).

Written next to the videos: ``goal.png`` (the goal configuration rendered; the last frame of
every demo), ``goal.json`` (goal tool xyz and joint angles, so envs can report the true error) and
``demos.json`` (start angles per video).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from teachbot.io import atomic_write_json

CAMERA = {"lookat": (0.08, 0.0, 0.12), "distance": 0.75, "azimuth": -60.0, "elevation": -30.0}


class ArmCamera:
    """Renders a :class:`~teachbot.robots.arm.sim.SimArm` from the perception camera, marker hidden."""

    def __init__(self, robot: Any, size: int = 64, hide_goal_marker: bool = True):
        import mujoco

        import teachbot.robots.arm.sim  # noqa: F401  (sets MUJOCO_GL=osmesa before mujoco loads)

        self.robot, self.size = robot, int(size)
        # Shadows cost ~85 % of an osmesa frame (74 -> 12 ms at 64x64 on this CPU); the demos and the
        # env both render through this class, so frames stay alike.
        robot.model.light_castshadow[:] = 0
        if hide_goal_marker:
            gid = mujoco.mj_name2id(robot.model, mujoco.mjtObj.mjOBJ_GEOM, "goal_marker")
            if gid >= 0:
                robot.model.geom_rgba[gid, 3] = 0.0
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = CAMERA["lookat"]
        cam.distance, cam.azimuth, cam.elevation = CAMERA["distance"], CAMERA["azimuth"], CAMERA["elevation"]
        self.cam = cam

    def __call__(self) -> np.ndarray:
        return self.robot.render(width=self.size, height=self.size, camera=self.cam)


def min_jerk(n: int) -> np.ndarray:
    """s(tau) for tau = 0, 1/(n-1), ..., 1: 0 -> 1 with zero velocity and acceleration at both ends."""
    tau = np.linspace(0.0, 1.0, n)
    return 10 * tau**3 - 15 * tau**4 + 6 * tau**5


def goal_configuration(goal: np.ndarray) -> np.ndarray:
    from teachbot.robots.arm.kinematics import ik

    q, ok = ik(np.asarray(goal, float))
    if not ok:
        raise ValueError(f"goal {np.round(goal, 3).tolist()} is not reachable by the arm")
    return q


def random_start(rng: np.random.Generator) -> np.ndarray:
    """A varied, safe start: IK of a random reachable tool position in front of the arm."""
    from teachbot.envs.arm.reach import sample_goal
    from teachbot.robots.arm.kinematics import ik

    return ik(sample_goal("front", rng))[0]


def render_demo(
    robot: Any, camera: ArmCamera, start: np.ndarray, goal_q: np.ndarray, frames: int
) -> np.ndarray:
    """Drive ``robot`` from ``start`` to ``goal_q`` through the safety layer; (frames, S, S, 3) uint8.

    The servos lag the profile a little, so the last frame is near (not exactly at) the goal pose;
    ``make_demos`` records the final tool error of each demo."""
    from teachbot.envs.arm.reach import arm_safety

    safety = arm_safety(action_scale=0.1)
    state = robot.reset(start)
    out = [camera()]
    s = min_jerk(frames)
    for k in range(1, frames):
        want = start + s[k] * (goal_q - start)
        robot.command(safety.filter(want, state.positions))
        state = robot.read()
        out.append(camera())
    return np.stack(out)


def make_demos(
    out: str | Path,
    n: int = 10,
    frames: int = 100,
    size: int = 64,
    seed: int = 0,
    suffix: str = ".mp4",
    goal: Any = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Write ``n`` demos ``demo_000<suffix>`` ... into ``out``; returns what ``demos.json`` holds."""
    from tqdm import tqdm

    from teachbot.envs.arm.reach import FIXED_GOAL
    from teachbot.perception.video import write_image, write_video
    from teachbot.robots.arm.sim import SimArm

    if n < 1 or frames < 3:
        raise ValueError(f"n={n}, frames={frames}: need n >= 1 and frames >= 3")
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    g = np.asarray(FIXED_GOAL if goal is None else goal, float)
    gq = goal_configuration(g)
    robot = SimArm()
    robot.connect()
    cam = ArmCamera(robot, size)
    rng = np.random.default_rng(seed)
    info: dict[str, Any] = {
        "goal_xyz": g.tolist(),
        "goal_joints": gq.tolist(),
        "frames": frames,
        "size": size,
        "seed": seed,
        "videos": [],
        "starts": [],
        "final_error_m": [],
    }
    for i in tqdm(range(n), disable=not progress, desc="rendering demos", unit="video"):
        start = random_start(rng)
        video = render_demo(robot, cam, start, gq, frames)
        name = f"demo_{i:03d}{suffix}"
        write_video(d / name, video)
        info["videos"].append(name)
        info["starts"].append(start.tolist())
        info["final_error_m"].append(float(np.linalg.norm(robot.read().sensors["tool"] - g)))
    robot.reset(gq)
    write_image(d / "goal.png", cam())
    atomic_write_json(d / "goal.json", {"goal_xyz": g.tolist(), "goal_joints": gq.tolist()})
    info["goal_image"] = str(d / "goal.png")
    atomic_write_json(d / "demos.json", info)
    robot.close()
    return info
