"""What keeps the panel a closed door: a per-launch secret, Origin / Host / fetch-site checks, and
file access confined to the panel's folders.

Any web page open in the same browser can send requests to ``127.0.0.1``, so the panel checks
every HTTP request and WebSocket handshake before a handler sees it (:class:`PanelGuard`):

* the **secret** made at each launch (:func:`make_secret`) must come with the request: as the
  ``key`` query parameter of the URL the command prints (the page then keeps it in an HttpOnly,
  ``SameSite=Strict`` cookie and drops it from the address bar), as that cookie, or as an
  ``X-Panel-Key`` header; compared in constant time;
* the ``Host`` header must name the address the panel listens on (a DNS-rebinding page reaches
  127.0.0.1 under its own name, which is refused);
* an ``Origin`` header, when present (browsers send it on every POST and WebSocket), must be the
  panel's own origin; a WebSocket handshake without one is refused;
* ``Sec-Fetch-Site``, when the browser sends it, must be ``same-origin`` or ``none`` (a typed URL):
  another page on 127.0.0.1 at another port is "same-site" for cookies but not the same origin;
* a POST body must be JSON and at most ``max_body`` bytes.

:func:`confined` resolves a user-given relative path inside one of the allowed folders and
refuses anything that leaves them (``..``, absolute paths, symbolic links pointing out).
"""

from __future__ import annotations

import hmac
import secrets
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs

COOKIE = "teachbot_panel"
HEADER = "x-panel-key"
MAX_BODY = 64 * 1024


def make_secret() -> str:
    """A fresh secret for one launch (32 bytes of randomness, URL-safe)."""
    return secrets.token_urlsafe(32)


def allowed_hosts(host: str, port: int) -> set[str]:
    """The ``Host`` header values that name this panel (loopback aliases when bound to loopback)."""
    names = {host}
    if host in ("127.0.0.1", "localhost", "::1"):
        names |= {"127.0.0.1", "localhost", "[::1]"}
    if ":" in host and not host.startswith("["):
        names.add(f"[{host}]")
    return {f"{n}:{port}" for n in names}


def _cookie(headers: dict[str, str]) -> str | None:
    for part in headers.get("cookie", "").split(";"):
        k, _, v = part.strip().partition("=")
        if k == COOKIE:
            return v
    return None


class PanelGuard:
    """Pure ASGI middleware in front of the panel app (HTTP and WebSocket)."""

    def __init__(self, app: Any, secret: str, host: str, port: int, max_body: int = MAX_BODY):
        self.app, self.secret, self.max_body = app, secret, max_body
        self.hosts = allowed_hosts(host, port)
        self.origins = {f"http://{h}" for h in self.hosts}
        self.refused = 0  # requests turned away (tests read it)

    def key_ok(self, key: str | None) -> bool:
        return key is not None and hmac.compare_digest(key.encode(), self.secret.encode())

    def check(self, scope: Any) -> tuple[int, str] | None:
        """None when ``scope`` may pass, else (status, reason)."""
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        if headers.get("host") not in self.hosts:
            return 403, "wrong Host header (the panel answers only under its own address)"
        origin = headers.get("origin")
        if origin is not None and origin not in self.origins:
            return 403, f"requests from {origin[:80]!r} are not allowed"
        if scope["type"] == "websocket" and origin is None:
            return 403, "a WebSocket needs the panel's Origin"
        site = headers.get("sec-fetch-site")
        if site is not None and site not in ("same-origin", "none"):
            return 403, f"cross-site request refused (Sec-Fetch-Site: {site[:20]})"
        query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
        keys = [headers.get(HEADER), _cookie(headers), *(query.get("key") or [])]
        if not any(self.key_ok(k) for k in keys):
            return 401, "missing or wrong panel key: open the URL that 'teachbot panel' printed"
        if scope["type"] == "http" and scope["method"] not in ("GET", "HEAD"):
            ctype = headers.get("content-type", "")
            if headers.get("content-length", "0") not in ("", "0") and not ctype.startswith(
                "application/json"
            ):
                return 415, "request bodies must be application/json"
            try:
                size = int(headers.get("content-length", "0") or 0)
            except ValueError:
                return 400, "bad Content-Length"
            if size > self.max_body:
                return 413, f"request body over {self.max_body} bytes"
            if origin is None:
                return 403, "a request that changes something needs the panel's Origin"
        return None

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        bad = self.check(scope)
        if bad is None:
            return await self.app(scope, receive, send)
        self.refused += 1
        status, reason = bad
        if scope["type"] == "websocket":
            await receive()  # the websocket.connect message
            await send({"type": "websocket.close", "code": 4403 if status == 403 else 4401})
            return
        import json

        body = json.dumps({"detail": reason}).encode()
        await send(
            {
                "type": "http.response.start",
                "status": status,
                "headers": [(b"content-type", b"application/json"), (b"content-length", b"%d" % len(body))],
            }
        )
        await send({"type": "http.response.body", "body": body})


class OutsideFolders(ValueError):
    """A path that leaves the panel's folders."""


def confined(rel: str, roots: list[Path]) -> Path:
    """``rel`` (a relative path) resolved inside one of ``roots`` (the first where it exists, else
    the first root); :class:`OutsideFolders` for anything that would leave them (``..``, an absolute
    path, a symbolic link pointing out)."""
    if not isinstance(rel, str) or not rel or "\x00" in rel or len(rel) > 1000:
        raise OutsideFolders("no such file")
    p = Path(rel)
    if p.is_absolute() or ".." in p.parts:
        raise OutsideFolders(f"{rel[:80]!r}: only paths inside the panel's folders are served")
    inside = []
    for root in roots:
        base = root.resolve()
        cand = (base / p).resolve()
        if cand == base or base in cand.parents:
            if cand.exists():
                return cand
            inside.append(cand)
    if not inside:
        raise OutsideFolders(f"{rel[:80]!r}: only paths inside the panel's folders are served")
    return inside[0]
