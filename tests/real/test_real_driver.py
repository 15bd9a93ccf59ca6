"""rest-arm driver against the real fake server over loopback HTTP: reads, moves, retries, no duplicates."""

from __future__ import annotations

import time
import uuid

import httpx
import numpy as np
import pytest

from teachbot.robots.arm.rest import RestArm, RestArmEndpoints
from teachbot.robots.arm.server.app import ServerThread, check_bind, create_app
from teachbot.robots.arm.server.fake import FakeArm
from teachbot.robots.base import RobotError, RobotTimeout
from teachbot.robots.point import SimPointRobot


def test_read_and_moves_reach_targets(point_server):
    with RestArm(point_server.url) as arm:
        assert arm.n_joints == 2
        s = arm.read()
        np.testing.assert_allclose(s.positions, 0.0)
        assert s.efforts is not None and s.efforts.shape == (2,)
        arm.move(np.array([0.4, -0.3]))
        # sim-point servo: error shrinks by 0.4 per tick, the server settles to 2e-3 rad
        np.testing.assert_allclose(arm.read().positions, [0.4, -0.3], atol=2e-3)
        arm.move(np.array([0.1, 0.1]), relative=True)
        np.testing.assert_allclose(arm.read().positions, [0.5, -0.2], atol=4e-3)
        st = arm.status()
        assert st["moving"] is False and st["error"] is None
        arm.gripper(close=True)
        assert arm.read().sensors["gripper"][0] == 0.0
        arm.gripper(close=False)
        assert arm.read().sensors["gripper"][0] == 1.0
    assert point_server.stats()["moves"] == 2


def test_speed_limits_per_tick_motion(point_server):
    with RestArm(point_server.url) as arm:
        arm.move(np.array([0.5, 0.0]), speed=1.0)  # 1 rad/s x 50 ms: 0.05 rad of waypoint per tick
    # 0.5 rad at 0.05 rad/tick needs >= 10 ticks (plus settling), unlimited needs ~7
    assert point_server.stats()["ticks"] >= 10


def test_server_deduplicates_move_ids(point_server):
    body = {"id": uuid.uuid4().hex, "joints": [0.2, 0.2], "mode": "absolute"}
    h = point_server.lease_headers()
    a = httpx.post(point_server.url + "/move", json=body, headers=h).json()
    b = httpx.post(point_server.url + "/move", json=body, headers=h).json()
    assert (a["duplicate"], b["duplicate"]) == (False, True)
    s = point_server.stats()
    assert s["moves"] == 1 and s["duplicates"] == 1


def test_replies_lost_after_the_move_never_duplicate_it(point_server):
    """Dropped connections and 500s *after* the move took effect: the driver asks status, not resends."""
    point_server.faults(drop_rate=0.3, error_rate=0.2, paths=["/move"], seed=3)
    with RestArm(point_server.url) as arm:
        for i in range(30):
            arm.move(np.array([0.02 * i, -0.01 * i]))
        assert arm.calls["move_resends"] == 0
    s = point_server.stats()
    assert s["moves"] == 30 and s["duplicates"] == 0


def test_requests_lost_before_the_move_are_resent_once_with_the_same_id(point_server):
    point_server.faults(lose_rate=0.3, paths=["/move"], seed=4)
    with RestArm(point_server.url) as arm:
        done = 0
        for i in range(30):
            try:
                arm.move(np.array([0.02 * i, 0.0]))
                done += 1
            except RobotError as e:  # lost twice in a row (p = 0.09): refused, never a third blind try
                assert "not confirmed" in str(e)
        resends = arm.calls["move_resends"]
    s = point_server.stats()
    assert resends > 0 and s["moves"] == done and s["duplicates"] == 0


def test_reads_retry_with_backoff_then_fail_clearly(point_server):
    point_server.faults(error_rate=0.4, malformed_rate=0.2, paths=["/state"], seed=5)
    with RestArm(point_server.url, read_retries=6) as arm:
        for _ in range(20):
            assert arm.read().positions.shape == (2,)
        assert arm.calls["read_retries"] > 0
        point_server.faults(malformed_rate=1.0, paths=["/state"])
        t = time.monotonic()
        with pytest.raises(RobotError, match="failed 7 times.*malformed JSON"):
            arm.read()
        # 6 backoffs: 0.05 (1 + 2 + ... + 32) = 3.15 s, plus 7 fast calls
        assert time.monotonic() - t < 4.5


