"""serve-dynamixel: the fake server's REST API over the real-arm backend, on the fake XM430 bus.

Each bus fault (a servo that stops answering, persistent CRC errors, an overload) must end in a
safe stop (the other servos hold: a goal write of the present positions; nothing moves after it)
and a clear message in ``/state``'s ``error``; moves are refused until ``/recover``.
"""

from __future__ import annotations

import time

import httpx
import numpy as np
import pytest

pytest.importorskip("dynamixel_sdk", reason="dynamixel-sdk is the optional [dynamixel] extra")

from teachbot.robots.arm.dynamixel import protocol as P  # noqa: E402
from teachbot.robots.arm.dynamixel.calibration import load_calibration  # noqa: E402
from teachbot.robots.arm.dynamixel.fake_bus import FakeDynamixelBus  # noqa: E402
from teachbot.robots.arm.dynamixel.server import ClientWatchdog, build, real_arm_app  # noqa: E402
from teachbot.robots.arm.model import HOME, JOINT_HIGH, JOINT_LOW  # noqa: E402
from teachbot.robots.arm.rest import RestArm  # noqa: E402
from teachbot.robots.arm.server.app import ServerThread  # noqa: E402
from teachbot.robots.base import RobotError  # noqa: E402

CAL = load_calibration()
TOKEN = "s3cret"
H = {"Authorization": f"Bearer {TOKEN}"}


class Rig:
    def __init__(self, watchdog_s: float = 0.0, watchdog_action: str = "hold", on_fault: str = "hold"):
        self.bus = FakeDynamixelBus(CAL.ids, mounting=CAL, home=HOME)
        self.bus.start()
        self.arm = build(
            self.bus.port, 1_000_000, CAL, on_fault=on_fault, realtime=False, latency_timer_ms=150
        )
        self.wd = ClientWatchdog(self.arm, watchdog_s, watchdog_action) if watchdog_s else None
        self.srv = ServerThread(real_arm_app(self.arm, TOKEN, self.wd)).__enter__()
        self.url = self.srv.url
        self._h: dict | None = None

    def lease(self) -> dict:
        """Headers of this test client as the arm's commander (taken at its first command)."""
        if self._h is None:
            r = httpx.post(self.url + "/lease", json={"client": "rig"}, headers=H, timeout=5)
            r.raise_for_status()
            self._h = {**H, "X-Lease": r.json()["lease"]}
        return self._h

    def state(self) -> dict:
        return httpx.get(self.url + "/state", headers=H, timeout=5).json()

    def move(self, joints, **kw) -> httpx.Response:
        body = {"id": f"m{time.monotonic_ns()}", "joints": list(map(float, joints)), **kw}
        return httpx.post(self.url + "/move", json=body, headers=self.lease(), timeout=5)

    def wait_idle(self, t: float = 5.0) -> dict:
        end = time.monotonic() + t
        while time.monotonic() < end:
            st = self.state()
            if not st["moving"]:
                return st
            time.sleep(0.01)
        raise AssertionError("motion did not end")

    def close(self) -> None:
        self.srv.__exit__(None, None, None)
        if self.wd:
            self.wd.close()
        self.arm.shutdown()
        self.arm.backend.close()
        self.bus.close()


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()


def test_rest_client_drives_the_servos_and_limits_hold(rig):
    arm = RestArm(rig.url, token=TOKEN)
    with arm:
        np.testing.assert_allclose(arm.read().positions, HOME, atol=1e-3)  # started holding, no jump
        arm.move(HOME + np.array([0.2, 0.1, -0.1, 0.05]))
        np.testing.assert_allclose(arm.read().positions, HOME + [0.2, 0.1, -0.1, 0.05], atol=2e-3)
        with pytest.raises(RobotError, match="HTTP 422.*outside joint limits"):
            arm.move(np.array([0.0, 1.6, 0.0, 0.0]))
    assert rig.bus.violations == 0 and rig.bus.goal_writes > 4
    assert httpx.get(rig.url + "/state", timeout=5).status_code == 401  # the token rules are the fake's
    r = httpx.post(rig.url + "/admin/faults", json={"stuck": True}, headers=H, timeout=5)
    assert r.status_code == 403 and "not available on a real arm" in r.text


