"""Helpers of the hardening tests (a module of its own: tests/real has a conftest too)."""

from __future__ import annotations

import time

import httpx

from teachbot.robots.arm.server.app import ServerThread
from teachbot.robots.arm.server.fake import FakeArm
from teachbot.robots.arm.server.state import COMMAND_PATHS


class Served:
    def __init__(self, arm: FakeArm, srv: ServerThread):
        self.arm, self.srv, self.url = arm, srv, srv.url
        self.http = httpx.Client(base_url=srv.url, timeout=5.0)

    def take_lease(self) -> None:
        """Make this test client the arm's commander (the control lease)."""
        r = self.http.post("/lease", json={"client": "hardening test"})
        r.raise_for_status()
        self.http.headers["X-Lease"] = r.json()["lease"]

    def release_lease(self) -> None:
        """Give control back (so a driver in the same test can take it)."""
        if "X-Lease" in self.http.headers:
            self.http.post("/lease/release").raise_for_status()
            del self.http.headers["X-Lease"]

    def post(self, path: str, body: object = None, **kw) -> httpx.Response:
        if path in COMMAND_PATHS and "X-Lease" not in self.http.headers:
            self.take_lease()  # taken at its first command, so a test may use a driver instead
        return self.http.post(path, json=body, **kw) if body is not None else self.http.post(path, **kw)

    def raw(self, path: str, text: str, ctype: str = "application/json", **headers) -> httpx.Response:
        if path in COMMAND_PATHS and "X-Lease" not in self.http.headers:
            self.take_lease()
        return self.http.post(path, content=text.encode(), headers={"content-type": ctype, **headers})


def wait_idle(s: Served, timeout: float = 5.0) -> dict:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        st = s.http.get("/status").json()
        if not st["moving"]:
            return st
        time.sleep(0.005)
    raise AssertionError("the arm never became idle")
