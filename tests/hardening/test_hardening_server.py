"""Issue 16, server side: every critical and high case of the issue as a regression test, and one
test per medium class (validated before it takes effect, bounded sizes, browser guards, deadline)."""

from __future__ import annotations

import socket
import threading
import time
import uuid

import numpy as np
import pytest
from hardening_util import wait_idle

from teachbot.config import ConfigError
from teachbot.robots.arm.rest import RestArm
from teachbot.robots.arm.server.app import ServerThread, create_app
from teachbot.robots.arm.server.fake import FakeArm
from teachbot.robots.base import RobotError, RobotTimeout
from teachbot.robots.point import SimPointRobot


def move_body(**kw) -> dict:
    return {"id": uuid.uuid4().hex, "joints": [0.5, 0.5], "mode": "absolute", **kw}


def assert_never_left_limits(s) -> None:
    log = np.array(s.arm.backend.command_log) if s.arm.backend.command_log else np.zeros((0, 2))
    assert np.all(np.abs(log) <= 1.0 + 1e-12), f"targets past the limits: {np.abs(log).max()}"
    assert s.arm.stats["tick_violations"] == 0


# -- critical: negative speed ------------------------------------------------------------------
@pytest.mark.parametrize("speed", [-1.0, 0.0, -1e-300, 5e-324])
def test_negative_zero_or_denormal_speed_is_refused_and_moves_nothing(served, speed):
    # before: speed -1 clipped every step to +0.05 rad "inverted", driving every joint past its
    # limit (joint 1 to -3.19 rad); speed 0 meant full speed; 5e-324 x dt underflowed (HTTP 500)
    r = served.post("/move", move_body(speed=speed, mode="relative", joints=[0.9, -0.9]))
    assert r.status_code == 422 and "speed" in r.text
    time.sleep(0.05)
    assert served.arm.stats["moves"] == 0 and served.arm.backend.command_log == []
    assert served.http.get("/state").json()["positions"] == [0.0, 0.0]


def test_client_refuses_negative_speed_itself(served):
    with pytest.raises(ConfigError, match="speed=-1"):
        RestArm(served.url, speed=-1)
    with RestArm(served.url) as arm, pytest.raises(RobotError, match="speed -1"):
        arm.move(np.array([0.2, 0.2]), speed=-1)
    with pytest.raises(ConfigError, match="speed"):  # arm-reach-rest passes speed to the driver
        from teachbot.registry import make_env

        make_env("arm-reach-rest", url="http://127.0.0.1:9", speed=-1.0)
    assert served.arm.stats["moves"] == 0


def test_valid_speed_limits_each_waypoint(served):
    r = served.post("/move", move_body(speed=1.0))  # 1 rad/s x 50 ms = 0.05 rad per tick
    assert r.status_code == 200
    wait_idle(served)
    log = np.array(served.arm.backend.command_log)
    steps = np.abs(np.diff(np.vstack([[0.0, 0.0], log]), axis=0))
    assert steps.max() <= 0.05 + 1e-12 and len(log) >= 10  # 0.5 rad / 0.05 = 10 waypoints
    np.testing.assert_allclose(log[9], [0.5, 0.5])
    assert_never_left_limits(served)


# -- high: bad /admin/faults must not disable /stop --------------------------------------------
@pytest.mark.parametrize(
    "faults",
    [
        {"overcurrent": "x"},
        {"latency_s": "0.1"},
        {"drop_rate": 2.0},
        {"overcurrent": float("nan")},
        {"bogus": 1},
    ],
)
def test_bad_faults_are_refused_and_stop_keeps_working(served, faults):
    import json

    before = dict(served.http.get("/admin/stats").json()["faults"])
    r = served.raw("/admin/faults", json.dumps(faults))  # NaN goes out as the NaN token
    assert r.status_code == 422
    assert served.http.get("/admin/stats").json()["faults"] == before  # nothing applied
    assert served.post("/stop").status_code == 200  # before: 500 on every call until restart
    assert served.http.get("/state").status_code == 200
    assert served.post("/move", move_body()).status_code == 200
    wait_idle(served)


