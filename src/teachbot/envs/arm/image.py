"""``arm-reach-image``: the sim arm reaching the pose shown in a goal image (Teaching Real Robots §2.3-2.5, Fig. 10).

The whole system of Teaching Real Robots: the env loads a trained embedding model (``teachbot perception
train``), turns every camera frame x_t into a state y_e(x_t), and rewards the latent distance to the
goal image, r = -||y_e(x_t) - y_e(x_goal)||^2 (§2.4). Observation (Fetch-style dict, so PETS's
goal-distance cost and DDPG+HER work unchanged):

* ``observation`` = 4 joint angles + 4 joint velocities (the "joints' angles" of the state, §2.5);
* ``achieved_goal`` = y_e(x_t), the embedding of the newest frame (E values);
* ``desired_goal`` = y_e(x_goal), the embedding of the goal image.

``compute_reward(achieved, desired)`` = -||achieved - desired||^2, vectorised (HER relabels with
it); ``reward="distance"`` gives -||achieved - desired|| instead (our departure: the
squared reward is flat at the goal, so a critic cannot tell 1 cm from 4 cm there; the unsquared
distance keeps a constant slope down to the goal). Either way the reward comes only from images.
``info["distance"]`` is the *true* tool-to-goal distance [m] when the goal's tool position is
known (``goal_xyz``, or ``goal.json`` next to the goal image as written by ``make-demos``), and
``info["is_success"]`` is that distance <= ``distance_threshold``; both NaN otherwise. Reward and
the agent never see the true position: it is for reporting only.

Frames come from the sim arm's offscreen renderer (the perception camera of
:mod:`teachbot.perception.demos`, goal marker hidden) or, with ``camera=SPEC``, from the
buffer-less :mod:`teachbot.robots.camera` (a USB index, file or URL): the first frame grabbed
after each move. Actions, safety and dynamics are arm-reach's (joint offsets of ``action_scale``
rad, joint ranges, max change per command, effort lockdown).

With no ``model``, an *untrained* embedding (seeded, 32x32) stands in, so the env builds with
default arguments (contract tests, smoke runs); the reward is then meaningless and a warning says so.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from teachbot.envs.arm.reach import EFFORT_LIMIT, FIXED_GOAL, arm_safety, goal_distance
from teachbot.envs.base import RobotTaskEnv, Task
from teachbot.registry import register
from teachbot.robots.arm.model import JOINT_HIGH, JOINT_LOW
from teachbot.robots.base import RobotDriver, RobotState


def _goal_xyz_beside(goal_image: str | None) -> np.ndarray | None:
    """The goal tool position from ``goal.json`` beside the image (``make-demos`` writes it)."""
    if not goal_image:
        return None
    p = Path(goal_image).with_suffix(".json")
    if not p.is_file():
        return None
    return np.asarray(json.loads(p.read_text())["goal_xyz"], float)


class ArmImageTask(Task):
    """Reward = latent distance of the newest frame to the goal image; robot-independent."""

    def __init__(
        self,
        latent: Any,
        frame_fn: Any,
        goal_xyz: np.ndarray | None,
        goal_frame_fn: Any,
        action_scale: float = 0.1,
        distance_threshold: float = 0.04,
        start_mode: str = "random",
        bound: float = 1.0,
        reward: str = "squared",
        calibration: Any = None,
        goal_space: str = "embedding",
        explore: float = 0.0,
    ):
        if start_mode not in ("random", "home"):
            raise ValueError(f"start_mode={start_mode!r}: must be 'random' or 'home'")
        if reward not in ("squared", "distance"):
            raise ValueError(f"reward={reward!r}: must be 'squared' or 'distance'")
        self.reward_kind = reward
        #: goal_space="tool": a ToolGoalCalibration (the goal image's tool position, refined by the
        #: robot's own frames); the achieved goal is the tool from the joint readings
        self.calibration, self.goal_space = calibration, goal_space
        #: calibrated goal spaces: before each training episode the arm looks around the pose it
        #: believes the goal image shows (:meth:`_look_around`, ``explore`` [m] ~ its spread at the
        #: tool); 0 for evaluation
        self.explore = float(explore)
        self.latent, self.frame_fn, self.goal_frame_fn = latent, frame_fn, goal_frame_fn
        self.goal_xyz = goal_xyz
        self.action_scale, self.distance_threshold, self.start_mode = (
            float(action_scale),
            float(distance_threshold),
            start_mode,
        )
        e = int(latent.dim) if calibration is None else (3 if goal_space == "tool" else 9)
        self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        jl, jh = (JOINT_LOW - 0.5).astype(np.float32), (JOINT_HIGH + 0.5).astype(np.float32)
        vmax = np.full(4, 100.0, np.float32)
        b = np.float32(bound)
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(
                    np.concatenate([jl, -vmax]), np.concatenate([jh, vmax]), dtype=np.float32
                ),
                "achieved_goal": spaces.Box(-b, b, (e,), np.float32),
                "desired_goal": spaces.Box(-b, b, (e,), np.float32),
            }
        )
        self.bound = float(bound)
        self.goal: np.ndarray | None = (
            None  # y_e(x_goal), made at the first reset (rendering is slow to start)
        )

    def reset(
        self, robot: RobotDriver, rng: np.random.Generator, options: dict[str, Any] | None
    ) -> RobotState:
        from teachbot.perception.demos import random_start
        from teachbot.robots.arm.model import HOME

        if self.calibration is not None:
            if self.calibration.base_goal is None:
                self.calibration.set_goal(self.goal_frame_fn())
            if self.explore > 0:
                self._look_around(robot, rng)
            self.calibration.sync()  # this env's frames so far, and those of the run's other envs
            pose = self.calibration.refine()  # re-estimated at every reset
            self.goal = self._clip(pose[6:9] if self.goal_space == "tool" else pose)
            self.estimate = self.goal.copy()
        elif self.goal is None:
            self.latent.set_goal(self.goal_frame_fn())
            self.goal = self._clip(self.latent.goal)
        options = options or {}
        start = options.get("start", random_start(rng) if self.start_mode == "random" else HOME)
        return robot.reset(np.asarray(start, float), rng=rng)

    #: poses the arm takes around its goal estimate at each training reset (half of them 3x closer)
    LOOKS = 8

    def _look_around(self, robot: RobotDriver, rng: np.random.Generator) -> None:
        """Before a training episode the arm takes LOOKS poses and keeps each frame with its joint
        readings: first the calibration's Gauss-Newton proposal (or the joint angles that fit the
        estimate), then around it (``explore`` / 0.5 rad per joint, every other look a third of
        that). The frames there are what lets a closer match to the goal image be found and the
        image's Jacobian be regressed."""
        from scipy.optimize import least_squares

        from teachbot.perception.calibrate import pose_points
        from teachbot.robots.arm.kinematics import fk_points, ik

        assert self.calibration is not None
        self.calibration.sync()
        pose = self.calibration.refine()
        centre = self.calibration.proposal  # a Gauss-Newton step on the image match, once frames allow
        if centre is None:
            q0, _ = ik(pose[6:9])
            q0 = np.where(np.isfinite(q0), q0, 0.0)
            centre = least_squares(lambda x: pose_points(x) - pose, q0).x
        centre = np.clip(centre, JOINT_LOW, JOINT_HIGH)
        sigma = self.explore / 0.5
        for i in range(self.LOOKS):  # the centre itself, then around it
            spread = 0.0 if i == 0 else (sigma if i % 2 else sigma / 3)
            q = np.clip(centre + rng.normal(0.0, spread, 4), JOINT_LOW, JOINT_HIGH)
            if not (fk_points(q)[:, 2] > 0.03).all():  # a link at the table: not a pose to take
                continue
            state = robot.reset(q)
            frame = state.frame if state.frame is not None else self.frame_fn()
            self.calibration.add(frame, state.positions)

    def target(self, action: np.ndarray, state: RobotState) -> np.ndarray:
        return state.positions + self.action_scale * np.asarray(action, dtype=np.float64)

    def _clip(self, y: np.ndarray) -> np.ndarray:
        return np.clip(y, -self.bound, self.bound).astype(
            np.float32
        )  # normalised embeddings lie inside already

    def observe(self, state: RobotState) -> dict[str, np.ndarray]:
        frame = state.frame if state.frame is not None else self.frame_fn()
        assert self.goal is not None
        if self.calibration is not None:
            from teachbot.perception.calibrate import pose_points

            self.calibration.add(frame, state.positions)
            pose = pose_points(state.positions)  # where the joint readings put joints 3, 4 and the tool
            achieved = self._clip(pose[6:9] if self.goal_space == "tool" else pose)
        else:
            achieved = self._clip(self.latent.encode(frame))
        return {
            "observation": np.concatenate([state.positions, state.velocities]).astype(np.float32),
            "achieved_goal": achieved,
            "desired_goal": self.goal.copy(),
        }

    #: goal_space="pose": the reward reads the tool's 3 of the pose's 9 values (joint 3, joint 4, tool)
    TOOL = slice(6, 9)

    def compute_reward(self, achieved: np.ndarray, desired: np.ndarray, info: Any = None) -> np.ndarray:
        """r = -||y_e(x) - y_e(x_goal)||^2 (Teaching Real Robots §2.4; ``reward="distance"``: -||.||), vectorised.

        With ``goal_space="pose"`` the goals carry the whole pose (joints 3 and 4 and the tool), but the
        reward is the distance of the tool alone: success means the tool at the goal, and the arm is
        redundant (4 joints for 3 coordinates), so poses equally close at the tool can differ by
        centimetres at the wrist -- a reward over all 9 values would rank them by posture. The posture
        stays in the goals for a learner that wants it (``pets-head`` plans on the 9-value distance)."""
        a, b = np.asarray(achieved, np.float64), np.asarray(desired, np.float64)
        if self.goal_space == "pose":
            a, b = a[..., self.TOOL], b[..., self.TOOL]
        d = a - b
        sq = np.sum(d * d, axis=-1)
        return -(np.sqrt(sq) if self.reward_kind == "distance" else sq).astype(np.float32)

    def reward(self, state: RobotState, obs: Any) -> tuple[float, bool, dict[str, Any]]:
        r = float(self.compute_reward(obs["achieved_goal"], obs["desired_goal"]))
        info: dict[str, Any] = {
            "latent_distance": -r if self.reward_kind == "distance" else float(np.sqrt(-r)),
            "distance": float("nan"),
            "is_success": float("nan"),
        }
        if self.calibration is not None:
            info["goal_estimate"] = self.estimate.astype(float).tolist()  # from the goal image
        if self.goal_xyz is not None and "tool" in state.sensors:
            d = float(goal_distance(state.sensors["tool"], self.goal_xyz))
            info.update(distance=d, is_success=float(d <= self.distance_threshold))
        return r, False, info


