"""HTTP side of the arm server: the FastAPI app, injected network faults, loopback serving.

``create_app(arm, token)`` serves an :class:`~teachbot.robots.arm.server.state.ArmServer` (the
fake's sim backend or a real servo driver behind the same class). Every body is validated by the
arm's request models before it takes effect; the guards of
:mod:`teachbot.robots.arm.server.models` (body size, Origin, content type, Host) wrap the app.

Control lease (one commander at a time; full rules in :mod:`teachbot.robots.arm.server.state`)::

    POST /lease          {"client"?: str (1-64 chars), "ttl_s"?: 0.5..300}
                         -> 200 {"lease": TOKEN, "client", "ttl_s", "expires_in_s"}
                         -> 409 {"detail", "reason": "held", "holder": {"client", "age_s", "expires_in_s"}}
                            + Retry-After: seconds until the holder's lease lapses unless renewed
    POST /lease/renew    header X-Lease: TOKEN -> 200 {"expires_in_s", "client"} | 409 (not the holder)
    POST /lease/release  header X-Lease: TOKEN -> 200 {"released": true} (a running motion stops) | 409
    GET  /lease          -> {"held": bool, "client"?, "age_s"?, "expires_in_s"?} (never the token)
    POST /stop           accepted from every authenticated client, with or without the lease

``/move``, ``/gripper``, ``/recover`` and ``/admin/reset`` need ``X-Lease: TOKEN`` (else 409 with
``reason`` "missing" or "expired" and the holder, if any); every request carrying the valid token
renews the lease. With a server token, every call also needs ``Authorization: Bearer <token>``
(401 first: the lease never replaces authentication).
"""

# No `from __future__ import annotations`: FastAPI must see the real Request class in the
# handlers defined inside create_app (fastapi is imported lazily there, so string annotations
# could not be resolved).

import asyncio
import errno
import hmac
import logging
import threading
import time
from dataclasses import asdict
from typing import Any, cast

from pydantic import BaseModel

from teachbot.robots.arm.server.models import (
    GripperRequest,
    Guards,
    LeaseRequest,
    MoveRequest,
    short_errors,
)
from teachbot.robots.arm.server.state import COMMAND_PATHS, LEASE_HEADER

LOOPBACK = ("127.0.0.1", "localhost", "::1")


