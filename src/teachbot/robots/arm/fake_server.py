"""A fake REST arm (FastAPI + uvicorn) backed by a simulated arm, with fault injection.

It speaks the API that :class:`teachbot.robots.arm.rest.RestArm` expects by default, so the whole
real-robot path (driver, env, record, deploy) runs over real HTTP on loopback with no hardware:

    GET  /state     {"positions", "velocities", "currents", "gripper", "moving", "error", "t"}
    GET  /status    {"moving", "error", "last_id", "recent_ids" (last 16), + the /state fields}
    POST /move      {"id", "joints", "mode": "absolute"|"relative", "speed"?, "ticks"?} -> {"id", "duplicate"}
    POST /gripper   {"id", "action": "open"|"close"}
    POST /stop      {}            POST /recover {}         GET /health
    POST /admin/faults {...}      GET /admin/stats         POST /admin/reset {"positions"?, "seed"?}
    GET  /camera.jpg, /camera.mjpg?fps=5&w=160&h=120   renders of the sim arm (a camera stream URL)

A motion runs on a worker thread: each tick sends one waypoint to the backend driver (one control
period of the sim), limited to ``speed * dt`` per tick, until the arm settles or ``max_ticks``
pass; ``ticks`` runs exactly that many control periods (the sim env's timing, one per step).
Move ids are de-duplicated (the last 256 are remembered); a duplicate is acknowledged, not run.

The server counts, independently of any client, every commanded target outside its own joint
limits (``violations``; such moves are refused with 422). Faults (``/admin/faults`` or the CLI):
``latency_s`` (added to every call), ``drop_rate`` (connection dropped mid-reply, *after* the
request took effect), ``lose_rate`` (dropped *before* it took effect), ``error_rate`` (HTTP 500 after the request took effect), ``malformed_rate``
(truncated JSON), ``stuck`` (motions never finish), ``overcurrent`` (amps added to the currents;
above ``trip_current`` the arm latches an "overload" error until /recover), ``paths`` (which
calls the rate faults hit; default all but admin). Rates use a seeded generator.
"""

# No `from __future__ import annotations`: FastAPI must see the real Request class in the
# handlers defined inside create_app (fastapi is imported lazily there, so string annotations
# could not be resolved).

import asyncio
import collections
import hmac
import logging
import threading
import time
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from teachbot.robots.base import RobotDriver

LOOPBACK = ("127.0.0.1", "localhost", "::1")


@dataclass(frozen=True)
class Faults:
    latency_s: float = 0.0
    drop_rate: float = 0.0
    lose_rate: float = 0.0
    error_rate: float = 0.0
    malformed_rate: float = 0.0
    stuck: bool = False
    overcurrent: float = 0.0
    paths: tuple[str, ...] = ()  # empty: every non-admin path
    seed: int = 0


