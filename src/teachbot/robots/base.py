"""The robot driver interface: the only code that talks to hardware or a simulator."""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

import numpy as np


class RobotError(RuntimeError):
    """The robot refused, failed or answered nonsense."""


class RobotTimeout(RobotError):
    """The robot did not answer (or did not finish a motion) in time."""


@dataclass
class RobotState:
    """One reading of a robot.

    positions: (n,) joint angles [rad] or positions [m].
    velocities: (n,) their rates.
    efforts: (n,) motor currents [A] or torques [N m], None if the robot has no such sensor.
    sensors: other named readings (sonar, ultrasonic, tool position...).
    frame: the newest camera image (H, W, C) uint8, if a camera is attached.
    timestamp: time.monotonic() of the reading.
    """

    positions: np.ndarray
    velocities: np.ndarray
    efforts: np.ndarray | None = None
    sensors: dict[str, np.ndarray] = field(default_factory=dict)
    frame: np.ndarray | None = None
    timestamp: float = field(default_factory=time.monotonic)


class RobotDriver(ABC):
    """connect / read / command / stop / close, usable as a context manager.

    ``command`` receives a target that the safety layer already made safe; drivers still
    refuse non-finite values themselves (defence in depth).
    """

    n_joints: int

    @abstractmethod
    def connect(self) -> None: ...

    @abstractmethod
    def read(self) -> RobotState: ...

    @abstractmethod
    def command(self, target: np.ndarray, **kwargs: Any) -> None: ...

    @abstractmethod
    def stop(self) -> None:
        """Bring the robot to a safe standstill now. Must not raise for a robot that is already stopped."""

    @abstractmethod
    def close(self) -> None: ...

    def reset(
        self, positions: np.ndarray | None = None, rng: np.random.Generator | None = None
    ) -> RobotState:
        """Move to a start configuration (sims jump there; real robots drive there)."""
        raise NotImplementedError(f"{type(self).__name__} cannot reset itself")

    def __enter__(self) -> RobotDriver:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        try:
            self.stop()
        finally:
            self.close()
