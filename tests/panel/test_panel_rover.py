"""The panel's rover link over the serial protocol (the fake rover on a pty): watch, hold-to-move,
the dead-man and the stop; no browser."""

from __future__ import annotations

import time

import numpy as np
import pytest

from teachbot.panel.robot import RoverLink
from teachbot.robots.base import RobotError
from teachbot.robots.rover.fake import FakeRover
from teachbot.robots.rover.serial import SerialRover


@pytest.fixture
def rover():
    fake = FakeRover()
    port = fake.start()
    link = RoverLink(SerialRover(port), "fake rover")
    link.connect()
    link.start()
    yield link, fake
    link.close()
    fake.close()


def _wait(cond, timeout: float = 3.0) -> bool:  # type: ignore[no-untyped-def]
    t_end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > t_end:
            return False
        time.sleep(0.01)
    return True


def test_watch_jog_release_and_stop(rover):
    link, fake = rover
    assert _wait(lambda: link.state is not None)
    snap = link.snapshot()
    assert snap["kind"] == "rover" and len(snap["sensors"]["ultrasonic"]) == 4
    start = np.array(fake.sim.pose[:2])
    link.start_jog("forward", 1, "tab")
    t_end = time.monotonic() + 0.6
    while time.monotonic() < t_end:
        link.beat("tab")
        time.sleep(0.05)
    assert link.release("tab")
    assert np.linalg.norm(np.array(fake.sim.pose[:2]) - start) > 1.0  # it drove (cm)
    assert any(r.startswith("X") for r in fake.received)  # released: a stop went out
    n = len(fake.received)
    link.stop("test")
    assert link.last_stop["ok"] and any(r.startswith("X") for r in fake.received[n:])
    with pytest.raises(RobotError, match="unknown rover direction"):
        link.start_jog("up", 1, "tab")


def test_a_missing_heartbeat_ends_the_drive(rover):
    link, fake = rover
    link.start_jog("left", 1, "tab")  # and then the page goes silent
    assert _wait(lambda: link.jog is None, timeout=2.0)
    assert _wait(lambda: any("no signal from the page" in m["text"] for m in link.messages.items))
    assert any(r.startswith("X") for r in fake.received)
