"""The arm must not be commanded into its table (issue 16: "no request may move the arm past its
limits"). Joint limits alone allowed it: the 100,000-request fuzz of the MuJoCo arm server saw 10
ticks with a measured joint past its limit by up to 0.11 rad, all with the commanded pose inside
the joint limits. Holding q = (0, 1.5, 1.4, -1.7) from rest pushed joint 3 to 1.685 rad (limit
1.4): the forearm was 7 cm under the table and the contact forced the joint through its stop."""

from __future__ import annotations

import uuid

import numpy as np
import pytest
from hardening_util import Served, wait_idle

from teachbot.robots.arm.kinematics import fk_points
from teachbot.robots.arm.limits import ARM_TABLE, TableWorkspace
from teachbot.robots.arm.model import JOINT_HIGH, JOINT_LOW
from teachbot.robots.arm.rest import FKRestArm
from teachbot.robots.arm.server.app import ServerThread, create_app
from teachbot.robots.arm.server.fake import make_fake_arm

INTO_TABLE = [0.0, 1.5, 1.4, -1.7]  # inside every joint limit; forearm 7 cm under the table
# both ends clear (22 cm and 4 cm up), the straight joint-space path between them is not (-5 cm)
DIP_FROM, DIP_TO = [-0.13, 0.15, -0.65, -0.02], [-2.85, 0.93, 1.13, 1.06]


def test_height_is_the_lowest_link_point_and_the_path_is_checked_in_between():
    q = np.array(INTO_TABLE)
    assert np.all(q >= JOINT_LOW) and np.all(q <= JOINT_HIGH)
    assert ARM_TABLE.height(q) == pytest.approx(fk_points(q)[1:, 2].min())
    assert ARM_TABLE.height(q) < -0.05 and ARM_TABLE.height(np.zeros(4)) > 0.2
    a, b = np.array(DIP_FROM), np.array(DIP_TO)
    assert ARM_TABLE.height(a) > 0.03 and ARM_TABLE.height(b) > 0.03
    k, h = ARM_TABLE.first_violation(a, b[None])
    assert k == 0 and h < -0.04  # the end points alone would have passed
    # already low (after a collision): it may move up, never further down
    low = np.array([0.0, 1.2, 1.2, -1.7])  # 4.5 cm under the table
    up, down = low - [0, 0.3, 0.3, 0], low + [0, 0, 0, 0.7]  # 8.8 cm under: lower still
    assert ARM_TABLE.height(up) > ARM_TABLE.height(low) > ARM_TABLE.height(down)
    assert ARM_TABLE.first_violation(low, up[None]) is None
    assert ARM_TABLE.first_violation(low, down[None]) is not None


def test_limit_stops_at_the_last_clear_point_on_the_way():
    c, t = np.zeros(4), np.array(INTO_TABLE)
    s = ARM_TABLE.limit(c, t)
    frac = np.linalg.norm(s - c) / np.linalg.norm(t - c)
    assert 0.05 < frac < 0.95 and ARM_TABLE.first_violation(c, s[None]) is None
    assert ARM_TABLE.first_violation(c, (c + min(1.0, frac + 0.01) * (t - c))[None]) is not None
    assert np.array_equal(ARM_TABLE.limit(c, np.full(4, 0.1)), np.full(4, 0.1))  # clear: unchanged
    with pytest.raises(ValueError, match="clearance nan"):
        TableWorkspace(clearance=float("nan"))


@pytest.fixture(scope="module")
def arm_served():
    arm = make_fake_arm()
    with ServerThread(create_app(arm)) as srv:
        s = Served(arm, srv)
        yield s
        s.http.close()
    arm.shutdown()


def move(joints, **kw):
    return {"id": uuid.uuid4().hex, "joints": list(joints), "mode": "absolute", **kw}


def test_server_refuses_a_move_into_the_table_and_nothing_moves(arm_served):
    s = arm_served
    s.post("/admin/reset", {"positions": [0.0, 0.0, 0.0, 0.0]})
    before = s.http.get("/state").json()["positions"]
    moves, violations = s.arm.stats["moves"], s.arm.stats["violations"]
    for body in (move(INTO_TABLE), move(INTO_TABLE, speed=1.0)):
        r = s.post("/move", body)
        assert r.status_code == 422 and "table" in r.text, r.text
    s.post("/admin/reset", {"positions": DIP_FROM})
    r = s.post("/move", move(DIP_TO))  # the end pose is clear: the path to it is not
    assert r.status_code == 422 and "table" in r.text
    assert s.arm.stats["moves"] == moves and s.arm.stats["violations"] == violations + 3
    s.post("/admin/reset", {"positions": [0.0, 0.0, 0.0, 0.0]})
    assert np.allclose(s.http.get("/state").json()["positions"], before, atol=0.02)
    r = s.post("/admin/reset", {"positions": INTO_TABLE})
    assert r.status_code in (400, 422) and "table" in r.text


def test_rest_client_shortens_a_step_into_the_table_and_the_arm_stays_within_its_limits(arm_served):
    """What a policy does: a step towards a pose under the table is sent only as far as it is clear
    (no HTTP error mid-episode); measured joints stay within the physical stops' margin."""
    s = arm_served
    s.post("/admin/reset", {"positions": [0.0, 0.0, 0.0, 0.0]})
    s.release_lease()  # the driver below is the commander now
    with FKRestArm(s.url) as arm:
        for _ in range(3):
            arm.command(np.array(INTO_TABLE))
        q = arm.read().positions
    assert ARM_TABLE.height(q) > -0.01  # reached the table, not through it
    assert np.all(q <= JOINT_HIGH + 0.05) and np.all(q >= JOINT_LOW - 0.05)
    assert s.arm.stats["tick_violations"] == 0 and s.arm.stats["state_excursions"] == 0
    wait_idle(s)
