"""One commander at a time: the arm server's control lease, each move's own outcome, the rover's
exclusive port. Two clients at once, over real HTTP on loopback (and a real pty for the rover)."""

from __future__ import annotations

import threading
import time

import httpx
import numpy as np
import pytest

from teachbot.robots.arm.rest import MoveNotReached, RestArm
from teachbot.robots.arm.server.app import ServerThread, create_app
from teachbot.robots.arm.server.fake import FakeArm
from teachbot.robots.arm.server.state import ControlLease
from teachbot.robots.base import RobotError
from teachbot.robots.point import SimPointRobot


def _arm(**kw) -> FakeArm:
    return FakeArm(SimPointRobot(), np.full(2, -1.0), np.full(2, 1.0), dt=0.05, **kw)


@pytest.fixture
def server():
    arm = _arm()
    with ServerThread(create_app(arm)) as srv:
        yield arm, srv.url
    arm.shutdown()


def test_second_driver_is_refused_naming_the_holder(server):
    arm, url = server
    with RestArm(url, client_name="first") as a:
        with pytest.raises(
            RobotError, match=r"commanded by another client \('first', lease taken .* expires in"
        ):
            RestArm(url, client_name="second").connect()
        a.move(np.array([0.3, -0.2]))  # the holder is unaffected
        assert a.last_move["state"] == "reached" and a.last_move["reached"]
    with RestArm(url, client_name="second") as b:  # released at close: the next client gets it
        b.move(np.array([0.1, 0.1]))
    assert arm.lease.stats["granted"] == 2 and arm.lease.stats["released"] == 2


def test_raw_http_second_client_gets_409_with_retry_after(server):
    _, url = server
    with RestArm(url, client_name="holder"):
        body = {"id": "x1", "joints": [0.5, 0.5]}
        r = httpx.post(url + "/move", json=body)
        assert r.status_code == 409 and r.json()["reason"] == "missing"
        assert "'holder'" in r.json()["detail"] and int(r.headers["retry-after"]) >= 1
        r = httpx.post(url + "/move", json=body, headers={"X-Lease": "forged"})
        assert r.status_code == 409 and r.json()["reason"] == "expired"
        r = httpx.post(url + "/lease", json={"client": "panel"})
        assert r.status_code == 409 and r.json()["holder"]["client"] == "holder"
        info = httpx.get(url + "/lease").json()
        assert info["held"] and info["client"] == "holder" and "lease" not in info
        assert "x1" not in httpx.get(url + "/status").json()["recent_ids"]  # refused: never recorded


def test_two_clients_racing_for_the_lease_exactly_one_wins(server):
    _, url = server
    codes: list[int] = []
    go = threading.Barrier(8)

    def grab(i: int) -> None:
        go.wait()
        codes.append(httpx.post(url + "/lease", json={"client": f"c{i}"}).status_code)

    ts = [threading.Thread(target=grab, args=(i,)) for i in range(8)]
    [t.start() for t in ts]
    [t.join() for t in ts]
    assert sorted(codes) == [200] + [409] * 7


def test_a_waiting_client_gets_control_when_the_holder_releases(server):
    arm, url = server
    a = RestArm(url, client_name="a")
    a.connect()
    a.move(np.array([0.2, 0.2]))
    threading.Timer(0.4, a.close).start()
    t0 = time.monotonic()
    with RestArm(url, client_name="b", lease_wait_s=5.0) as b:
        assert 0.3 < time.monotonic() - t0 < 4.0
        b.move(np.array([-0.2, -0.2]))
        np.testing.assert_allclose(b.read().positions, [-0.2, -0.2], atol=5e-3)
    with pytest.raises(RobotError, match=r"cannot take control \(waited 0.3 s\)"):
        with RestArm(url, client_name="c", lease_wait_s=0.3):
            RestArm(url, client_name="d", lease_wait_s=0.3).connect()