def _fault_case(rig: Rig, inject, message: str) -> None:
    assert rig.move(HOME + np.array([0.3, 0, 0, 0]), speed=0.5).status_code == 200  # a slow motion
    time.sleep(0.05)
    inject()
    t_end = time.monotonic() + 5
    while time.monotonic() < t_end and not rig.state()["error"]:
        time.sleep(0.02)
    st = rig.state()
    assert st["error"] and message in st["error"], st["error"]
    assert not st["moving"]
    writes = rig.bus.goal_writes
    r = rig.move(HOME)
    assert r.status_code == 409 and message in r.text  # nothing moves until /recover
    time.sleep(0.2)
    assert rig.bus.goal_writes == writes  # safe stop: no goal reached the bus after it


def test_silent_servo_safe_stop_and_recover(rig):
    _fault_case(rig, lambda: rig.bus.mute(12), "servo ID 12 did not answer")
    # still silent
    assert httpx.post(rig.url + "/recover", headers=rig.lease(), timeout=10).status_code == 409
    rig.bus.mute(12, False)
    assert httpx.post(rig.url + "/recover", headers=rig.lease(), timeout=10).status_code == 200
    assert rig.state()["error"] is None and rig.move(HOME).status_code == 200


def test_persistent_crc_errors_safe_stop(rig):
    _fault_case(
        rig, lambda: rig.bus.corrupt_replies(10_000, dxl_id=13), "servo ID 13 answered with a corrupt packet"
    )
    rig.bus._corrupt_out.clear()  # the cable is fixed
    assert httpx.post(rig.url + "/recover", headers=rig.lease(), timeout=10).status_code == 200


def test_overload_safe_stop_others_hold_reboot_on_recover(rig):
    _fault_case(rig, lambda: rig.bus.overload(12), "servo ID 12 reports a hardware error: overload")
    assert not rig.bus.servos[12].torque and all(rig.bus.servos[i].torque for i in (11, 13, 14))
    for i in (11, 13, 14):  # the healthy servos hold their present position
        s = rig.bus.servos[i]
        assert s.get(P.GOAL_POSITION, signed=True) == s.get(P.PRESENT_POSITION, signed=True)
    assert httpx.post(rig.url + "/recover", headers=rig.lease(), timeout=10).status_code == 200
    assert rig.bus.counts["REBOOT"] == 1 and rig.bus.servos[12].torque


@pytest.mark.parametrize("action", ["hold", "torque-off"])
def test_watchdog_stops_the_arm_when_the_client_goes_silent(action):
    rig = Rig(watchdog_s=0.3, watchdog_action=action)
    try:
        assert rig.move(HOME + np.array([0.5, 0, 0, 0]), speed=0.05).status_code == 200  # 10 s motion
        time.sleep(1.0)  # the client vanishes (the server's motion would go on)
        assert rig.wd.trips == 1
        assert not rig.arm.moving
        torques = [rig.bus.servos[i].torque for i in CAL.ids]
        assert torques == ([True] * 4 if action == "hold" else [False] * 4)
    finally:
        rig.close()


def test_random_actions_never_reach_the_bus_outside_the_limits(rig):
    """1,000 random moves (absolute and relative, a third far outside the limits): 0 bus violations.
    (benchmarks/bench_dynamixel_deploy.py runs 10,000 with the MuJoCo arm behind the bus.)"""
    rng = np.random.default_rng(0)
    arm = rig.arm
    span = JOINT_HIGH - JOINT_LOW
    for k in range(1000):
        if k % 2:
            code, _ = arm.move(f"r{k}", rng.uniform(-0.5, 0.5, 4).tolist(), "relative", ticks=1)
        else:
            code, _ = arm.move(f"a{k}", (JOINT_LOW + rng.uniform(-0.3, 1.3, 4) * span).tolist(), ticks=1)
        while arm.moving:
            time.sleep(0.0005)
    assert rig.bus.goal_writes > 500
    assert arm.stats["violations"] > 100  # the server did refuse out-of-limit requests...
    assert rig.bus.violations == 0  # ...and none reached a servo


