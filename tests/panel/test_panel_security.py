"""The panel's door: the per-launch key, Origin / Host / Sec-Fetch-Site checks, confined files,
and the WebSocket handshake -- checked over real HTTP on loopback against a panel whose robot
is a stub (no browser, no simulator)."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import httpx
import pytest
from panel_util import StubLink

from teachbot.panel.app import Panel, create_app
from teachbot.panel.security import OutsideFolders, PanelGuard, confined, make_secret
from teachbot.robots.arm.server.app import ServerThread, bind_socket

pytest.importorskip("fastapi")


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory):
    root = tmp_path_factory.mktemp("panel-sec")
    (root / "runs").mkdir()
    (root / "runs" / "report.md").write_text("# a report\n")
    outside = root.parent / f"{root.name}-secret.txt"
    outside.write_text("not for the page")
    os.symlink(outside, root / "runs" / "link.md")
    link = StubLink()
    link.start()
    panel = Panel(link, None, root, {"spec": "stub"})
    secret = make_secret()
    sock = bind_socket("127.0.0.1", 0)
    port = sock.getsockname()[1]
    sock.close()
    srv = ServerThread(create_app(panel, secret, "127.0.0.1", port), port=port)
    with srv:
        yield srv.url, secret, link, root
    panel.close()
    link.close()


def test_every_request_needs_the_key(served):
    url, secret, _, _ = served
    assert httpx.get(f"{url}/api/info").status_code == 401
    assert httpx.get(f"{url}/api/info", params={"key": "wrong"}).status_code == 401
    assert httpx.get(f"{url}/api/info", headers={"X-Panel-Key": secret[:-1] + "x"}).status_code == 401
    r = httpx.get(f"{url}/", params={"key": secret})
    assert r.status_code == 200 and "STOP" in r.text
    cookie = r.headers["set-cookie"]
    assert "HttpOnly" in cookie and "samesite=strict" in cookie.lower()
    assert "'self'" in r.headers["content-security-policy"] and r.headers["x-frame-options"] == "DENY"
    assert httpx.get(f"{url}/api/info", cookies={"teachbot_panel": secret}).status_code == 200
    assert (
        "not a hardware emergency stop" in httpx.get(f"{url}/api/info", headers={"X-Panel-Key": secret}).text
    )
    assert (
        httpx.post(f"{url}/api/stop", content="{}", headers={"Content-Type": "application/json"}).status_code
        == 401
    )


def test_dns_rebinding_and_other_sites_are_refused(served):
    url, secret, link, _ = served
    key = {"X-Panel-Key": secret}
    origin = url  # the panel's own origin
    assert httpx.get(f"{url}/api/info", headers={**key, "Host": "evil.example:80"}).status_code == 403
    port = url.rsplit(":", 1)[1]
    assert (
        httpx.get(f"{url}/api/info", headers={**key, "Host": f"rebind.evil.example:{port}"}).status_code
        == 403
    )
    post = {**key, "Content-Type": "application/json"}
    before = link.stops
    for bad in ({"Origin": "http://evil.example"}, {"Origin": f"http://127.0.0.1:{int(port) + 1}"}, {}):
        r = httpx.post(f"{url}/api/stop", content="{}", headers={**post, **bad})
        assert r.status_code == 403, (bad, r.text)
    r = httpx.post(
        f"{url}/api/stop", content="{}", headers={**post, "Origin": origin, "Sec-Fetch-Site": "same-site"}
    )
    assert r.status_code == 403 and "cross-site" in r.json()["detail"]
    r = httpx.post(
        f"{url}/api/stop", content="a=1", headers={**key, "Origin": origin, "Content-Type": "text/plain"}
    )
    assert r.status_code == 415
    assert link.stops == before  # none of them reached the robot
    r = httpx.post(
        f"{url}/api/stop", content="{}", headers={**post, "Origin": origin, "Sec-Fetch-Site": "same-origin"}
    )
    assert r.status_code == 200 and r.json()["ok"] and link.stops == before + 1


def test_files_are_served_only_from_the_panel_folders(served):
    url, secret, _, root = served
    key = {"X-Panel-Key": secret}
    r = httpx.get(f"{url}/api/file", params={"path": "runs/report.md"}, headers=key)
    assert r.status_code == 200 and r.text.startswith("# a report")
    for bad in ("../" + root.name + "-secret.txt", "/etc/passwd", "runs/../../x", "runs/link.md"):
        r = httpx.get(f"{url}/api/file", params={"path": bad}, headers=key)
        assert r.status_code == 403, (bad, r.status_code, r.text)
        assert "not for the page" not in r.text
    assert httpx.get(f"{url}/api/file", params={"path": "runs/nothing.md"}, headers=key).status_code == 404
    assert httpx.get(f"{url}/static/../app.py", headers=key).status_code == 404


def test_confined_resolves_inside_and_refuses_outside(tmp_path: Path):
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "f.txt").write_text("x")
    assert confined("a/f.txt", [tmp_path]) == (tmp_path / "a" / "f.txt").resolve()
    for bad in ("..", "../x", "/tmp", "", "a/\x00"):
        with pytest.raises(OutsideFolders):
            confined(bad, [tmp_path])


def test_websocket_needs_key_and_origin_and_a_closed_socket_ends_the_jog(served):
    from websockets.exceptions import ConnectionClosed, InvalidStatus
    from websockets.sync.client import connect

    url, secret, link, _ = served
    ws_url = url.replace("http://", "ws://") + "/ws?tab=t1"

    def refused(**kw) -> bool:  # type: ignore[no-untyped-def]
        try:
            with connect(ws_url, open_timeout=5, **kw) as ws:
                ws.recv(timeout=5)
        except (InvalidStatus, ConnectionClosed, OSError):
            return True
        return False

    assert refused(origin=url)  # no key
    assert refused(origin="http://evil.example", additional_headers={"X-Panel-Key": secret})
    assert refused(additional_headers={"X-Panel-Key": secret})  # no Origin
    with connect(ws_url, origin=url, additional_headers={"X-Panel-Key": secret}, open_timeout=5) as ws:
        m = json.loads(ws.recv(timeout=5))
        assert m["t"] == "state" and m["control"]["tabs"] == 1
        ws.send(json.dumps({"t": "jog", "axis": "0", "sign": 1}))
        t_end = time.monotonic() + 3
        while link.jog is None and time.monotonic() < t_end:
            time.sleep(0.01)
        assert link.jog is not None and link.jog.owner == "t1"
        halts = link.halts
    t_end = time.monotonic() + 3  # the page went away without a release: the jog ends, with a halt
    while link.jog is not None and time.monotonic() < t_end:
        time.sleep(0.01)
    assert link.jog is None and link.halts > halts


def test_guard_refuses_unknown_hosts_even_with_the_key():
    g = PanelGuard(None, "k", "127.0.0.1", 8770)
    scope = {
        "type": "http",
        "method": "GET",
        "headers": [(b"host", b"127.0.0.1:8770")],
        "query_string": b"key=k",
    }
    assert g.check(scope) is None
    scope["headers"] = [(b"host", b"localhost:8770")]
    assert g.check(scope) is None
    scope["headers"] = [(b"host", b"127.0.0.1:8771")]
    assert g.check(scope)[0] == 403