def test_partly_valid_faults_change_nothing(served):
    r = served.post("/admin/faults", {"latency_s": 0.2, "drop_rate": 0.5, "overcurrent": -3})
    assert r.status_code == 422
    f = served.http.get("/admin/stats").json()["faults"]
    assert f["latency_s"] == 0.0 and f["drop_rate"] == 0.0


# -- high: NaN speed / bad overcurrent must not kill the motion thread --------------------------
def test_nan_speed_and_bad_overcurrent_leave_the_motion_thread_alive(served):
    assert served.raw("/move", '{"id": "a1", "joints": [0.3, 0.3], "speed": NaN}').status_code == 422
    assert served.raw("/admin/faults", '{"overcurrent": Infinity}').status_code == 422
    assert served.post("/admin/faults", {"overcurrent": [1]}).status_code == 422
    assert served.arm.worker.is_alive()
    # before: later moves were acknowledged (200) and never ran; now they run to the target
    assert served.post("/move", move_body(joints=[0.3, -0.3])).status_code == 200
    st = wait_idle(served)
    np.testing.assert_allclose(st["positions"], [0.3, -0.3], atol=2e-3)
    assert served.post("/stop").status_code == 200 and served.post("/admin/reset").status_code == 200


class FlakyPoint(SimPointRobot):
    """A backend whose 3rd command raises (a servo bus error in the middle of a motion)."""

    def __init__(self):
        super().__init__()
        self.calls = 0

    def command(self, target, **kw):
        self.calls += 1
        if self.calls == 3:
            raise RuntimeError("bus error")
        super().command(target, **kw)


def test_motion_thread_survives_a_backend_exception():
    arm = FakeArm(FlakyPoint(), np.full(2, -1.0), np.full(2, 1.0))
    try:
        assert arm.move("m1", [0.5, 0.5])[0] == 200
        t_end = time.monotonic() + 5
        while arm.error is None and time.monotonic() < t_end:
            time.sleep(0.005)
        assert "motion fault: RuntimeError: bus error" in arm.error and not arm.moving
        assert arm.worker.is_alive() and arm.stats["motion_faults"] == 1
        assert arm.stop() == (200, {"stopped": True})
        assert arm.move("m2", [0.1, 0.1])[0] == 409  # error latched until recover
        assert arm.recover()[0] == 200 and arm.move("m3", [0.1, 0.1])[0] == 200
        while arm.moving and time.monotonic() < t_end:
            time.sleep(0.005)
        np.testing.assert_allclose(arm.state.positions, [0.1, 0.1], atol=2e-3)
    finally:
        arm.shutdown()


# -- medium classes ----------------------------------------------------------------------------
def test_refused_move_does_not_record_its_id(served):
    body = move_body(id="resend-1", speed="fast")
    assert served.post("/move", body).status_code == 422
    body["speed"] = 2.0  # the corrected resend must run, not be answered "duplicate"
    r = served.post("/move", body)
    assert r.status_code == 200 and r.json() == {"id": "resend-1", "duplicate": False}
    wait_idle(served)
    assert served.arm.stats["moves"] == 1


@pytest.mark.parametrize(
    "body",
    [
        {"id": "x", "joints": [0.1, 0.1, 0.1]},
        {"id": "x", "joints": [0.1, "0.1"]},
        {"id": "x", "joints": [True, 0.1]},
        {"id": 7, "joints": [0.1, 0.1]},
        {"id": "a" * 65, "joints": [0.1, 0.1]},
        {"id": "x", "joints": [0.1, 0.1], "ticks": 0},
        {"id": "x", "joints": [0.1, 0.1], "ticks": 10**9},
        {"id": "x", "joints": [0.1, 0.1], "mode": "sideways"},
        {"id": "x", "joints": [0.1, 0.1], "tick": 1},
        {"id": "x", "joints": [1.5, 0.0]},
    ],
)
def test_every_bad_move_is_refused_without_effect(served, body):
    r = served.post("/move", body)
    assert r.status_code == 422 and len(r.content) < 400  # no huge echo of the input
    assert served.arm.stats["moves"] == 0 and served.arm.recent == {}
    assert served.http.get("/state").json()["positions"] == [0.0, 0.0]