class FakeArm:
    """The arm state machine behind the HTTP API (thread-safe; usable without HTTP in tests)."""

    def __init__(
        self,
        backend: RobotDriver,
        low: np.ndarray,
        high: np.ndarray,
        dt: float = 0.05,
        max_ticks: int = 40,
        settle_tol: float = 2e-3,
        realtime: bool = False,
        trip_current: float = 8.0,
        home: np.ndarray | None = None,
    ):
        self.backend, self.low, self.high, self.dt = (
            backend,
            np.asarray(low, float),
            np.asarray(high, float),
            dt,
        )
        self.n = len(self.low)
        self.max_ticks, self.settle_tol, self.realtime, self.trip_current = (
            max_ticks,
            settle_tol,
            realtime,
            trip_current,
        )
        self.lock = threading.RLock()
        self.wake = threading.Condition(self.lock)
        self.faults = Faults()
        self.rng = np.random.default_rng(0)
        self.recent: collections.OrderedDict[str, None] = collections.OrderedDict()
        self.stats = {"moves": 0, "duplicates": 0, "violations": 0, "ticks": 0, "stops": 0, "requests": 0}
        self.moving = False
        self.error: str | None = None
        self.gripper = 1.0
        self.last_id = ""
        self._target = np.zeros(self.n)
        self._cmd = np.zeros(self.n)
        self._speed: float | None = None
        self._ticks_left: int | None = None
        self._ticks_done = 0
        self._alive = True
        self.backend.connect()
        self.state = self.backend.reset(np.zeros(self.n) if home is None else home)
        self._cmd = self.state.positions.copy()
        self.worker = threading.Thread(target=self._run, name="fake-arm-motion", daemon=True)
        self.worker.start()

    # -- motion worker -----------------------------------------------------------------------
    def _run(self) -> None:
        while True:
            with self.wake:
                while self._alive and not self.moving:
                    self.wake.wait()
                if not self._alive:
                    return
                self._tick()
                stuck = self.faults.stuck
            if self.realtime or stuck:  # a stuck motion must not spin a core while it "moves"
                time.sleep(self.dt)

    def _tick(self) -> None:
        step = self._target - self._cmd
        if self._speed is not None:
            step = np.clip(step, -self._speed * self.dt, self._speed * self.dt)
        self._cmd = self._cmd + step
        self.backend.command(self._cmd)
        self.state = self.backend.read()
        self.stats["ticks"] += 1
        self._ticks_done += 1
        self._check_current()
        if self.faults.stuck:
            return  # "motion that never finishes": keeps reporting moving
        if self._ticks_left is not None:
            self._ticks_left -= 1
            done = self._ticks_left <= 0
        else:
            reached = (
                np.allclose(self._cmd, self._target)
                and np.max(np.abs(self.state.positions - self._target)) < self.settle_tol
            )
            still = (
                np.allclose(self._cmd, self._target)
                and np.max(np.abs(self.state.velocities)) < self.settle_tol
            )
            done = reached or (still and self._ticks_done > 2) or self._ticks_done >= self.max_ticks
        if done:
            self.moving = False

    def _check_current(self) -> None:
        cur = self.currents()
        if np.max(np.abs(cur)) > self.trip_current and self.error is None:
            self.error = f"overload: |current| {np.max(np.abs(cur)):.2f} A > {self.trip_current} A"
            self._halt()

    def _halt(self) -> None:
        self.moving = False
        self._ticks_left = None
        self.backend.stop()
        self.state = self.backend.read()
        self._target = self._cmd = self.state.positions.copy()

    # -- API -------------------------------------------------------------------------------
    def currents(self) -> np.ndarray:
        eff = self.state.efforts if self.state.efforts is not None else np.zeros(self.n)
        return np.abs(np.asarray(eff, float)) + self.faults.overcurrent

    def read(self) -> dict[str, Any]:
        with self.lock:
            if self.faults.overcurrent:
                self._check_current()
            s = self.state
            return {
                "positions": s.positions.tolist(),
                "velocities": s.velocities.tolist(),
                "currents": self.currents().tolist(),
                "gripper": self.gripper,
                "moving": self.moving,
                "error": self.error,
                "t": time.monotonic(),
            }

    def status(self) -> dict[str, Any]:
        """Motion status plus the state (so a client that sees "idle" has its observation too)."""
        with self.lock:
            st = self.read()
            st.update(last_id=self.last_id, recent_ids=list(self.recent)[-16:])
            return st

    def _remember(self, cid: str) -> bool:
        """True if ``cid`` is new (and remember it)."""
        if cid in self.recent:
            self.stats["duplicates"] += 1
            return False
        self.recent[cid] = None
        while len(self.recent) > 256:
            self.recent.popitem(last=False)
        self.last_id = cid
        return True

    def move(
        self,
        cid: str,
        joints: list[float],
        mode: str = "absolute",
        speed: float | None = None,
        ticks: int | None = None,
    ) -> tuple[int, dict[str, Any]]:
        with self.wake:
            if cid in self.recent:
                self.stats["duplicates"] += 1
                return 200, {"id": cid, "duplicate": True}
            j = np.asarray(joints, float)
            if j.shape != (self.n,) or not np.isfinite(j).all() or mode not in ("absolute", "relative"):
                return 422, {"detail": f"bad move: joints {j.shape} (need {self.n} finite), mode {mode!r}"}
            if self.error is not None:
                return 409, {"detail": f"arm in error state: {self.error}; POST /recover"}
            target = j + (self.state.positions if mode == "relative" else 0.0)
            if np.any(target < self.low - 1e-9) or np.any(target > self.high + 1e-9):
                self.stats["violations"] += 1  # counted by the server, whatever the client believes
                return 422, {"detail": f"target {np.round(target, 4).tolist()} outside joint limits"}
            self._remember(cid)
            self.stats["moves"] += 1
            self._target, self._speed = target, (float(speed) if speed else None)
            self._ticks_left = int(ticks) if ticks else None
            self._ticks_done = 0
            self.moving = True
            self.wake.notify_all()
            return 200, {"id": cid, "duplicate": False}

    def stop(self) -> dict[str, Any]:
        with self.lock:
            self.stats["stops"] += 1
            self._halt()
            return {"stopped": True}

    def recover(self) -> tuple[int, dict[str, Any]]:
        with self.lock:
            if np.max(self.currents()) > self.trip_current:
                return 409, {"detail": "cannot recover: over-current persists"}
            self.error = None
            return 200, {"error": None}

    def reset(self, positions: list[float] | None = None, seed: int | None = None) -> dict[str, Any]:
        """Admin: jump the simulated arm to ``positions`` (default zeros), clear error and motion;
        ``seed`` re-seeds the sim's observation noise (a seeded, reproducible episode)."""
        with self.lock:
            p = np.zeros(self.n) if positions is None else np.asarray(positions, float)
            self.moving, self.error, self._ticks_left = False, None, None
            rng = None if seed is None else np.random.default_rng(int(seed))
            self.state = self.backend.reset(p, rng=rng) if rng is not None else self.backend.reset(p)
            self._target = self._cmd = self.state.positions.copy()
            return self.read()

    def set_faults(self, **kw: Any) -> Faults:
        with self.lock:
            if "paths" in kw:
                kw["paths"] = tuple(kw["paths"] or ())
            self.faults = replace(Faults(), **kw)
            self.rng = np.random.default_rng(self.faults.seed)
            return self.faults

    def roll(self, rate: float, path: str) -> bool:
        f = self.faults
        if rate <= 0 or path.startswith("/admin") or (f.paths and path not in f.paths):
            return False
        with self.lock:
            return bool(self.rng.random() < rate)

    def jpeg(self, w: int, h: int) -> bytes:
        """A JPEG of the simulated arm (needs a backend with ``render``; MUJOCO_GL=osmesa headless)."""
        import cv2

        render = getattr(self.backend, "render", None)
        with self.lock:
            rgb = render(width=w, height=h) if render else np.zeros((h, w, 3), np.uint8)
        ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(rgb[:, :, ::-1]))
        return bytes(buf) if ok else b""

    def shutdown(self) -> None:
        with self.wake:
            self._alive = False
            self.wake.notify_all()


