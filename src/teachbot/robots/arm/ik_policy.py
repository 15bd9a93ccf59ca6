"""The analytic-IK controller of Deep RL for Robotic Manipulation, Table 4.2: the one IK baseline teachbot uses.

``action_scale`` defaults to arm-reach's 0.15 rad per unit action; pass the task's value.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from teachbot.robots.arm.kinematics import WorkspaceError, ik
from teachbot.robots.arm.model import HOME


class IKPolicy:
    """The analytic-IK baseline of Table 4.2 as an arm-reach policy: each step moves every joint
    ``gain`` x the way towards IK(goal) (the solution nearest the start pose), at most
    ``action_scale`` -- through the same actions, scaling and safety layer as a learned policy.
    gain < 1 because the offsets are taken from the *measured* angles: with a one-step command
    delay (the "real" arm) gain 1 makes e[k+1] = e[k] - e[k-1], which oscillates for ever, while
    gain 0.5 gives roots of modulus 0.71 (settles)."""

    def __init__(self, action_scale: float = 0.15, q_ref: Any = None, gain: float = 0.5):
        self.action_scale = float(action_scale)
        self.gain = float(gain)
        self.q_ref = np.array(HOME if q_ref is None else q_ref, dtype=np.float64)
        self._goal: np.ndarray | None = None
        self._q_goal = np.zeros(4)

    def __call__(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        goal = np.asarray(obs["desired_goal"], dtype=np.float64)
        if self._goal is None or not np.array_equal(goal, self._goal):
            q, ok = ik(goal, q_ref=self.q_ref)
            if not ok:
                raise WorkspaceError(f"goal {goal.tolist()} has no IK solution")
            self._goal, self._q_goal = goal, q
        q_now = np.asarray(obs["observation"][:4], dtype=np.float64)
        step = self.gain * (self._q_goal - q_now) / self.action_scale
        return np.clip(step, -1.0, 1.0).astype(np.float32)

    def act(self, obs: dict[str, np.ndarray], explore: bool = False) -> np.ndarray:
        """The agent interface (``explore`` is ignored: IK is deterministic)."""
        return self(obs)

    def reset(self) -> None:
        """Forget the cached goal (a new episode)."""
        self._goal = None
