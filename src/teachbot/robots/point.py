"""A simulated 2-D point robot (a gantry / XY table): position targets, first-order servo dynamics.

It is the foundation's built-in robot: tiny, exact and fast, so the trainer, safety layer and run
directory can be exercised without MuJoCo. Effort = servo gain x position error, so a target far
from the present position draws a large "current" that the safety layer can lock down on.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from teachbot.registry import register
from teachbot.robots.base import RobotDriver, RobotError, RobotState


@register("robot", "sim-point", description="simulated 2-D point robot (XY table), first-order servos")
class SimPointRobot(RobotDriver):
    def __init__(self, gain: float = 0.6, effort_gain: float = 10.0, dim: int = 2):
        if not 0 < gain <= 1:
            raise ValueError(f"gain={gain}: must be in (0, 1]")
        self.n_joints = dim
        self.gain = gain
        self.effort_gain = effort_gain
        self.pos = np.zeros(dim)
        self.vel = np.zeros(dim)
        self.target = np.zeros(dim)
        self.connected = False
        self.command_log: list[np.ndarray] = []  # every target received, for safety audits
        self.keep_log = False

    def connect(self) -> None:
        self.connected = True

    def read(self) -> RobotState:
        if not self.connected:
            raise RobotError("sim-point: read() before connect()")
        effort = self.effort_gain * (self.target - self.pos)
        return RobotState(self.pos.copy(), self.vel.copy(), effort, {})

    def command(self, target: np.ndarray, **kwargs: Any) -> None:
        t = np.asarray(target, dtype=np.float64)
        if t.shape != (self.n_joints,) or not np.isfinite(t).all():
            raise RobotError(f"sim-point: refusing target {t}")
        if self.keep_log:
            self.command_log.append(t.copy())
        self.target = t
        new = self.pos + self.gain * (self.target - self.pos)
        self.vel = new - self.pos
        self.pos = new

    def stop(self) -> None:
        self.target = self.pos.copy()
        self.vel[:] = 0.0

    def close(self) -> None:
        self.connected = False

    def reset(
        self, positions: np.ndarray | None = None, rng: np.random.Generator | None = None
    ) -> RobotState:
        self.connect()
        self.pos = np.zeros(self.n_joints) if positions is None else np.asarray(positions, float).copy()
        self.vel = np.zeros(self.n_joints)
        self.target = self.pos.copy()
        return self.read()
