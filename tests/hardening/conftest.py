"""Fixtures of the hardening tests: the fake arm server over the 2-joint sim point, on loopback."""

from __future__ import annotations

import numpy as np
import pytest
from hardening_util import Served

from teachbot.robots.arm.server.app import ServerThread, create_app
from teachbot.robots.arm.server.fake import FakeArm
from teachbot.robots.point import SimPointRobot


@pytest.fixture
def served():
    robot = SimPointRobot()
    robot.keep_log = True  # every target the server sent, for the limit audits
    arm = FakeArm(robot, np.full(2, -1.0), np.full(2, 1.0), dt=0.05)
    with ServerThread(create_app(arm)) as srv:
        s = Served(arm, srv)
        yield s
        s.http.close()
    arm.shutdown()
