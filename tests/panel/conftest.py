"""Fixtures of the panel tests: the fake arm server (``teachbot robot serve-fake --realtime``) and
``teachbot panel`` as child processes, as a person would start them, and Debian's chromium driven
by Playwright (``/usr/bin/chromium``; never a downloaded browser).

Screenshots of the browser tests go to the pytest temporary folder (``panel-shots``); its path
is printed at the end of the session (run with ``-s`` to see it).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import httpx
import pytest

CHROMIUM = Path("/usr/bin/chromium")
CLI = [sys.executable, "-c", "import sys; from teachbot.cli import main; sys.exit(main(sys.argv[1:]))"]
BROWSER_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


def _env() -> dict[str, str]:
    return dict(os.environ, MUJOCO_GL="osmesa", PYOPENGL_PLATFORM="osmesa", PYTHONUNBUFFERED="1")


class Proc:
    """A child process whose first line names its URL."""

    def __init__(self, args: list[str], pattern: str, cwd: Path, timeout: float = 60.0):
        self.p = subprocess.Popen(
            [*CLI, *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            cwd=cwd,
            env=_env(),
        )
        t_end = time.monotonic() + timeout
        self.head: list[str] = []
        self.url = ""
        while time.monotonic() < t_end:
            line = self.p.stdout.readline()  # type: ignore[union-attr]
            if not line:
                break
            self.head.append(line)
            m = re.search(pattern, line)
            if m:
                self.url = m.group(1)
                break
        if not self.url:
            self.close()
            raise RuntimeError(f"{args[:2]} did not start:\n{''.join(self.head)}")

    def close(self) -> None:
        if self.p.poll() is None:
            self.p.terminate()
            try:
                self.p.wait(10)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait(5)


class FakeArm:
    """The fake arm server seen from the test (direct reads; admin calls under a short lease)."""

    def __init__(self, url: str):
        self.url = url
        self.http = httpx.Client(base_url=url, timeout=5.0)

    def state(self) -> dict[str, Any]:
        return self.http.get("/state").json()

    def stats(self) -> dict[str, Any]:
        return self.http.get("/admin/stats").json()

    def reset(self, positions: list[float]) -> None:
        """Jump the simulated arm to ``positions`` (taking and giving back the control lease)."""
        headers = {}
        r = self.http.post("/lease", json={"client": "panel-test", "ttl_s": 5.0})
        if r.status_code == 200:
            headers["X-Lease"] = r.json()["lease"]
        elif r.status_code == 409:  # the panel holds it: wait for it to lapse
            raise AssertionError(f"the lease is held: {r.text}")
        try:
            r = self.http.post("/admin/reset", json={"positions": positions}, headers=headers)
            assert r.status_code == 200, r.text
        finally:
            if headers:
                self.http.post("/lease/release", headers=headers)


@pytest.fixture(scope="module")
def fake_arm(tmp_path_factory: pytest.TempPathFactory):
    d = tmp_path_factory.mktemp("fake-arm")
    proc = Proc(["robot", "serve-fake", "--realtime", "--port", "0"], r"serving on (http://\S+)", d)
    yield FakeArm(proc.url)
    proc.close()


@pytest.fixture(scope="module")
def panel_out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("panel-out")


@pytest.fixture(scope="module")
def panel(fake_arm: FakeArm, panel_out: Path):
    proc = Proc(
        [
            "panel",
            "--robot",
            fake_arm.url,
            "--port",
            "0",
            "--out",
            str(panel_out),
            "--fps",
            "4",
            "--camera-size",
            "160x120",
        ],
        r"open (http://\S+)",
        panel_out.parent,
    )
    yield proc
    proc.close()


@pytest.fixture(scope="session")
def shots(tmp_path_factory: pytest.TempPathFactory):
    d = tmp_path_factory.mktemp("panel-shots")
    yield d
    print(f"\npanel screenshots: {d}")


@pytest.fixture(scope="module")
def browser():
    if not CHROMIUM.exists():
        pytest.skip(
            "/usr/bin/chromium is absent (Debian packages chromium + chromium-driver; scripts/setup.sh installs them)"
        )
    from playwright.sync_api import sync_playwright  # the dev extra; CI must have it

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=BROWSER_ARGS)
        yield b
        b.close()


@pytest.fixture()
def proc_class() -> type[Proc]:
    """:class:`Proc` for tests that start their own panel (a fixture, not an import of conftest:
    that name is ambiguous when pytest collects several test folders at once)."""
    return Proc
