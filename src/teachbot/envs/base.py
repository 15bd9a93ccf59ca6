"""Env = robot + task + safety (the openai_ros split), as a ``gymnasium.Env``.

* the **robot** (a :class:`~teachbot.robots.base.RobotDriver`) reads sensors and moves;
* the **task** turns readings into observations, rewards, termination and goals;
* the **safety layer** validates every action and filters every command.

Goal-conditioned envs return Fetch-style dict observations (``observation``, ``achieved_goal``,
``desired_goal``) and expose a vectorised ``compute_reward(achieved, desired, info)``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import gymnasium as gym
import numpy as np

from teachbot.robots.base import RobotDriver, RobotState
from teachbot.safety import SafetyLayer, validate_action


class Task(ABC):
    """Reward, termination and goals of one job, independent of which robot does it."""

    observation_space: gym.Space
    action_space: gym.Space

    @abstractmethod
    def reset(
        self, robot: RobotDriver, rng: np.random.Generator, options: dict[str, Any] | None
    ) -> RobotState: ...

    @abstractmethod
    def target(self, action: np.ndarray, state: RobotState) -> np.ndarray:
        """The robot target this action asks for (before the safety filter)."""

    @abstractmethod
    def observe(self, state: RobotState) -> Any: ...

    @abstractmethod
    def reward(self, state: RobotState, obs: Any) -> tuple[float, bool, dict[str, Any]]:
        """(reward, terminated, info) for the state reached."""


class RobotTaskEnv(gym.Env):
    """A gymnasium env made of a robot driver, a task and a safety layer."""

    metadata = {"render_modes": []}

    def __init__(self, robot: RobotDriver, task: Task, safety: SafetyLayer, max_episode_steps: int):
        self.robot, self.task, self.safety = robot, task, safety
        self.observation_space = task.observation_space
        self.action_space = task.action_space
        self.max_episode_steps = max_episode_steps
        self._t = 0
        self._state: RobotState | None = None
        self.robot.connect()

    @property
    def robot_state(self) -> RobotState | None:
        """The robot's newest reading (after the last reset/step; None before the first reset).

        Loggers (``teachbot deploy``, annotation, experiments) read joint angles, currents and
        sensors here instead of reaching into the env."""
        return self._state

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        self.safety.reset()
        self._t = 0
        self._state = self.task.reset(self.robot, self.np_random, options)
        return self.task.observe(self._state), {}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self._state is None:
            raise RuntimeError("step() before reset()")
        a = validate_action(action, self.action_space)
        safe = self.safety.filter(self.task.target(a, self._state), self._state.positions)
        self.robot.command(safe)
        self._state = self.robot.read()
        self._t += 1
        obs = self.task.observe(self._state)
        reward, terminated, info = self.task.reward(self._state, obs)
        if self.safety.check_effort(self._state.efforts):
            self.robot.stop()
            terminated = True
            info["lockdown"] = True
            info["lockdown_reason"] = self.safety.lockdown_reason
        truncated = self._t >= self.max_episode_steps and not terminated
        return obs, float(reward), bool(terminated), bool(truncated), info

    def close(self) -> None:
        try:
            self.robot.stop()
        finally:
            self.robot.close()