def test_start_up_outside_the_calibrated_limits_is_refused():
    with FakeDynamixelBus(CAL.ids, mounting=CAL, home=np.array([0.0, 1.7, 0.0, 0.0])) as bus:
        with pytest.raises(
            RobotError, match=r"joint 2 \(servo ID 12\) is at 1.70\d rad, outside the calibrated"
        ):
            build(bus.port, 1_000_000, CAL, realtime=False, latency_timer_ms=150)
        assert not any(s.torque for s in bus.servos.values())  # nothing was switched on
        assert bus.goal_writes == 0


def test_cli_errors_are_one_line_exit_2(capsys, tmp_path):
    from teachbot.cli import main

    assert main(["robot", "serve-dynamixel", "--port", str(tmp_path / "ttyUSB9")]) == 2
    assert "cannot open" in capsys.readouterr().err
    (tmp_path / "c.json").write_text('{"ids": [1, 2]}')
    assert main(["robot", "serve-dynamixel", "--port", "x", "--calibration", str(tmp_path / "c.json")]) == 2
    assert "ids has 2 entries" in capsys.readouterr().err
    assert main(["robot", "serve-dynamixel", "--host", "0.0.0.0", "--port", "x"]) == 2
    assert "without --token" in capsys.readouterr().err


def test_cli_serves_the_fake_bus_and_holds_on_sigterm():
    """``teachbot robot serve-dynamixel --fake-bus``: the real command end to end (realtime pacing)."""
    import os
    import signal
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "teachbot.cli", "robot", "serve-dynamixel", "--fake-bus", "--http-port", "0"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env={**os.environ})
    try:
        lines = [p.stdout.readline() for _ in range(2)]
        assert lines[0].startswith("fake dynamixel bus on /dev/pts/"), lines
        assert lines[1].startswith("dynamixel arm: serving on http://127.0.0.1:"), lines
        url = lines[1].split()[-1]
        with RestArm(url) as arm:
            q0 = arm.read().positions
            np.testing.assert_allclose(q0, HOME, atol=1e-2)  # the MuJoCo arm sags ~5 mrad under gravity
            arm.move(q0 + np.array([0.1, 0.0, 0.0, 0.0]))  # paced at 50 ms per control period
            assert arm.read().positions[0] == pytest.approx(q0[0] + 0.1, abs=5e-3)
    finally:
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=20)
    assert p.returncode == 0 and "stopped (holding position, torque on)" in err


def test_admin_reset_drives_in_validated_moves_and_stop_interrupts_it(rig):
    import threading

    arm = rig.arm
    writes = rig.bus.goal_writes
    st = arm.reset(list(HOME + np.array([0.3, 0.0, 0.0, 0.0])))  # 0.3 rad at 0.5 rad/s: >= 12 ticks
    assert st["positions"][0] == pytest.approx(HOME[0] + 0.3, abs=5e-3)
    assert rig.bus.goal_writes - writes >= 4 * 12 and rig.bus.violations == 0
    with pytest.raises(ValueError, match="bad reset"):
        arm.reset([0.0, 1.6, 0.0, 0.0])  # outside the limits: refused like any move
    arm.backend.arm.reset_speed = 0.01  # slow: 2 rad would take 200 s
    t = threading.Thread(target=arm.reset, args=(list(HOME + np.array([-1.7, 0, 0, 0])),), daemon=True)
    t.start()
    time.sleep(0.3)
    t0 = time.monotonic()
    assert httpx.post(rig.url + "/stop", headers=H, timeout=5).status_code == 200
    assert time.monotonic() - t0 < 5.0  # not blocked by the reset (which would hold it ~200 s)
    t.join(5)
    assert not t.is_alive() and not arm.moving