def test_stop_from_any_client_is_accepted_and_the_holder_is_told():
    arm = _arm(realtime=True)  # 50 ms per control period, as a real arm
    with ServerThread(create_app(arm)) as srv, RestArm(srv.url, client_name="holder", speed=0.05) as a:
        cid = a.move(np.array([0.9, 0.0]), wait=False)  # 0.05 rad/s: an 18 s motion
        time.sleep(0.2)
        assert httpx.post(srv.url + "/stop").status_code == 200  # no lease: a stop is always accepted
        with pytest.raises(MoveNotReached, match=r"ended stopped: POST /stop; target \[0.9, 0.0\]"):
            a.wait_idle(cid)
        assert a.last_move["reached"] is False and a.last_move["error_rad"] > 0.5
    arm.shutdown()


def test_a_move_the_server_cuts_short_is_reported_not_finished():
    arm = _arm(max_ticks=10)  # 10 ticks x 50 ms x 1 rad/s = 0.5 rad at most
    with ServerThread(create_app(arm)) as srv, RestArm(srv.url) as a:
        with pytest.raises(MoveNotReached, match=r"ended cut_short: the server's cap of 10 control periods"):
            a.move(np.array([0.9, 0.0]), speed=1.0)
        assert a.last_move["target"] == [0.9, 0.0] and a.last_move["final"][0] == pytest.approx(0.5, abs=0.06)
        a.move(np.array([0.3, 0.0]), speed=1.0)  # within reach: reached
        assert a.last_move["state"] == "reached"
        a.move(np.array([0.9, 0.0]), extra={"ticks": 2})  # an exact-ticks move: told, not an error
        assert a.last_move["state"] == "ticks_done"
    arm.shutdown()
    assert arm.stats["cut_short"] == 1


def test_a_lapsed_lease_is_taken_again_or_the_new_holder_named(server):
    arm, url = server
    clock = [0.0]
    arm.lease.clock = lambda: clock[0]
    with RestArm(url, client_name="sleepy", lease_ttl_s=1.0) as a:
        a.move(np.array([0.1, 0.1]))
        clock[0] += 5.0  # a long pause: the lease lapsed, nobody else took it
        a.move(np.array([0.2, 0.2]))  # taken again transparently
        assert arm.lease.stats["granted"] == 2 and arm.lease.stats["lapsed"] == 1
        clock[0] += 5.0
        r = httpx.post(url + "/lease", json={"client": "newcomer"})
        assert r.status_code == 200
        with pytest.raises(RobotError, match=r"commanded by another client \('newcomer'"):
            a.move(np.array([0.3, 0.3]))
        np.testing.assert_allclose(arm.read()["positions"], [0.2, 0.2], atol=5e-3)  # never moved


def test_two_drivers_with_each_its_own_result_never_a_false_finished(server):
    """The case that used to give both clients "finished" while the arm went to the other's target."""
    arm, url = server
    results: dict[str, object] = {}

    def drive(name: str, target: list[float]) -> None:
        try:
            with RestArm(url, client_name=name, lease_wait_s=10.0) as r:
                for _ in range(5):
                    r.move(np.array(target))
                    results[name] = (r.last_move["reached"], r.read().positions.copy())
        except RobotError as e:  # pragma: no cover - a refusal is an honest result too
            results[name] = e

    ts = [threading.Thread(target=drive, args=(n, t)) for n, t in (("a", [0.5, 0.5]), ("b", [-0.5, -0.5]))]
    [t.start() for t in ts]
    [t.join(30) for t in ts]
    for name, target in (("a", [0.5, 0.5]), ("b", [-0.5, -0.5])):
        reached, pos = results[name]
        assert reached is True
        np.testing.assert_allclose(pos, target, atol=5e-3)  # each client's reading is its own target


def test_release_stops_a_running_motion_and_lease_lapse_stops_it_too():
    lease = ControlLease(clock=lambda: 0.0)
    code, body = lease.acquire("x", 1.0)
    assert code == 200 and lease.holds(body["lease"])
    assert lease.release("nope")[0] == 409 and lease.release(body["lease"])[0] == 200
    arm = _arm()
    try:
        _, b = arm.lease.acquire("holder", 0.5)
        arm.move("slow", [0.9, 0.0], speed=0.01)
        assert arm.release_lease(b["lease"])[0] == 200
        assert not arm.moving and arm.outcome("slow")["why"] == "control lease released"
        _, b = arm.lease.acquire("holder", 0.5)
        arm.realtime = True
        arm.move("slow2", [-0.9, 0.0], speed=0.01)
        time.sleep(1.0)  # the holder went silent past its ttl: the motion is stopped
        assert not arm.moving and arm.outcome("slow2")["why"] == "control lease lapsed"
    finally:
        arm.shutdown()


