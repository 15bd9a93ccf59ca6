"""``point-reach``: a 2-D point robot reaching a goal; sparse reward; the foundation's tiny env.

Observation (dict): observation = [x, y, vx, vy], achieved_goal = [x, y], desired_goal = goal.
Action in [-1, 1]^2 scaled by ``action_scale`` to a position offset. Reward 0 within
``distance_threshold`` of the goal, -1 otherwise (as Fetch); success = within at the step.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from teachbot.envs.base import Task
from teachbot.envs.topdown import TopDownEnv, check_render_args, draw_point
from teachbot.registry import register
from teachbot.robots.base import RobotDriver, RobotState
from teachbot.robots.spec import make_robot
from teachbot.safety import SafetyLayer, SafetyLimits

BOUND = 1.0


def goal_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.asarray(a) - np.asarray(b), axis=-1)


class PointReachTask(Task):
    def __init__(self, action_scale: float = 0.2, distance_threshold: float = 0.1, fixed_goal: bool = False):
        self.action_scale = action_scale
        self.distance_threshold = distance_threshold
        self.fixed_goal = fixed_goal
        self.goal = np.zeros(2)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        b = np.float32(BOUND)
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(-2 * b, 2 * b, (4,), np.float32),
                "achieved_goal": spaces.Box(-b, b, (2,), np.float32),
                "desired_goal": spaces.Box(-b, b, (2,), np.float32),
            }
        )

    def reset(
        self, robot: RobotDriver, rng: np.random.Generator, options: dict[str, Any] | None
    ) -> RobotState:
        if options and "goal" in options:
            g = np.asarray(options["goal"], float)
            if g.shape != (2,) or not np.isfinite(g).all() or np.any(np.abs(g) > BOUND):
                raise ValueError(f"goal {g} is outside the workspace [-{BOUND}, {BOUND}]^2")
            self.goal = g
        else:
            self.goal = np.array([0.7, 0.5]) if self.fixed_goal else rng.uniform(-0.9, 0.9, 2)
        start = rng.uniform(-0.9, 0.9, 2)
        return robot.reset(start)

    def target(self, action: np.ndarray, state: RobotState) -> np.ndarray:
        return state.positions + self.action_scale * np.asarray(action, float)

    def observe(self, state: RobotState) -> dict[str, np.ndarray]:
        return {
            "observation": np.concatenate([state.positions, state.velocities]).astype(np.float32),
            "achieved_goal": state.positions.astype(np.float32),
            "desired_goal": self.goal.astype(np.float32),
        }

    def compute_reward(self, achieved: np.ndarray, desired: np.ndarray, info: Any = None) -> np.ndarray:
        return -(goal_distance(achieved, desired) > self.distance_threshold).astype(np.float32)

    def reward(self, state: RobotState, obs: Any) -> tuple[float, bool, dict[str, Any]]:
        r = float(self.compute_reward(obs["achieved_goal"], obs["desired_goal"]))
        return (
            r,
            False,
            {"is_success": float(r == 0.0), "distance": float(goal_distance(state.positions, self.goal))},
        )


class PointReachEnv(TopDownEnv):
    """``render_mode="rgb_array"``: :meth:`render` draws the table from above
    (:func:`teachbot.envs.topdown.draw_point`): the goal, its success radius, the point's path."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def _trail_point(self) -> np.ndarray | None:
        return self._state.positions if self._state is not None else None

    def _draw(self) -> np.ndarray:
        assert self._state is not None
        task: PointReachTask = self.task  # type: ignore[assignment]
        q = np.asarray(self._state.positions, float)
        d = float(goal_distance(q, task.goal))
        return draw_point(
            q,
            task.goal,
            task.distance_threshold,
            BOUND,
            path=self._path,
            caption=f"step {self._t}   distance {d:.3f}"
            + ("   success" if d <= task.distance_threshold else ""),
            size=self.render_size,  # type: ignore[arg-type]
        )

    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None
    ) -> np.ndarray:
        return self.task.compute_reward(achieved_goal, desired_goal, info)  # type: ignore[attr-defined]


@register(
    "env", "point-reach", description="2-D point robot reaching a random goal, sparse reward (tiny, fast)"
)
def make_point_reach(
    max_episode_steps: int = 20,
    action_scale: float = 0.2,
    distance_threshold: float = 0.1,
    fixed_goal: bool = False,
    effort_limit: float = 50.0,
    robot: str | dict[str, Any] | RobotDriver | None = None,
    render_mode: str | None = None,
    render_size: tuple[int, int] = (320, 320),
) -> PointReachEnv:
    """``robot``: a point-robot spec (:mod:`teachbot.robots.spec`; default "sim" = ``sim-point``)
    or a driver with 2 positions. ``render_mode="rgb_array"``: top-down frames of ``render_size``
    (height, width) pixels."""
    check_render_args(render_mode, render_size)  # before a robot is opened
    robot = make_robot(robot, "point")
    limits = SafetyLimits(
        low=np.full(2, -BOUND),
        high=np.full(2, BOUND),
        max_delta=np.full(2, action_scale),
        effort_limit=np.full(2, effort_limit),
    )
    task = PointReachTask(action_scale, distance_threshold, fixed_goal)
    return PointReachEnv(robot, task, SafetyLayer(limits), max_episode_steps, render_mode, render_size)
