"""``nav-marker``: one Xavier-like robot learning to reach a marker (seed 002, §IV).

A thin gymnasium wrapper around a :class:`~teachbot.envs.nav.world.NavBatch` of one robot, so the
single env and the vectorised batch share every line of simulation code. Observation: Box(0, 1,
(46,)) = 24 log-scaled sonars, 10 laser values, 12 camera values; action: Discrete(7) from sharp
left (0) through straight (3) to sharp right (6), validated by :func:`teachbot.safety.validate_action`
(the robot's own obstacle-avoidance routine is its safety layer for motion: it slows and turns
away whenever the projected path is blocked, whatever the command). Reward +100 when the robot
halts in front of the marker, -100 when the marker is lost from view, 0 otherwise; episodes are
cut at ``max_episode_steps`` (truncated).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from teachbot.envs.nav.world import N_ACTIONS, OBS_DIM, NavBatch
from teachbot.registry import register
from teachbot.safety import validate_action


class NavMarkerEnv(gym.Env):
    """One robot; see the module docstring. ``batch`` exposes the underlying world (pose, map)."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        room: str = "A",
        marker: str = "fixed",
        obstacles: int = 0,
        max_episode_steps: int = 25,
        marker_index: int = 0,
        marker_choices: tuple[int, ...] | None = None,
        start_bearing: float | None = None,
    ):
        self.batch = NavBatch(
            1,
            room=room,
            marker=marker,
            obstacles=obstacles,
            max_steps=max_episode_steps,
            marker_index=marker_index,
            marker_choices=marker_choices,
            start_bearing=start_bearing,
        )
        self.observation_space = spaces.Box(0.0, 1.0, (OBS_DIM,), np.float32)
        self.action_space = spaces.Discrete(N_ACTIONS)
        self._needs_reset = True

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        # the robot's generator follows gymnasium's np_random: reseeded by ``seed``, else continued
        sub = int(self.np_random.integers(0, 2**63))
        obs = self.batch.reset(seeds=[sub])
        self._needs_reset = False
        return obs[0], {"pose": self.batch.pose[0].copy()}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._needs_reset:
            raise RuntimeError("step() before reset() (or after the episode ended)")
        a = validate_action(action, self.action_space)
        obs, r, term, trunc, info = self.batch.step(a.reshape(1))
        done = bool(term[0] or trunc[0])
        self._needs_reset = done
        return (
            obs[0],
            float(r[0]),
            bool(term[0]),
            bool(trunc[0]),
            {
                "is_success": float(info["is_success"][0]),
                "lost": bool(info["lost"][0]),
                "avoided": bool(info["avoided"][0]),
                "pose": self.batch.pose[0].copy(),
            },
        )


@register(
    "env",
    "nav-marker",
    description="mobile robot with sonar/laser/camera navigating to a marker "
    "(Thrun 1994, 46-d percepts, 7 actions)",
)
def make_nav_marker(
    room: str = "A",
    marker: str = "fixed",
    obstacles: int = 0,
    max_episode_steps: int = 25,
    marker_index: int = 0,
) -> NavMarkerEnv:
    return NavMarkerEnv(
        room=room,
        marker=marker,
        obstacles=obstacles,
        max_episode_steps=max_episode_steps,
        marker_index=marker_index,
    )