def create_app(arm: Any, token: str | None = None, allowed_origins: tuple[str, ...] = ()) -> Any:
    """The FastAPI app over ``arm``; every call needs ``Authorization: Bearer <token>`` if a token is set.

    Bodies are validated by ``arm.models`` before anything happens (422 names the field); see
    :mod:`teachbot.robots.arm.server.models` for the size / Origin / content-type / Host guards.
    """
    from fastapi import FastAPI, Query, Request
    from fastapi.exceptions import RequestValidationError
    from fastapi.responses import JSONResponse, Response

    app = FastAPI(title="teachbot fake arm", version="2")
    M = arm.models
    # this arm's request models (subclasses of server.models' *Request, bounded by its Limits): the
    # handlers' annotations are these run-time classes, so their bodies cast to the static base
    MoveBody, GripperBody, FaultsBody, ResetBody = M["move"], M["gripper"], M["faults"], M["reset"]

    @app.exception_handler(RequestValidationError)
    async def invalid(request: Request, exc: RequestValidationError) -> Any:
        arm.stats["refused"] += 1
        return JSONResponse({"detail": f"bad request: {short_errors(exc)}"}, status_code=422)

    @app.middleware("http")
    async def faults(request: Request, call_next: Any) -> Any:
        path = request.url.path
        if token is not None and path != "/health":
            got = request.headers.get("authorization", "")
            if not hmac.compare_digest(got.encode(), f"Bearer {token}".encode()):
                return JSONResponse({"detail": "missing or wrong token"}, status_code=401)
        if path in COMMAND_PATHS:  # one commander at a time: the lease holder (checked and renewed)
            refused = arm.lease.check(request.headers.get(LEASE_HEADER))
            if refused is not None:
                arm.stats["refused"] += 1
                return lease_refusal(refused[1])
        elif request.headers.get(LEASE_HEADER):
            arm.lease.check(request.headers.get(LEASE_HEADER))  # the holder's reads renew it too
        f = arm.faults  # always a validated Faults
        if f.latency_s > 0 and not path.startswith("/admin"):
            await asyncio.sleep(f.latency_s)
        arm.stats["requests"] += 1
        if arm.roll(f.lose_rate, path):
            return _DroppedResponse()  # dropped before it reached the arm: nothing happened
        resp = await call_next(request)  # the request takes effect before any injected fault below
        if arm.roll(f.drop_rate, path):
            return _DroppedResponse()
        if arm.roll(f.error_rate, path):
            return JSONResponse({"detail": "injected HTTP 500"}, status_code=500)
        if arm.roll(f.malformed_rate, path):
            return Response(b'{"positions": [0.1, 0.2,', media_type="application/json")
        return resp

    def reply(code_body: tuple[int, dict[str, Any]]) -> Any:
        code, body = code_body
        if code == 409 and "reason" in body:
            return lease_refusal(body)
        return JSONResponse(body, status_code=code)

    def lease_refusal(body: dict[str, Any]) -> Any:
        h = body.get("holder") or {}
        retry = max(1, int(-(-float(h.get("expires_in_s", 0.0)) // 1)))  # whole seconds, rounded up
        return JSONResponse(body, status_code=409, headers={"Retry-After": str(retry)})

    @app.post("/lease")
    def lease(body: LeaseRequest | None = None) -> Any:
        b = body or LeaseRequest()
        return reply(arm.lease.acquire(b.client, b.ttl_s))

    @app.get("/lease")
    def lease_holder() -> Any:
        return arm.lease.holder()

    @app.post("/lease/renew")
    def lease_renew(request: Request) -> Any:
        return reply(arm.lease.renew(request.headers.get(LEASE_HEADER)))

    @app.post("/lease/release")
    def lease_release(request: Request) -> Any:
        return reply(arm.release_lease(request.headers.get(LEASE_HEADER)))

    W = Query(160, ge=8, le=640)
    H = Query(120, ge=8, le=480)

    @app.get("/health")
    def health() -> dict[str, Any]:
        return {"ok": True, "n_joints": arm.n}

    @app.get("/camera.jpg")
    def camera_jpg(w: int = W, h: int = H) -> Any:
        return Response(arm.jpeg(w, h), media_type="image/jpeg")

    @app.get("/camera.mjpg")
    async def camera_mjpg(fps: float = Query(5.0, gt=0.0, le=30.0), w: int = W, h: int = H) -> Any:
        """An MJPEG stream of the sim arm (what an IP camera serves): a stream URL for OpenCV."""
        from starlette.concurrency import run_in_threadpool
        from starlette.responses import StreamingResponse

        async def frames() -> Any:
            while True:
                t = time.monotonic()
                jpg = await run_in_threadpool(arm.jpeg, w, h)
                yield (
                    b"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: %d\r\n\r\n" % len(jpg)
                    + jpg
                    + b"\r\n"
                )
                await asyncio.sleep(max(0.0, 1.0 / fps - (time.monotonic() - t)))

        return StreamingResponse(frames(), media_type="multipart/x-mixed-replace; boundary=frame")

    @app.get("/state")
    def state() -> dict[str, Any]:
        return arm.read()

    @app.get("/status")
    def status() -> dict[str, Any]:
        return arm.status()

    @app.post("/move")
    def move(body: MoveBody) -> Any:  # type: ignore[valid-type]  # this arm's class, made at run time
        b = cast(MoveRequest, body).model_dump()
        return reply(arm.move(b["id"], b["joints"], b["mode"], b["speed"], b["ticks"]))

    @app.post("/gripper")
    def gripper(body: GripperBody) -> Any:  # type: ignore[valid-type]
        with arm.lock:
            arm.gripper = 0.0 if cast(GripperRequest, body).action == "close" else 1.0
            return {"gripper": arm.gripper}

    @app.post("/stop")
    def stop() -> Any:  # takes no body and no parameter: nothing can make it fail validation
        return reply(arm.stop())

    @app.post("/recover")
    def recover() -> Any:
        return reply(arm.recover())

    @app.post("/admin/faults")
    def set_faults(body: FaultsBody) -> Any:  # type: ignore[valid-type]
        try:
            return asdict(arm.set_faults(**cast(BaseModel, body).model_dump()))
        except ValueError as e:
            return JSONResponse({"detail": str(e)}, status_code=422)

    @app.get("/admin/stats")
    def stats() -> dict[str, Any]:
        return dict(arm.stats, faults=asdict(arm.faults), lease=dict(arm.lease.stats))

    @app.post("/admin/reset")
    def reset(body: ResetBody | None = None) -> Any:  # type: ignore[valid-type]
        try:
            return arm.reset(body.positions, body.seed) if body is not None else arm.reset()
        except ValueError as e:
            return JSONResponse({"detail": str(e)}, status_code=422)

    return Guards(app, allowed_origins=allowed_origins, check_host=token is None)


class _QuietInjectedDrops(logging.Filter):
    """uvicorn logs every aborted reply with a traceback; the injected ones are expected."""

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        return not (isinstance(exc, ConnectionAbortedError) and "injected" in str(exc))


logging.getLogger("uvicorn.error").addFilter(_QuietInjectedDrops())


class _DroppedResponse:
    """An ASGI response that starts a reply and then aborts it: the client sees a dropped connection."""

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        await send(
            {
                "type": "http.response.start",
                "status": 200,
                "headers": [(b"content-type", b"application/json"), (b"content-length", b"400")],
            }
        )
        await send({"type": "http.response.body", "body": b'{"pos', "more_body": True})
        raise ConnectionAbortedError("injected dropped connection")


def check_bind(host: str, token: str | None) -> None:
    """Refuse to listen beyond loopback without a token (anyone on the network could move the arm)."""
    if host not in LOOPBACK and not token:
        raise ValueError(f"refusing to bind {host!r} without --token: only 127.0.0.1 may be unauthenticated")


def bind_socket(host: str = "127.0.0.1", port: int = 0) -> Any:
    """A listening-ready TCP socket on (host, port); ``port=0`` picks a free port."""
    import socket

    fam = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(fam, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    # Accepted sockets inherit this; without it Nagle + delayed ACK add ~40 ms to every
    # keep-alive reply (uvicorn writes headers and body separately).
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    try:
        sock.bind((host, port))
    except OSError as e:
        sock.close()
        from teachbot.errors import UsageError

        why = "in use by another program" if e.errno == errno.EADDRINUSE else (e.strerror or str(e))
        raise UsageError(
            f"cannot listen on {host}:{port}: {why} (choose another port, or 0 for a free one)"
        ) from None
    except (socket.gaierror, OverflowError) as e:
        sock.close()
        from teachbot.errors import UsageError

        raise UsageError(f"cannot listen on {host!r}:{port}: {e}") from None
    sock.listen(128)  # connections queue from now on, even before uvicorn serves them
    return sock


class ServerThread:
    """uvicorn serving ``app`` on a thread (tests, notebooks); ``port=0`` picks a free port."""

    def __init__(self, app: Any, host: str = "127.0.0.1", port: int = 0):
        import uvicorn

        self.sock = bind_socket(host, port)
        self.host, self.port = host, self.sock.getsockname()[1]
        cfg = uvicorn.Config(app, log_level="warning", lifespan="off", timeout_graceful_shutdown=1)
        self.server = uvicorn.Server(cfg)
        self.thread = threading.Thread(target=self.server.run, kwargs={"sockets": [self.sock]}, daemon=True)

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    def __enter__(self) -> "ServerThread":
        self.thread.start()
        t_end = time.monotonic() + 10.0
        while not self.server.started:
            if time.monotonic() > t_end or not self.thread.is_alive():
                raise RuntimeError("fake arm server did not start")
            time.sleep(0.01)
        return self

    def __exit__(self, *exc: object) -> None:
        self.server.should_exit = True
        self.thread.join(5.0)
        self.sock.close()