def test_admin_reset_refuses_positions_outside_the_limits(served):
    assert served.post("/admin/reset", {"positions": [5.0, 0.0]}).status_code == 422
    assert served.post("/admin/reset", {"positions": [0.2]}).status_code == 422
    assert served.http.get("/state").json()["positions"] == [0.0, 0.0]
    assert served.post("/admin/reset", {"positions": [0.2, -0.2]}).json()["positions"] == [0.2, -0.2]


def test_sizes_are_bounded(served):
    big = '{"id": "x", "joints": [' + ", ".join(["0.1"] * 5000) + "]}"
    assert served.raw("/move", big).status_code == 413
    assert served.http.get("/camera.jpg", params={"w": 100000, "h": 10}).status_code == 422
    for i in range(300):
        served.arm.move(f"id{i}", [0.0, 0.0], ticks=1)
    assert len(served.arm.recent) == 256  # the remembered ids stay bounded


def test_browser_requests_cannot_drive_the_arm(served):
    body = '{"id": "b1", "joints": [0.5, 0.5]}'
    # a CORS-less "simple" POST from a web page: text/plain or form content type, an Origin header
    assert served.raw("/move", body, ctype="text/plain").status_code == 415
    assert served.raw("/move", body, ctype="application/x-www-form-urlencoded").status_code == 415
    assert served.raw("/move", body, origin="http://evil.example").status_code == 403
    assert served.raw("/move", body, **{"sec-fetch-site": "cross-site"}).status_code == 403
    # DNS rebinding: the page's own host name in Host, on a tokenless (loopback-only) server
    assert served.raw("/move", body, host="evil.example:8765").status_code == 421
    assert served.arm.stats["moves"] == 0


def test_tick_audit_counts_a_planner_that_leaves_the_limits(served):
    """The counter the fuzz relies on does count: force an inverted speed past the validation."""
    with served.arm.wake:
        served.arm._target, served.arm._speed = np.array([0.5, 0.5]), -1.0  # what speed=-1 did
        served.arm._ticks_left, served.arm.moving = 40, True
        served.arm.wake.notify_all()
    wait_idle(served)
    assert served.arm.stats["tick_violations"] > 0  # counted ...
    assert np.abs(np.array(served.arm.backend.command_log)).max() <= 1.0  # ... and clamped


def test_client_deadline_covers_the_whole_call():
    """A server that trickles its reply (a byte every 50 ms) must not stretch a 0.3 s call."""
    lsock = socket.socket()
    lsock.bind(("127.0.0.1", 0))
    lsock.listen(4)
    stop = threading.Event()

    def trickle() -> None:
        while not stop.is_set():
            try:
                lsock.settimeout(0.2)
                c, _ = lsock.accept()
            except OSError:
                continue
            c.recv(4096)
            c.sendall(b"HTTP/1.1 200 OK\r\ncontent-type: application/json\r\ncontent-length: 400\r\n\r\n")
            for _ in range(80):
                if stop.is_set():
                    break
                try:
                    c.sendall(b" ")
                except OSError:
                    break
                time.sleep(0.05)
            c.close()

    th = threading.Thread(target=trickle, daemon=True)
    th.start()
    arm = RestArm(f"http://127.0.0.1:{lsock.getsockname()[1]}", timeout=0.3, read_retries=0)
    try:
        t = time.monotonic()
        with pytest.raises(RobotTimeout, match="deadline"):
            arm.connect()
        assert time.monotonic() - t < 1.5  # per-read timeouts would wait the whole 4 s trickle
    finally:
        arm.close()
        stop.set()
        th.join(3)
        lsock.close()


def test_token_still_guards_every_call_and_non_loopback_hosts_need_it():
    arm = FakeArm(SimPointRobot(), np.full(2, -1.0), np.full(2, 1.0))
    with ServerThread(create_app(arm, token="s3cret")) as srv:
        import httpx

        assert httpx.post(srv.url + "/stop").status_code == 401
        h = {"Authorization": "Bearer s3cret", "host": "robot.lan:8765"}  # a token server may be named
        assert httpx.post(srv.url + "/stop", headers=h).status_code == 200
    arm.shutdown()