def create_app(arm: FakeArm, token: str | None = None) -> Any:
    """The FastAPI app over ``arm``; every call needs ``Authorization: Bearer <token>`` if a token is set."""
    from fastapi import FastAPI, Request
    from fastapi.responses import JSONResponse, Response

    app = FastAPI(title="teachbot fake arm", version="1")

    @app.middleware("http")
    async def faults(request: Request, call_next: Any) -> Any:
        path = request.url.path
        if token is not None and path != "/health":
            got = request.headers.get("authorization", "")
            if not hmac.compare_digest(got.encode(), f"Bearer {token}".encode()):
                return JSONResponse({"detail": "missing or wrong token"}, status_code=401)
        f = arm.faults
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
        return JSONResponse(body, status_code=code)

    @app.get("/health")
    def health() -> dict[str, Any]:
        return {"ok": True, "n_joints": arm.n}

    @app.get("/camera.jpg")
    def camera_jpg(w: int = 160, h: int = 120) -> Any:
        return Response(arm.jpeg(w, h), media_type="image/jpeg")

    @app.get("/camera.mjpg")
    async def camera_mjpg(fps: float = 5.0, w: int = 160, h: int = 120) -> Any:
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
                await asyncio.sleep(max(0.0, 1.0 / max(fps, 0.1) - (time.monotonic() - t)))

        return StreamingResponse(frames(), media_type="multipart/x-mixed-replace; boundary=frame")

    @app.get("/state")
    def state() -> dict[str, Any]:
        return arm.read()

    @app.get("/status")
    def status() -> dict[str, Any]:
        return arm.status()

    @app.post("/move")
    async def move(request: Request) -> Any:
        try:
            b = await request.json()
            args = (str(b["id"]), b["joints"], str(b.get("mode", "absolute")), b.get("speed"), b.get("ticks"))
        except Exception as e:  # noqa: BLE001 - any bad body is the client's error
            return JSONResponse({"detail": f"bad move body: {e}"}, status_code=422)
        return reply(arm.move(*args))

    @app.post("/gripper")
    async def gripper(request: Request) -> Any:
        b = await request.json()
        if b.get("action") not in ("open", "close"):
            return JSONResponse({"detail": "action must be 'open' or 'close'"}, status_code=422)
        arm.gripper = 0.0 if b["action"] == "close" else 1.0
        return {"gripper": arm.gripper}

    @app.post("/stop")
    def stop() -> dict[str, Any]:
        return arm.stop()

    @app.post("/recover")
    def recover() -> Any:
        return reply(arm.recover())

    @app.post("/admin/faults")
    async def set_faults(request: Request) -> Any:
        try:
            return asdict(arm.set_faults(**(await request.json())))
        except (TypeError, ValueError) as e:
            return JSONResponse({"detail": f"bad faults: {e}"}, status_code=422)

    @app.get("/admin/stats")
    def stats() -> dict[str, Any]:
        return dict(arm.stats, faults=asdict(arm.faults))

    @app.post("/admin/reset")
    async def reset(request: Request) -> Any:
        body = (await request.json()) if await request.body() else {}
        return arm.reset(body.get("positions"), body.get("seed"))

    return app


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


def make_fake_arm(real: bool = False, realtime: bool = False, **kw: Any) -> FakeArm:
    """A FakeArm over the MuJoCo arm driver (``real``: the perturbed "real" dynamics of arm-reach-real)."""
    from teachbot.robots.arm.model import HOME
    from teachbot.robots.arm.rest import sim_arm_backend

    backend, low, high, dt = sim_arm_backend(real)
    kw.setdefault("home", HOME)
    return FakeArm(backend, low, high, dt=dt, realtime=realtime, **kw)


def bind_socket(host: str = "127.0.0.1", port: int = 0) -> Any:
    """A listening-ready TCP socket on (host, port); ``port=0`` picks a free port."""
    import socket

    fam = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(fam, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    # Accepted sockets inherit this; without it Nagle + delayed ACK add ~40 ms to every
    # keep-alive reply (uvicorn writes headers and body separately).
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    sock.bind((host, port))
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