class ArmImageEnv(RobotTaskEnv):
    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None
    ) -> np.ndarray:
        return self.task.compute_reward(achieved_goal, desired_goal, info)  # type: ignore[attr-defined]

    def close(self) -> None:
        cam = getattr(self, "camera", None)
        calibration = getattr(self.task, "calibration", None)
        try:
            if calibration is not None:
                calibration.sync()  # the last episode's frames reach the file
            super().close()
        finally:
            if cam is not None:
                cam.close()


@register(
    "env",
    "arm-reach-image",
    description="sim arm reaching the pose of a goal image; state = embedding + joints, reward = latent distance",
)
def make_arm_reach_image(
    model: str | None = None,
    goal_image: str | None = None,
    goal_xyz: Any = None,
    start_mode: str = "random",
    max_episode_steps: int = 50,
    action_scale: float = 0.1,
    distance_threshold: float = 0.04,
    camera: Any = None,
    effort_limit: float | None = EFFORT_LIMIT,
    torch_threads: int = 1,
    robot: str | dict[str, Any] | RobotDriver | None = None,
    reward: str = "squared",
    goal_space: str = "embedding",
    calibration: str | None = None,
    explore: float = 0.0,
) -> ArmImageEnv:
    """``model``: a ``teachbot perception train`` model file; ``goal_image``: the goal (png/jpg, or a
    video whose last frame is the goal); ``goal_xyz``: the goal's true tool position for reporting
    (default: ``goal.json`` beside the image; with neither image nor xyz, the arm's FIXED_GOAL pose
    rendered). ``camera``: read frames from this camera instead of the sim renderer: a spec string
    for :func:`teachbot.robots.camera.open_camera`, or a ``BufferlessCamera`` (e.g. a fake).
    ``torch_threads``: torch CPU threads for the encoder (0: leave torch's setting): one thread avoids
    oversubscribing a shared CPU for this one-image forward pass. ``reward``: ``squared`` (Teaching Real Robots,
    -||.||^2) or ``distance`` (-||.||, see the module docstring).

    ``goal_space``: ``embedding`` (the paper's: achieved/desired goals are embeddings of the frame
    and of the goal image), ``pose`` (the achieved goal is the arm's pose, joints 3 and 4 and the
    tool, from the joint readings; the desired goal the pose in the goal image, estimated by the
    model's arm base and refined on the robot's own frames, :mod:`teachbot.perception.calibrate`;
    needs a model with ``base=arm``; the reward reads the tool's values of both) or ``tool`` (as
    ``pose``, the goals the tool position alone). ``calibration``: the ``.npz`` file the frames are kept in
    (shared by a run's envs; None: this env's memory only). ``explore``: with a calibrated goal
    space, before each episode the arm takes a few poses around the one it believes the goal image
    shows, spread about this far [m] (a training env's setting; evaluate with 0)."""
    import torch

    from teachbot.perception.demos import ArmCamera, goal_configuration
    from teachbot.perception.model import EmbeddingConfig, build_model, load_model
    from teachbot.perception.reward import LatentGoal
    from teachbot.perception.video import read_image
    from teachbot.robots.spec import make_robot

    if torch_threads:
        torch.set_num_threads(int(torch_threads))
    if model is None:
        warnings.warn(
            "arm-reach-image without model=: an untrained embedding stands in (smoke tests only)",
            stacklevel=2,
        )
        net = build_model(EmbeddingConfig(image_size=32), seed=0)
    else:
        net = load_model(model)
    robot = make_robot(robot, "arm")  # an arm spec (teachbot.robots.spec), default the sim arm
    size = net.cfg.image_size
    render = ArmCamera(robot, size) if hasattr(robot, "render") else None
    cam = None
    if camera is not None and camera != "":
        from teachbot.robots.camera import open_camera

        cam = open_camera(camera) if isinstance(camera, (str, int)) else camera
        assert cam is not None
        if not cam.running:
            cam.start()
        frame_fn = lambda: cam.read_next(timeout=2.0)[0]  # noqa: E731 - the first frame after the move
    elif render is not None:
        frame_fn = render
    else:
        raise ValueError("arm-reach-image needs a robot that renders, or camera=SPEC")
    gxyz = np.asarray(goal_xyz, float) if goal_xyz is not None else _goal_xyz_beside(goal_image)
    if goal_image is not None:
        img = read_image(goal_image, size)
        goal_frame_fn = lambda: img  # noqa: E731
    else:
        gxyz = np.asarray(FIXED_GOAL, float) if gxyz is None else gxyz
        gq = goal_configuration(gxyz)

        def goal_frame_fn() -> np.ndarray:  # render the goal pose, then leave the arm where it was
            assert render is not None, "no goal_image and a robot that cannot render"
            robot.reset(gq)
            return render()

    latent = LatentGoal(net, None)
    bound = 1.0 if net.cfg.normalize else 1e3
    calib = None
    if goal_space in ("tool", "pose"):
        from teachbot.perception.calibrate import ToolGoalCalibration

        if net.cfg.base != "arm":
            raise ValueError(
                f"goal_space={goal_space!r} needs a perception model with base=arm (its pose layer estimates the "
                f"goal's tool position); this model has base={net.cfg.base!r}"
            )
        calib = ToolGoalCalibration(net.base, calibration)
        bound = 1.0  # [m]: the arm reaches 0.4 m
    elif goal_space != "embedding":
        raise ValueError(f"goal_space={goal_space!r}: must be 'embedding', 'tool' or 'pose'")
    task = ArmImageTask(
        latent, frame_fn, gxyz, goal_frame_fn, action_scale, distance_threshold, start_mode, bound, reward,
        calib, goal_space, explore,
    )  # fmt: skip
    env = ArmImageEnv(robot, task, arm_safety(action_scale, effort_limit), max_episode_steps)
    env.camera = cam  # type: ignore[attr-defined]
    return env
