"""The fake REST arm: the arm server (:mod:`teachbot.robots.arm.server.state`) over a simulated arm.

``teachbot robot serve-fake`` serves it with :func:`teachbot.robots.arm.server.app.create_app`, so the
whole real-robot path (driver, env, record, deploy) runs over real HTTP on loopback with no hardware;
fault injection (``/admin/faults``) is described in the state machine's module.
"""

from __future__ import annotations

from typing import Any

from teachbot.robots.arm.limits import ARM_TABLE
from teachbot.robots.arm.server.state import ArmServer


class FakeArm(ArmServer):
    """The arm server over a simulated backend (see :func:`make_fake_arm`); any
    :class:`~teachbot.robots.base.RobotDriver` works as ``backend`` (tests use the sim point)."""


def make_fake_arm(real: bool = False, realtime: bool = False, **kw: Any) -> FakeArm:
    """A FakeArm over the MuJoCo arm driver (``real``: the perturbed "real" dynamics of arm-reach-real)."""
    from teachbot.robots.arm.model import HOME
    from teachbot.robots.arm.rest import sim_arm_backend

    backend, low, high, dt = sim_arm_backend(real)
    kw.setdefault("home", HOME)
    kw.setdefault("workspace", ARM_TABLE)
    return FakeArm(backend, low, high, dt=dt, realtime=realtime, **kw)
