"""``arm-reach``: the OpenMANIPULATOR-X reacher of Deep RL for Robotic Manipulation §4.2, on the robot/task/safety split.

* observation = 4 joint angles + 4 joint velocities, achieved_goal = tool xyz, desired_goal =
  target xyz (with the goal, the thesis's 11-d state);
* action in [-1, 1]^4, scaled by ``action_scale`` [rad] to joint offsets from the present angles
  and sent as servo position targets through the safety layer (joint ranges, max change per
  command = ``action_scale``, effort lockdown);
* sparse reward 0 inside a ``distance_threshold`` (4 cm) sphere round the goal, -1 outside
  (§2.1.4); ``info["is_success"]`` = inside at this step (the trainer reads it at episode end);
* goal modes: ``fixed`` (FIXED_GOAL, in front), ``front`` (Eq. 4.1 restricted to the half space
  in front, x >= 0), ``sphere`` (Eq. 4.1: r in [0.18, 0.30] m, theta in [-pi/3, pi/3], phi in
  [0, 2 pi] about the base origin). Sampled goals the IK cannot reach (0.005% of Eq. 4.1, right
  above the joint-1 axis) are re-drawn. ``reset(options={"goal": xyz})`` sets a goal, and one out
  of the workspace raises :class:`WorkspaceError`; ``options={"start": q}`` sets the start angles.

Control: 50 ms per step (5 x 10 ms MuJoCo substeps in one ``mj_step`` call), 50 steps per episode.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from gymnasium import spaces

from teachbot.envs.base import RobotTaskEnv, Task
from teachbot.registry import register
from teachbot.robots.arm.dynamics import DynamicsRanges
from teachbot.robots.arm.kinematics import WorkspaceError, reachable
from teachbot.robots.arm.limits import EFFORT_LIMIT, arm_safety
from teachbot.robots.arm.model import HOME, JOINT_HIGH, JOINT_LOW, N_SUBSTEPS
from teachbot.robots.arm.sim import REAL_N_SUBSTEPS, REAL_TIMESTEP
from teachbot.robots.base import RobotDriver, RobotState
from teachbot.robots.spec import make_robot
from teachbot.safety import SafetyLayer

GoalMode = Literal["fixed", "front", "sphere"]
GOAL_MODES = ("fixed", "front", "sphere")
FIXED_GOAL = np.array([0.17, 0.0, 0.17])  # r = 0.24 m, theta = 45 deg, straight in front
R_RANGE = (0.18, 0.30)
THETA_MAX = np.pi / 3
# Joint offset per unit action [rad] (max change per command). The thesis does not give its
# constant. 0.15 rad / 50 ms lets the analytic-IK baseline reach every Eq. 4.1 goal within the 50
# steps on the sim arm and 97% on the one-step-delayed "real" arm (0.1: 100% / 70%; measured over
# 30 goals), while one joint's step moves the tool at most ~5 cm.
ACTION_SCALE = 0.15
# IK pitch grids for the goal check: a found solution is exact, so a grid never says "reachable"
# wrongly; the coarse grid alone misses 0.04% (sphere) / 0.14% (front) of reachable goals near the
# edge of reach, so those are re-checked on the fine grid
WORKSPACE_N_PITCH = (60, 360)


def goal_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64), axis=-1)


def sample_goal_params(mode: str, rng: np.random.Generator, n: int) -> np.ndarray:
    """n points of Eq. 4.1 (``sphere``) or its front half (``front``), uniform in (r, theta, phi)."""
    r = rng.uniform(*R_RANGE, n)
    if mode == "front":  # theta >= 0 with phi in [-pi/2, pi/2]: x = r sin(theta) cos(phi) >= 0
        th, ph = rng.uniform(0.0, THETA_MAX, n), rng.uniform(-np.pi / 2, np.pi / 2, n)
    else:
        th, ph = rng.uniform(-THETA_MAX, THETA_MAX, n), rng.uniform(0.0, 2 * np.pi, n)
    return np.stack([r * np.sin(th) * np.cos(ph), r * np.sin(th) * np.sin(ph), r * np.cos(th)], axis=-1)


def in_workspace(g: np.ndarray) -> bool:
    """True if the tool can reach the point g (3,) (exact IK within the joint ranges, above the table)."""
    return any(bool(reachable(g[None], n_pitch=n)[0]) for n in WORKSPACE_N_PITCH)


def sample_goal(mode: str, rng: np.random.Generator, fixed_goal: np.ndarray = FIXED_GOAL) -> np.ndarray:
    """One goal of ``mode``; unreachable draws are re-drawn (rare)."""
    if mode == "fixed":
        return np.array(fixed_goal, dtype=np.float64)
    for _ in range(100):
        g = sample_goal_params(mode, rng, 1)[0]
        if in_workspace(g):
            return g
    raise RuntimeError(f"no reachable {mode} goal in 100 draws")  # pragma: no cover - ~1e-430


def check_goal(goal: Any) -> np.ndarray:
    """A goal as 3 finite coordinates [m] inside the workspace (a "x,y,z" string is accepted, as
    ``--set env.fixed_goal=0.1,0.05,0.2`` gives it); WorkspaceError naming it otherwise."""
    if isinstance(goal, str):
        goal = [p.strip() for p in goal.strip("[]() ").split(",")]
    try:
        g = np.asarray(goal, dtype=np.float64)
    except (TypeError, ValueError):
        raise WorkspaceError(f"goal {goal!r}: expected 3 finite coordinates [m]") from None
    if g.shape != (3,) or not np.isfinite(g).all():
        raise WorkspaceError(f"goal {goal!r}: expected 3 finite coordinates [m]")
    if not in_workspace(g):
        raise WorkspaceError(
            f"goal {np.round(g, 4).tolist()} is outside the OpenMANIPULATOR-X workspace (no inverse-kinematics "
            f"solution within the joint ranges above the table; the arm reaches ~0.38 m from its shoulder)"
        )
    return g


class ArmReachTask(Task):
    """Reward, goals and observations of the reacher; robot-independent (sim-arm or a REST arm)."""

    def __init__(
        self,
        goal_mode: str = "sphere",
        action_scale: float = ACTION_SCALE,
        distance_threshold: float = 0.04,
        fixed_goal: Any = None,
        start: Any = None,
    ):
        if goal_mode not in GOAL_MODES:
            raise ValueError(f"goal_mode={goal_mode!r}: must be one of {GOAL_MODES}")
        if not action_scale > 0:
            raise ValueError(f"action_scale={action_scale}: must be > 0 [rad]")
        self.goal_mode = goal_mode
        self.action_scale = float(action_scale)
        self.distance_threshold = float(distance_threshold)
        self.fixed_goal = check_goal(FIXED_GOAL if fixed_goal is None else fixed_goal)
        self.start = np.array(HOME if start is None else start, dtype=np.float64)
        self.goal = self.fixed_goal.copy()
        self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        jl, jh = (JOINT_LOW - 0.5).astype(np.float32), (JOINT_HIGH + 0.5).astype(np.float32)
        vmax = np.full(4, 100.0, np.float32)
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(
                    np.concatenate([jl, -vmax]), np.concatenate([jh, vmax]), dtype=np.float32
                ),
                "achieved_goal": spaces.Box(-1.0, 1.0, (3,), np.float32),
                "desired_goal": spaces.Box(-1.0, 1.0, (3,), np.float32),
            }
        )

    def reset(
        self, robot: RobotDriver, rng: np.random.Generator, options: dict[str, Any] | None
    ) -> RobotState:
        options = options or {}
        if "goal" in options:
            self.goal = check_goal(options["goal"])
        else:
            self.goal = sample_goal(self.goal_mode, rng, self.fixed_goal)
        start = np.asarray(options.get("start", self.start), dtype=np.float64)
        if start.shape != (4,) or np.any(start < JOINT_LOW) or np.any(start > JOINT_HIGH):
            raise ValueError(f"start {start}: expected 4 joint angles inside {JOINT_LOW}..{JOINT_HIGH}")
        if hasattr(robot, "set_goal"):
            robot.set_goal(self.goal)
        return robot.reset(start, rng=rng)

    def target(self, action: np.ndarray, state: RobotState) -> np.ndarray:
        return state.positions + self.action_scale * np.asarray(action, dtype=np.float64)

    def observe(self, state: RobotState) -> dict[str, np.ndarray]:
        return {
            "observation": np.concatenate([state.positions, state.velocities]).astype(np.float32),
            "achieved_goal": np.asarray(state.sensors["tool"], dtype=np.float32),
            "desired_goal": self.goal.astype(np.float32),
        }

    def compute_reward(self, achieved: np.ndarray, desired: np.ndarray, info: Any = None) -> np.ndarray:
        """Vectorised sparse reward (§2.1.4): 0 within distance_threshold of the goal, else -1."""
        return -(goal_distance(achieved, desired) > self.distance_threshold).astype(np.float32)

    def reward(self, state: RobotState, obs: Any) -> tuple[float, bool, dict[str, Any]]:
        d = float(goal_distance(state.sensors["tool"], self.goal))
        return (
            -float(d > self.distance_threshold),
            False,
            {"is_success": float(d <= self.distance_threshold), "distance": d},
        )


class ArmReachEnv(RobotTaskEnv):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        robot: RobotDriver,
        task: ArmReachTask,
        safety: SafetyLayer,
        max_episode_steps: int,
        render_mode: str | None = None,
        render_size: tuple[int, int] = (240, 320),
    ):
        super().__init__(robot, task, safety, max_episode_steps)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode={render_mode!r}: only 'rgb_array' is supported")
        self.render_mode = render_mode
        self.render_size = render_size

    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None
    ) -> np.ndarray:
        return self.task.compute_reward(achieved_goal, desired_goal, info)  # type: ignore[attr-defined]

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        if self.render_mode != "rgb_array":
            return None
        h, w = self.render_size
        return self.robot.render(width=w, height=h)  # type: ignore[attr-defined]


@register(
    "env",
    "arm-reach",
    description="OpenMANIPULATOR-X (MuJoCo) reaching a 3-D goal, sparse reward (Remman 2019, §4.2)",
)
def make_arm_reach(
    goal_mode: str = "sphere",
    max_episode_steps: int = 50,
    action_scale: float = ACTION_SCALE,
    distance_threshold: float = 0.04,
    fixed_goal: Any = None,
    start: Any = None,
    dynamics_randomization: bool = False,
    domain_randomization: bool = False,
    n_substeps: int = N_SUBSTEPS,
    effort_limit: float | None = EFFORT_LIMIT,
    robot: str | dict[str, Any] | RobotDriver | None = None,
    render_mode: str | None = None,
    render_size: tuple[int, int] = (240, 320),
) -> ArmReachEnv:
    """The reacher on an arm, by default the nominal sim arm. ``robot``: an arm spec
    (:mod:`teachbot.robots.spec`: "sim", "sim-real[:SEED]", "rest:URL", a registered robot name, a
    dict config) or a driver. ``dynamics_randomization`` re-draws masses, damping, servo gain,
    friction, noise and a 0/1-step delay every episode (from REAL_RANGES's distribution);
    ``domain_randomization`` re-draws colours/lighting of rendered frames every episode (both, and
    ``n_substeps``, are settings of the sim arm: passed to whichever robot accepts them)."""
    ranges: DynamicsRanges | None = DynamicsRanges() if dynamics_randomization else None
    sim_settings = {
        "randomize": ranges,
        "n_substeps": n_substeps,
        "appearance_randomization": domain_randomization,
    }
    robot = make_robot(robot, "arm", sim_settings)
    task = ArmReachTask(goal_mode, action_scale, distance_threshold, fixed_goal, start)
    return ArmReachEnv(
        robot, task, arm_safety(action_scale, effort_limit), max_episode_steps, render_mode, render_size
    )


@register(
    "env",
    "arm-reach-real",
    description="arm-reach on a perturbed 'real' arm: masses, damping, gain, noise, delay",
)
def make_arm_reach_real(
    real_seed: int = 0, robot: str | dict[str, Any] | RobotDriver | None = None, **kwargs: Any
) -> ArmReachEnv:
    """arm-reach on the stand-in for hardware: dynamics drawn once from REAL_RANGES with ``real_seed``
    (masses +-20%, damping, servo gain, friction), observation noise, a one-step action delay and
    2 ms physics steps (same 50 ms control period). ``robot``: default the ``sim-real`` arm spec
    (any arm spec or driver is accepted, e.g. "sim-real:3")."""
    if "dynamics_randomization" in kwargs:
        raise ValueError("arm-reach-real builds its own perturbed robot (no dynamics_randomization)")
    if kwargs.pop("n_substeps", REAL_N_SUBSTEPS) != REAL_N_SUBSTEPS:
        raise ValueError(
            f"arm-reach-real steps its physics at {REAL_TIMESTEP * 1e3:.0f} ms x {REAL_N_SUBSTEPS}"
        )
    settings = {"real_seed": real_seed, "appearance_randomization": kwargs.get("domain_randomization", False)}
    driver = make_robot(robot, "arm", settings, default="sim-real")
    return make_arm_reach(robot=driver, **kwargs)
