"""Rendered arm poses with their true tool positions: the data of the ``poses`` score
(:mod:`teachbot.perception.score`) and of the keypoint net's pre-training
(:mod:`teachbot.perception.pretrain`). Three groups (``front``, ``joints``, ``near``): see the
score's module docstring."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from teachbot.interrupt import raise_if_signalled

NEAR = 0.05  # [m] radius of the "near the goal" pairs score


@dataclass(frozen=True)
class PoseSet:
    """Rendered poses: frames (N, S, S, 3) uint8, tool (N, 3) [m], joints (N, 4), group (N,) str."""

    frames: np.ndarray
    tool: np.ndarray
    joints: np.ndarray
    group: np.ndarray
    goal_frame: np.ndarray
    goal_xyz: np.ndarray

    def save(self, path: Any) -> None:
        np.savez_compressed(path, **{k: getattr(self, k) for k in self.__dataclass_fields__})

    @classmethod
    def load(cls, path: Any) -> PoseSet:
        with np.load(path, allow_pickle=False) as z:
            return cls(**{k: z[k] for k in cls.__dataclass_fields__})


def sample_pose_joints(n: int, rng: np.random.Generator, goal: np.ndarray, near: float = NEAR) -> tuple:
    """(joints (n, 4), group (n,)): 40 % ``front``, 40 % ``joints``, 20 % ``near`` (see :mod:`teachbot.perception.score`)."""
    from teachbot.envs.arm.reach import sample_goal
    from teachbot.robots.arm.kinematics import fk_points, ik
    from teachbot.robots.arm.model import JOINT_HIGH, JOINT_LOW

    n_near = max(1, n // 5)
    n_front = (n - n_near) // 2
    n_joint = n - n_near - n_front
    qs: list[np.ndarray] = []
    while len(qs) < n_front:  # ik's pitch grid can miss a goal at the edge of reach: draw again
        q, found = ik(sample_goal("front", rng), n_pitch=361)
        if found:
            qs.append(q)
    joints: list[np.ndarray] = []
    while len(joints) < n_joint:
        q = rng.uniform(JOINT_LOW, JOINT_HIGH, (4 * n_joint, 4))
        pts = fk_points(q)  # (.., 4 points, 3): joints 2-4 and the tool
        ok = (pts[..., 2] > 0.03).all(axis=-1)
        joints.extend(q[ok][: n_joint - len(joints)])
    near_q: list[np.ndarray] = []
    while len(near_q) < n_near:
        d = rng.normal(size=3)
        p = goal + d / np.linalg.norm(d) * near * rng.uniform() ** (1 / 3)
        q, ok = ik(p)
        if ok:
            near_q.append(q)
    group = np.array(["front"] * n_front + ["joints"] * n_joint + ["near"] * n_near)
    return np.stack(qs + joints + near_q), group


def render_poses(
    n: int = 1000,
    size: int = 64,
    seed: int = 0,
    goal: Any = None,
    randomize: Any = None,
    progress: bool = True,
) -> PoseSet:
    """Render ``n`` poses (seeded) and the goal pose with the perception camera.

    ``randomize``: a :class:`teachbot.perception.demos.Randomization` (or None: the clean camera);
    one random appearance per pose, the goal image rendered clean (the user's goal photo is one)."""
    from tqdm import tqdm

    from teachbot.envs.arm.reach import FIXED_GOAL
    from teachbot.perception.demos import arm_camera, goal_configuration

    g = np.asarray(FIXED_GOAL if goal is None else goal, float)
    rng = np.random.default_rng(seed)
    q, group = sample_pose_joints(n, rng, g)
    with arm_camera(size) as (robot, cam):
        robot.reset(goal_configuration(g))
        goal_frame = cam()
        frames, tool = [], []
        rrng = np.random.default_rng([seed, 1])
        for qi in tqdm(q, disable=not progress, desc="rendering poses", unit="pose"):
            raise_if_signalled()  # a Ctrl-C whose first raise a finalizer swallowed
            if randomize is not None:
                cam.randomize(randomize, rrng)
            robot.reset(qi)
            frames.append(cam())
            tool.append(robot.read().sensors["tool"])
    return PoseSet(np.stack(frames), np.stack(tool), q, group, goal_frame, g)


def sample_workspace_joints(n: int, rng: np.random.Generator, near: float = 0.08) -> tuple:
    """(joints (n, 4), group (n,)) covering every goal region alike: 50 % ``front`` (IK of a random
    reachable goal in front of the arm), 30 % ``joints`` (uniform angles, every point above the
    table), 20 % ``near`` (IK of a point within ``near`` of a random goal in front)."""
    from teachbot.envs.arm.reach import sample_goal
    from teachbot.robots.arm.kinematics import fk_points, ik
    from teachbot.robots.arm.model import JOINT_HIGH, JOINT_LOW

    n_front, n_joint = n // 2, (3 * n) // 10
    n_near = n - n_front - n_joint
    out: list[np.ndarray] = []
    while len(out) < n_front:
        q, ok = ik(sample_goal("front", rng), n_pitch=361)
        if ok:
            out.append(q)
    while len(out) < n_front + n_joint:
        q = rng.uniform(JOINT_LOW, JOINT_HIGH, 4)
        if (fk_points(q[None])[0][:, 2] > 0.03).all():
            out.append(q)
    while len(out) < n:
        d = rng.normal(size=3)
        q, ok = ik(sample_goal("front", rng) + d / np.linalg.norm(d) * near * rng.uniform() ** (1 / 3))
        if ok:
            out.append(q)
    return np.stack(out), np.array(["front"] * n_front + ["joints"] * n_joint + ["near"] * n_near)


def render_joint_set(
    joints_group: tuple,
    size: int,
    rng: np.random.Generator,
    randomize: Any,
    clean: float = 0.0,
    progress: bool = True,
) -> PoseSet:
    """Render the poses of ``joints_group`` (from :func:`sample_workspace_joints`): each with a new
    ``randomize`` draw, except a ``clean`` fraction rendered with the clean scene and camera. The
    goal fields hold the fixed goal (these sets train a base; they are not a score's goal)."""
    from tqdm import tqdm

    from teachbot.envs.arm.reach import FIXED_GOAL
    from teachbot.perception.demos import CAMERA, arm_camera, goal_configuration

    q, group = joints_group
    with arm_camera(size) as (robot, cam):
        robot.reset(goal_configuration(np.asarray(FIXED_GOAL, float)))
        goal_frame = cam()
        frames, tool = [], []
        for qi in tqdm(q, disable=not progress, desc="rendering poses", unit="pose"):
            raise_if_signalled()
            if rng.uniform() < clean:
                robot.restore_appearance()
                cam.distractors = []
                cam.set_view(CAMERA)
            else:
                cam.randomize(randomize, rng)
            robot.reset(qi)
            frames.append(cam())
            tool.append(robot.read().sensors["tool"])
    return PoseSet(np.stack(frames), np.stack(tool), q, group, goal_frame, np.asarray(FIXED_GOAL, float))