def test_every_call_times_out(point_server):
    point_server.faults(latency_s=1.0)
    arm = RestArm(point_server.url, timeout=0.1, read_retries=1, backoff_s=0.01)
    t = time.monotonic()
    with pytest.raises(RobotTimeout, match="ReadTimeout"):
        arm.connect()
    assert time.monotonic() - t < 1.2  # 2 tries x 0.1 s + backoff (+ load), not 2 x 1.0 s
    arm.close()


def test_motion_that_never_ends_sends_stop_and_times_out(point_server):
    with RestArm(point_server.url, move_timeout=0.4) as arm:
        point_server.faults(stuck=True)
        t = time.monotonic()
        with pytest.raises(RobotTimeout, match="did not finish within 0.40 s; stop sent"):
            arm.move(np.array([0.3, 0.3]))
        assert time.monotonic() - t < 1.0
        assert arm.last_stop_ok and not arm.status()["moving"]
    assert point_server.stats()["stops"] >= 1


def test_overload_error_state_refuses_moves_until_recovered(point_server):
    with RestArm(point_server.url) as arm:
        point_server.faults(overcurrent=9.0)  # > trip_current 8 A: the arm latches "overload"
        s = arm.read()
        assert s.efforts is not None and s.efforts.min() >= 9.0 and "error" in s.sensors
        with pytest.raises(RobotError, match="409.*overload"):
            arm.move(np.array([0.1, 0.1]))
        with pytest.raises(RobotError, match="409.*over-current persists"):
            arm.recover()
        point_server.faults()
        assert "error" not in arm.recover().sensors
        arm.move(np.array([0.1, 0.1]))
    assert point_server.stats()["moves"] == 1


def test_server_counts_limit_violations_it_is_sent(point_server):
    """The counter the 10,000-action test relies on does count: a raw out-of-limit target is refused."""
    with RestArm(point_server.url) as arm:
        with pytest.raises(RobotError, match="422.*outside joint limits"):
            arm.move(np.array([1.5, 0.0]))
        with pytest.raises(RobotError, match="refusing move"):
            arm.move(np.array([np.nan, 0.0]))
    assert point_server.stats()["violations"] == 1


def test_token_required_and_bind_policy():
    arm = FakeArm(SimPointRobot(), np.full(2, -1.0), np.full(2, 1.0))
    try:
        with ServerThread(create_app(arm, token="s3cret")) as srv:
            with pytest.raises(RobotError, match="401"):
                RestArm(srv.url).connect()
            with RestArm(srv.url, token="s3cret") as ok:
                assert ok.n_joints == 2
    finally:
        arm.shutdown()
    check_bind("127.0.0.1", None)
    check_bind("0.0.0.0", "tok")
    with pytest.raises(ValueError, match="without --token"):
        check_bind("0.0.0.0", None)


def test_custom_endpoints_point_the_driver_at_another_api():
    from fastapi import FastAPI

    app = FastAPI()
    got: list[dict] = []

    @app.get("/api/v2/joints")
    def joints() -> dict:
        return {"angles": [0.1, 0.2, 0.3], "amps": [1.0, 1.5, 0.5]}

    @app.put("/api/v2/goal")
    def goal(body: dict) -> dict:
        got.append(body)
        return {"ok": True}

    @app.get("/api/v2/busy")
    def busy() -> dict:
        return {"busy": False, "accepted": [b["cmd"] for b in got]}

    ep = RestArmEndpoints.from_dict(
        {
            "state": "GET /api/v2/joints",
            "positions_key": "angles",
            "currents_key": "amps",
            "move": "PUT /api/v2/goal",
            "status": "GET /api/v2/busy",
            "moving_key": "busy",
            "recent_ids_key": "accepted",
            "id_key": "cmd",
            "joints_key": "target",
        }
    )
    with ServerThread(app) as srv, RestArm(srv.url, endpoints=ep) as arm:
        s = arm.read()
        np.testing.assert_allclose(s.positions, [0.1, 0.2, 0.3])
        np.testing.assert_allclose(s.efforts, [1.0, 1.5, 0.5])
        np.testing.assert_allclose(s.velocities, 0.0)
        cid = arm.move(np.array([0.0, 0.1, 0.2]))
    assert got == [{"cmd": cid, "target": [0.0, 0.1, 0.2], "mode": "absolute"}]
    with pytest.raises(ValueError, match="unknown REST endpoint field"):
        RestArmEndpoints.from_dict({"stat": "GET /x"})
