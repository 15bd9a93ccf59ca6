"""Helpers of the panel tests: a robot link with no robot behind it."""

from __future__ import annotations

from typing import Any

import numpy as np

from teachbot.panel.robot import Link
from teachbot.robots.base import RobotState


class StubLink(Link):
    """Answers every read with zeros and counts its halts."""

    kind = "arm"

    def __init__(self) -> None:
        super().__init__()
        self.halts = 0

    def poll(self) -> None:
        self.state = RobotState(np.zeros(4), np.zeros(4), np.zeros(4), {})

    def halt(self) -> bool:
        self.halts += 1
        return True

    def check_axis(self, axis: str) -> None:
        pass

    def jog_step(self, jog: Any) -> str:
        return ""

    def info(self) -> dict[str, Any]:
        return {
            "kind": "arm",
            "url": "stub",
            "joints": ["a", "b", "c", "d"],
            "low": [-1] * 4,
            "high": [1] * 4,
            "axes": [],
        }

    def snapshot(self) -> dict[str, Any]:
        return {"kind": "arm", "ok": True, "positions": [0.0] * 4}