def test_the_watchdog_counts_only_the_lease_holders_requests():
    pytest.importorskip("dynamixel_sdk")
    from teachbot.robots.arm.dynamixel.server import ClientWatchdog, RealArmGuard

    arm = _arm(realtime=True)
    wd = ClientWatchdog(arm, timeout_s=0.4)  # type: ignore[arg-type]  # only lock/stop/lease are used
    with ServerThread(RealArmGuard(create_app(arm), wd)) as srv:
        h = {"X-Lease": httpx.post(srv.url + "/lease", json={"client": "c"}).json()["lease"]}
        r = httpx.post(srv.url + "/move", json={"id": "m", "joints": [0.9, 0.0], "speed": 0.05}, headers=h)
        assert r.status_code == 200
        t_end = time.monotonic() + 1.5
        while time.monotonic() < t_end:  # a dashboard polls; the commander is silent
            httpx.get(srv.url + "/state")
            time.sleep(0.05)
        assert wd.trips == 1 and not arm.moving
    wd.close()
    arm.shutdown()


def test_rover_port_is_exclusive_a_second_program_is_refused():
    import subprocess
    import sys

    from teachbot.robots.rover.fake import FakeRover
    from teachbot.robots.rover.serial import SerialRover

    probe = (
        "import sys\nfrom teachbot.robots.rover.serial import SerialRover\nfrom teachbot.robots.base import RobotError\n"
        "try:\n    SerialRover(sys.argv[1]).connect()\nexcept RobotError as e:\n    print(e); sys.exit(3)\n"
    )
    with FakeRover() as fake:
        first = SerialRover(fake.port)
        first.connect()
        try:
            p = subprocess.run(
                [sys.executable, "-c", probe, fake.port], capture_output=True, text=True, timeout=60
            )
            assert p.returncode == 3 and "in use by another program" in p.stdout, p.stdout + p.stderr
            assert "one commander at a time" in p.stdout
            first.read()  # the first host is undisturbed (its SEQ window was not restarted)
            assert first.resyncs == 0
            same = SerialRover(fake.port)  # this program's eval env: shares the port
            same.connect()
            same.close()
        finally:
            first.close()
        p = subprocess.run(
            [sys.executable, "-c", probe, fake.port], capture_output=True, text=True, timeout=60
        )
        assert p.returncode == 0, p.stdout + p.stderr  # closed: the next program may connect


def test_one_program_is_one_commander_its_drivers_share_the_lease(server):
    arm, url = server
    train, evaluate = RestArm(url), RestArm(url)  # a training env and its evaluation env
    train.connect()
    evaluate.connect()
    train.move(np.array([0.1, 0.0]))
    evaluate.move(np.array([0.0, 0.1]))
    assert arm.lease.stats["granted"] == 1
    train.close()
    assert httpx.get(url + "/lease").json()["held"]  # still used by the other driver
    evaluate.close()
    assert not httpx.get(url + "/lease").json()["held"]


def test_rover_dropped_without_close_does_not_make_the_port_shared():
    """A driver dropped without close() (its port closed by the garbage collector) no longer counts as
    this process holding the port: the next driver locks it again, so a second program is refused."""
    import gc
    import subprocess
    import sys

    from teachbot.robots.rover.fake import FakeRover
    from teachbot.robots.rover.serial import SerialRover

    probe = (
        "import sys\nfrom teachbot.robots.rover.serial import SerialRover\nfrom teachbot.robots.base import RobotError\n"
        "try:\n    SerialRover(sys.argv[1]).connect()\nexcept RobotError as e:\n    print(e); sys.exit(3)\n"
    )
    with FakeRover() as fake:
        leaked = SerialRover(fake.port)
        leaked.connect()
        del leaked  # never closed
        gc.collect()
        again = SerialRover(fake.port)
        again.connect()
        try:
            p = subprocess.run(
                [sys.executable, "-c", probe, fake.port], capture_output=True, text=True, timeout=60
            )
            assert p.returncode == 3 and "in use by another program" in p.stdout, p.stdout + p.stderr
        finally:
            again.close()
