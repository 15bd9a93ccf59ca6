"""``nav-marker``: one Xavier-like robot learning to reach a marker (Lifelong Learning Perspective, §IV).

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

    # one action is "3 s" of robot time (step_s: the filmstrips' clock); videos play it at 2 actions a second
    metadata = {"render_modes": ["rgb_array"], "render_fps": 2, "step_s": 3.0}

    def __init__(
        self,
        room: str = "A",
        marker: str = "fixed",
        obstacles: int = 0,
        max_episode_steps: int = 25,
        marker_index: int = 0,
        marker_choices: tuple[int, ...] | None = None,
        start_bearing: float | None = None,
        render_mode: str | None = None,
        render_size: tuple[int, int] = (300, 360),
        obstacle_size: tuple[float, float] | None = None,
        occlusion: bool | None = None,
    ):
        from teachbot.envs.topdown import check_render_args

        self.render_mode, self.render_size = render_mode, check_render_args(render_mode, render_size)
        self._path: list[np.ndarray] = []
        self._obs: np.ndarray | None = None
        self._last: dict[str, Any] = {}
        self.batch = NavBatch(
            1,
            room=room,
            marker=marker,
            obstacles=obstacles,
            max_steps=max_episode_steps,
            marker_index=marker_index,
            marker_choices=marker_choices,
            start_bearing=start_bearing,
            obstacle_size=obstacle_size,
            occlusion=occlusion,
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
        self._obs, self._last = obs[0], {}
        self._path = [self.batch.pose[0].copy()] if self.render_mode else []
        return obs[0], {"pose": self.batch.pose[0].copy()}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._needs_reset:
            raise RuntimeError("step() before reset() (or after the episode ended)")
        a = validate_action(action, self.action_space)
        obs, r, term, trunc, info = self.batch.step(a.reshape(1))
        done = bool(term[0] or trunc[0])
        self._needs_reset = done
        self._obs = obs[0]
        self._last = {
            "reward": float(r[0]),
            "success": bool(info["is_success"][0]),
            "lost": bool(info["lost"][0]),
        }
        if self.render_mode:
            self._path.append(self.batch.pose[0].copy())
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

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """``render_mode="rgb_array"``: the room from above (:func:`teachbot.envs.topdown.draw_nav`),
        the sonars drawn at the distances of the percept the learner was given."""
        if self.render_mode != "rgb_array":
            return None
        if self._obs is None:
            raise RuntimeError("render() before reset()")
        from teachbot.envs.nav.world import N_SONAR
        from teachbot.envs.topdown import draw_nav

        b, p = self.batch, self.batch.p
        sonar = p.sonar_min * (p.sonar_max / p.sonar_min) ** np.asarray(self._obs[:N_SONAR], float)
        seen = bool(b.visible()[0])
        caption = f"step {int(b.t[0])}  marker {'in view' if seen else 'lost'}"
        if self._last.get("success"):
            caption += "  reached (+100)"
        elif self._last.get("lost"):
            caption += "  (-100)"
        return draw_nav(
            b.room.width,
            b.room.depth,
            b.room.furniture,
            b.obstacles[0],
            b.marker[0],
            b.pose[0],
            sonar,
            p.success_radius,
            p.radius,
            path=self._path,
            marker_seen=seen,
            caption=caption,
            size=self.render_size,  # type: ignore[arg-type]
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
    render_mode: str | None = None,
    render_size: tuple[int, int] = (300, 360),
    obstacle_size: tuple[float, float] | None = None,
    occlusion: bool | None = None,
) -> NavMarkerEnv:
    """``render_mode="rgb_array"``: top-down frames of ``render_size`` (height, width) pixels.
    ``obstacle_size``: (smallest, largest) side of the square obstacles in m (default 0.8-1.1);
    ``occlusion``: obstacles hide the marker from the camera (default: it is seen over them)."""
    return NavMarkerEnv(
        room=room,
        marker=marker,
        obstacles=obstacles,
        max_episode_steps=max_episode_steps,
        marker_index=marker_index,
        render_mode=render_mode,
        render_size=render_size,
        obstacle_size=obstacle_size,
        occlusion=occlusion,
    )
