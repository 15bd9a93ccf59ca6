"""Deadlines that hold: a driver's timeout bounds the whole request (connect, headers, body),
against servers that drip their status line and headers, drip the body, or never answer."""

from __future__ import annotations

import socket
import threading
import time

import httpx
import numpy as np
import pytest

from teachbot.robots.arm.rest import RestArm
from teachbot.robots.arm.rest_transport import deadline, deadline_transport
from teachbot.robots.base import RobotError, RobotTimeout

BODY = b'{"positions": [0.0, 0.0], "velocities": [0.0, 0.0], "moving": false, "recent_ids": []}'
HEAD = b"HTTP/1.1 200 OK\r\ncontent-type: application/json\r\ncontent-length: %d\r\n\r\n" % len(BODY)


class Dripper:
    """A TCP server that answers every request byte by byte (``what``: "headers" drips the status
    line and headers, then would send the body; "body" sends the headers, then drips the body;
    "silent" reads the request and never answers)."""

    def __init__(self, what: str, every_s: float = 0.1):
        self.what, self.every_s = what, every_s
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(16)
        self.sock.settimeout(0.1)
        self.stop = threading.Event()
        self.conns = 0
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.sock.getsockname()[1]}"

    def _serve(self) -> None:
        while not self.stop.is_set():
            try:
                c, _ = self.sock.accept()
            except OSError:
                continue
            self.conns += 1
            threading.Thread(target=self._answer, args=(c,), daemon=True).start()

    def _answer(self, c: socket.socket) -> None:
        try:
            c.recv(65536)
            if self.what == "silent":
                self.stop.wait(30)
                return
            drip, then = (HEAD, BODY) if self.what == "headers" else (BODY, b"")
            if self.what == "body":
                c.sendall(HEAD)
            for b in drip:
                if self.stop.wait(self.every_s):
                    return
                c.sendall(bytes([b]))
            c.sendall(then)
        except OSError:
            pass
        finally:
            c.close()

    def close(self) -> None:
        self.stop.set()
        self.thread.join(2)
        self.sock.close()


@pytest.fixture(params=["headers", "body", "silent"])
def dripper(request):
    d = Dripper(request.param)
    yield d
    d.close()


def test_transport_deadline_bounds_the_whole_request(dripper):
    """httpx alone (per-read timeouts of 1 s) would take ~9 s to drip these replies."""
    with httpx.Client(timeout=1.0, transport=deadline_transport(False)) as c:
        t = time.monotonic()
        with pytest.raises(httpx.TimeoutException), deadline(0.5):
            c.get(dripper.url + "/state").read()
        assert time.monotonic() - t < 0.9


@pytest.mark.parametrize("timeout", [0.3, 0.6])
def test_driver_calls_end_within_their_timeout(dripper, timeout):
    arm = RestArm(
        dripper.url, timeout=timeout, read_retries=1, backoff_s=0.0, connect_timeout=0.2, lease=False
    )
    try:
        t = time.monotonic()
        with pytest.raises(RobotTimeout) as e:
            arm.connect()  # a read: 2 tries
        took = time.monotonic() - t
        assert took < 2 * timeout + 0.4, (took, str(e.value))
        assert "failed 2 times" in str(e.value)
    finally:
        arm.close()


def test_lease_move_and_stop_are_bounded_too(dripper):
    arm = RestArm(dripper.url, timeout=0.3, read_retries=0, stop_timeout=0.3, lease_wait_s=0.0)
    try:
        t = time.monotonic()
        with pytest.raises(RobotError, match="could not ask for the control lease"):
            arm.connect()  # the first call is the lease request
        assert time.monotonic() - t < 0.8
        arm.lease_token = "x"  # as if connected: the move and stop calls must be bounded as well
        arm.n_joints = 2
        t = time.monotonic()
        with pytest.raises(RobotError):
            arm.move(np.zeros(2))  # one send, then a status check, each <= 0.3 s
        assert time.monotonic() - t < 2.0
        t = time.monotonic()
        arm.stop()  # never raises; 2 tries of <= 0.3 s
        assert not arm.last_stop_ok and time.monotonic() - t < 1.0
    finally:
        arm.close()


def test_a_deadline_does_not_cut_a_healthy_reply():
    d = Dripper("body", every_s=0.0)  # the whole reply at once
    try:
        arm = RestArm(d.url, timeout=1.0, lease=False)
        arm.connect()
        assert arm.read().positions.tolist() == [0.0, 0.0]
        arm.close()
    finally:
        d.close()


def test_rover_that_drips_its_reply_is_bounded_by_timeout_s():
    """The serial rover's timeout bounds each request too: a reply dripped a byte per 0.1 s."""
    import os
    import tty

    from teachbot.robots.rover.serial import SerialRover, encode

    master, slave = os.openpty()
    tty.setraw(slave)
    stop = threading.Event()

    def drip() -> None:
        buf = b""
        while not stop.is_set():
            try:
                buf += os.read(master, 256)
            except OSError:
                return
            while b"\n" in buf:
                line, _, buf = buf.partition(b"\n")
                seq = line.split(b" ")[1].split(b"*")[0].decode()
                for ch in encode("OK", seq, "rover", 2, "pose"):
                    if stop.wait(0.1):
                        return
                    os.write(master, bytes([ch]))

    th = threading.Thread(target=drip, daemon=True)
    th.start()
    rover = SerialRover(os.ttyname(slave), timeout_s=0.3, retries=1)
    try:
        t = time.monotonic()
        with pytest.raises(RobotTimeout, match=r"did not answer .* within 0.30 s \(2 tries\)"):
            rover.connect()
        assert time.monotonic() - t < 2 * 0.3 + 0.4
    finally:
        rover.close()
        stop.set()
        os.close(slave)
        os.close(master)
        th.join(2)
