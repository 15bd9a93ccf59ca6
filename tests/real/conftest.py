"""Fixtures: a real fake-arm HTTP server on a free loopback port (uvicorn on a thread)."""

from __future__ import annotations

import httpx
import numpy as np
import pytest

from teachbot.robots.arm.server.app import ServerThread, create_app
from teachbot.robots.arm.server.fake import FakeArm
from teachbot.robots.point import SimPointRobot


class Served:
    def __init__(self, arm: FakeArm, srv: ServerThread, token: str | None):
        self.arm, self.srv, self.url = arm, srv, srv.url
        self.headers = {"Authorization": f"Bearer {token}"} if token else {}

    def faults(self, **kw) -> None:
        r = httpx.post(self.url + "/admin/faults", json=kw, headers=self.headers, timeout=5)
        r.raise_for_status()

    def lease_headers(self, client: str = "test") -> dict:
        """Headers of a client that holds the arm's control lease (commands need it)."""
        r = httpx.post(self.url + "/lease", json={"client": client}, headers=self.headers, timeout=5)
        r.raise_for_status()
        return {**self.headers, "X-Lease": r.json()["lease"]}

    def stats(self) -> dict:
        return httpx.get(self.url + "/admin/stats", headers=self.headers, timeout=5).json()


@pytest.fixture
def point_server():
    """The fake server over the 2-joint sim-point backend (fast; for driver-level behaviour)."""
    arm = FakeArm(SimPointRobot(), np.full(2, -1.0), np.full(2, 1.0), dt=0.05)
    with ServerThread(create_app(arm)) as srv:
        yield Served(arm, srv, None)
    arm.shutdown()


@pytest.fixture
def arm_server():
    """The fake server over the MuJoCo arm with the perturbed "real" dynamics (arm-reach-real's)."""
    from teachbot.robots.arm.server.fake import make_fake_arm

    arm = make_fake_arm(real=True)
    with ServerThread(create_app(arm)) as srv:
        yield Served(arm, srv, None)
    arm.shutdown()
