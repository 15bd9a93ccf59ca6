"""The arm server's state machine (:class:`ArmServer`), shared by the fake and the Dynamixel server.

Served over HTTP by :func:`teachbot.robots.arm.server.app.create_app`, it speaks the API that
:class:`teachbot.robots.arm.rest.RestArm` expects by default. Its backend is any
:class:`~teachbot.robots.base.RobotDriver`: the simulated arm (:mod:`teachbot.robots.arm.server.fake`,
so the whole real-robot path runs over real HTTP on loopback with no hardware) or a real servo bus
(:mod:`teachbot.robots.arm.dynamixel.server`):

    GET  /state     {"positions", "velocities", "currents", "gripper", "moving", "error", "t"}
    GET  /status    {"moving", "error", "last_id", "recent_ids" (last 16), + the /state fields}
    POST /move      {"id", "joints", "mode": "absolute"|"relative", "speed"?, "ticks"?} -> {"id", "duplicate"}
    POST /gripper   {"id", "action": "open"|"close"}
    POST /stop      {}            POST /recover {}         GET /health
    POST /admin/faults {...}      GET /admin/stats         POST /admin/reset {"positions"?, "seed"?}
    GET  /camera.jpg, /camera.mjpg?fps=5&w=160&h=120   renders of the sim arm (a camera stream URL)
    POST /lease {"client"?, "ttl_s"?}   POST /lease/renew   POST /lease/release   GET /lease

**One commander at a time (the control lease).** Reads (``/state``, ``/status``, ``/lease``,
``/health``, the camera) are open to every authenticated client, and so is ``POST /stop``, lease or
not. Everything that moves the arm or changes what it may do (``/move``, ``/gripper``, ``/recover``,
``/admin/reset``) needs the lease: ``POST /lease`` with an optional ``{"client": "<name, 1-64
chars>", "ttl_s": <0.5..300, default 10>}`` answers ``200 {"lease": "<token>", "client", "ttl_s",
"expires_in_s"}``; the client sends the token as the ``X-Lease: <token>`` header on every later
request. Each request that carries the valid token renews the lease (so does ``POST /lease/renew``,
answering ``{"expires_in_s"}``); a lease whose holder sent nothing for ``ttl_s`` lapses (and a
motion still running under it is stopped). ``POST /lease/release`` (with the header) gives it
back at once (a running motion is stopped). While one client holds it, ``POST /lease`` and every
command from another client answer ``409 {"detail": "<who holds it, since when, until when>",
"reason": "held"|"missing"|"expired", "holder": {"client", "age_s", "expires_in_s"}}`` with a
``Retry-After`` header (seconds until it lapses unless renewed); the client may wait and try again.
``GET /lease`` shows ``{"held", "client", "age_s", "expires_in_s"}`` (never the token).

**Each move's own outcome.** ``/status`` carries ``outcomes`` (the last 16 moves by id) and
``last_move``: ``{"id", "state", "reached", "error_rad", "target", "final", "ticks"}`` where
``state`` is ``running``, ``reached`` (settled within ``reach_tol`` of its target), ``ticks_done``
(a ``ticks`` move ran its control periods; ``reached`` says whether it got there), ``cut_short``
(the server's ``max_ticks`` cap ended it first), ``stalled`` (it stopped moving short of the
target), ``stopped`` (``/stop``, a lapsed or released lease), ``superseded`` (the next move
started first) or ``fault`` (an error latched). A client that sees idle checks its own move's state.

A motion runs on a worker thread: each tick sends one waypoint to the backend driver (one control
period of the sim), limited to ``speed * dt`` per tick, until the arm settles or ``max_ticks``
pass; ``ticks`` runs exactly that many control periods (the sim env's timing, one per step).
Move ids are de-duplicated (the last 256 are remembered); a duplicate is acknowledged, not run.

Every request is validated before it takes effect (strict pydantic models of
:mod:`~teachbot.robots.arm.server.models`: finite, signed, ranged fields, bounded ids and bodies);
a refused request changes nothing and its move id is not recorded. ``speed`` must be in
[``min_speed``, ``max_speed``]; the server checks the commanded *path* (every waypoint of the interpolated
motion), not only the target, and counts, independently of any client, every target or path
outside its joint limits (``violations``; such moves are refused with 422). Every waypoint the
motion thread sends is checked once more (``tick_violations``, clamped; 0 unless a bug lets one
through). The motion thread survives any exception (error latched, safe stop) and ``/stop`` takes
no input, so it always answers. Faults (``/admin/faults`` or the CLI):
``latency_s`` (added to every call), ``drop_rate`` (connection dropped mid-reply, *after* the
request took effect), ``lose_rate`` (dropped *before* it took effect), ``error_rate`` (HTTP 500 after the request took effect), ``malformed_rate``
(truncated JSON), ``stuck`` (motions never finish), ``overcurrent`` (amps added to the currents;
above ``trip_current`` the arm latches an "overload" error until /recover), ``paths`` (which
calls the rate faults hit; default all but admin). Rates use a seeded generator.
"""

import collections
import logging
import secrets
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import ValidationError

from teachbot.robots.arm.limits import TableWorkspace
from teachbot.robots.arm.server.models import Limits, request_models, short_errors
from teachbot.robots.base import RobotDriver

log = logging.getLogger(__name__)


RENDER_SIZES = ((160, 120), (320, 240), (640, 480))  # (w, h); /camera.* sizes are capped at 640 x 480


#: paths that need the control lease (everything else is a read, a stop or fault injection)
COMMAND_PATHS = ("/move", "/gripper", "/recover", "/admin/reset")
LEASE_HEADER = "x-lease"
LEASE_TTL_S = 10.0


class ControlLease:
    """Who may command the arm: at most one holder, identified by a random token (thread-safe).

    The holder's every request renews it (:meth:`check`); silence for ``ttl_s`` lets it lapse.
    ``clock`` is injectable for tests."""

    def __init__(self, clock: Any = time.monotonic):
        self.clock = clock
        self._lock = threading.Lock()
        self.token: str | None = None
        self.client = ""
        self.ttl_s = LEASE_TTL_S
        self.taken = self.last = 0.0
        self.stats = {"granted": 0, "refused": 0, "lapsed": 0, "released": 0}

    def _lapse_locked(self, now: float) -> bool:
        if self.token is not None and now - self.last > self.ttl_s:
            self.token = None
            self.stats["lapsed"] += 1
            return True
        return False

    def lapse(self) -> bool:
        """Clear a lease whose holder went silent; True once, when it lapses now."""
        with self._lock:
            return self._lapse_locked(self.clock())

    def holder(self) -> dict[str, Any]:
        with self._lock:
            now = self.clock()
            self._lapse_locked(now)
            if self.token is None:
                return {"held": False}
            return {
                "held": True,
                "client": self.client,
                "age_s": round(now - self.taken, 3),
                "expires_in_s": round(max(0.0, self.ttl_s - (now - self.last)), 3),
            }

    def _refusal(self, reason: str) -> tuple[int, dict[str, Any]]:
        """409 naming the holder (called with the lock held)."""
        now = self.clock()
        self.stats["refused"] += 1
        if self.token is None:
            what = {
                "missing": "this request needs the control lease: POST /lease first and send its token "
                "as the X-Lease header",
                "expired": "your control lease lapsed or was released and nobody holds it now: "
                "POST /lease again",
            }[reason]
            return 409, {"detail": what, "reason": reason, "holder": None}
        age, left = now - self.taken, max(0.0, self.ttl_s - (now - self.last))
        h = {"client": self.client, "age_s": round(age, 3), "expires_in_s": round(left, 3)}
        lead = {
            "held": "the arm is commanded by another client",
            "missing": "no lease given, and the arm is commanded by another client",
            "expired": "your lease is not the current one: the arm is commanded by another client",
        }[reason]
        detail = (
            f"{lead} ({self.client!r}, lease taken {age:.1f} s ago, expires in {left:.1f} s unless "
            "renewed); wait for it to be released or to lapse, then POST /lease"
        )
        return 409, {"detail": detail, "reason": reason, "holder": h}

    def acquire(self, client: str, ttl_s: float = LEASE_TTL_S) -> tuple[int, dict[str, Any]]:
        with self._lock:
            now = self.clock()
            self._lapse_locked(now)
            if self.token is not None:
                return self._refusal("held")
            self.token, self.client, self.ttl_s = secrets.token_urlsafe(18), client, float(ttl_s)
            self.taken = self.last = now
            self.stats["granted"] += 1
            return 200, {
                "lease": self.token,
                "client": client,
                "ttl_s": self.ttl_s,
                "expires_in_s": self.ttl_s,
            }

    def _matches(self, token: str | None) -> bool:
        return bool(token) and self.token is not None and secrets.compare_digest(str(token), self.token)

    def check(self, token: str | None) -> tuple[int, dict[str, Any]] | None:
        """None if ``token`` is the current lease (and renew it); else the 409 refusal."""
        with self._lock:
            now = self.clock()
            self._lapse_locked(now)
            if self._matches(token):
                self.last = now
                return None
            return self._refusal("expired" if token else "missing")

    def holds(self, token: str | None) -> bool:
        """Is ``token`` the current, live lease? (No renewal.)"""
        with self._lock:
            self._lapse_locked(self.clock())
            return self._matches(token)

    def renew(self, token: str | None) -> tuple[int, dict[str, Any]]:
        refused = self.check(token)
        if refused is not None:
            return refused
        return 200, {"expires_in_s": self.ttl_s, "client": self.client}

    def release(self, token: str | None) -> tuple[int, dict[str, Any]]:
        with self._lock:
            self._lapse_locked(self.clock())
            if not self._matches(token):
                return self._refusal("expired" if token else "missing")
            self.token = None
            self.stats["released"] += 1
            return 200, {"released": True}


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


class ArmServer:
    """The arm state machine behind the HTTP API (thread-safe; usable without HTTP in tests).

    ``backend`` is any :class:`RobotDriver` (the MuJoCo sim, the sim point, a real servo bus).
    Every waypoint the motion planner produces is checked against ``[low, high]`` before it is
    sent (``tick_violations`` counts the ones that were not, and they are clamped); measured
    positions beyond ``state_tol`` outside the limits are counted in ``state_excursions``.
    """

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
        limits: Limits | None = None,
        state_tol: float = 0.06,
        workspace: TableWorkspace | None = None,
        reach_tol: float = 0.05,
    ):
        self.backend, self.dt = backend, float(dt)
        self.low, self.high = np.asarray(low, float), np.asarray(high, float)
        self.n = len(self.low)
        if self.low.shape != self.high.shape or not np.all(self.low <= self.high):
            raise ValueError(f"joint limits low {self.low} / high {self.high} do not form a box")
        self.max_ticks, self.settle_tol, self.realtime = max_ticks, settle_tol, realtime
        self.trip_current, self.state_tol = trip_current, state_tol
        self.reach_tol = float(reach_tol)  # rad: a move "reached" its target within this
        self.lease = ControlLease()
        self.outcomes: collections.OrderedDict[str, dict[str, Any]] = collections.OrderedDict()
        self._move: dict[str, Any] | None = None  # the outcome record of the motion running now
        self.workspace = workspace  # None: joint limits only (e.g. the point backend)
        self.limits = limits or Limits(n=self.n)
        if self.limits.n != self.n:
            raise ValueError(f"limits.n={self.limits.n} but the arm has {self.n} joints")
        self.models = request_models(self.limits)
        self.lock = threading.RLock()
        self.wake = threading.Condition(self.lock)
        self.faults = Faults()
        self.rng = np.random.default_rng(0)
        self.recent: collections.OrderedDict[str, None] = collections.OrderedDict()
        self.stats: dict[str, float] = dict.fromkeys(  # counts (int) and max_excursion (rad)
            ("moves", "duplicates", "violations", "refused", "ticks", "tick_violations", "state_excursions")
            + ("stops", "requests", "motion_faults", "cut_short", "lease_stops"),
            0,
        )
        self.stats["max_excursion"] = 0.0  # rad: how far a *measured* position went past a limit
        self.moving = False
        self.error: str | None = None
        self.gripper = 1.0
        self.last_id = ""
        self._speed: float | None = None
        self._ticks_left: int | None = None
        self._ticks_done = 0
        self._alive = True
        self.backend.connect()
        start = np.zeros(self.n) if home is None else np.asarray(home, float)
        self.state = self.backend.reset(start)
        self._target = self._cmd = self._clip(self.state.positions)
        self.worker = threading.Thread(target=self._run, name="arm-server-motion", daemon=True)
        self.worker.start()

    def _clip(self, q: np.ndarray) -> np.ndarray:
        return np.minimum(np.maximum(np.asarray(q, float), self.low), self.high)

    def _outside(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        return bool(np.any(q < self.low - tol) or np.any(q > self.high + tol))

    # -- motion worker -----------------------------------------------------------------------
    def _run(self) -> None:
        while True:
            with self.wake:
                while self._alive and not self.moving:
                    self.wake.wait()
                if not self._alive:
                    return
                try:
                    self._tick()
                except Exception as e:  # noqa: BLE001 - the motion thread must survive anything
                    self._motion_fault(e)
                stuck = self.faults.stuck
            if self.realtime or stuck:  # a stuck motion must not spin a core while it "moves"
                time.sleep(self.dt)

    def _motion_fault(self, e: BaseException) -> None:
        """A tick raised: log it, latch an error (moves refused until /recover) and stop safely."""
        log.exception("arm server: motion tick failed; stopping")
        self.stats["motion_faults"] += 1
        self.error = f"motion fault: {type(e).__name__}: {str(e)[:120]}"
        self._halt("fault", self.error)

    def _next_waypoint(self, cmd: np.ndarray, target: np.ndarray, speed: float | None) -> np.ndarray:
        step = target - cmd
        if speed is not None:
            lim = speed * self.dt  # speed > 0 is guaranteed by the request model
            step = np.minimum(np.maximum(step, -lim), lim)
        return cmd + step

    def _tick(self) -> None:
        if self.lease.lapse():  # its holder went silent: nobody is commanding this motion any more
            self.stats["lease_stops"] += 1
            self._halt("stopped", "control lease lapsed")
            return
        wp = self._next_waypoint(self._cmd, self._target, self._speed)
        if not np.isfinite(wp).all() or self._outside(wp):
            self.stats["tick_violations"] += 1  # the planner would have left the limits (> 1e-9 rad)
        wp = self._clip(np.nan_to_num(wp, nan=0.0))  # and rounding error never leaves them either
        self._cmd = wp
        self.backend.command(self._cmd)
        self.state = self.backend.read()
        self.stats["ticks"] += 1
        self._ticks_done += 1
        q = np.asarray(self.state.positions, float)
        exc = float(np.max(np.maximum(q - self.high, self.low - q), initial=0.0))
        if exc > self.stats["max_excursion"]:
            self.stats["max_excursion"] = exc  # measured: overshoot of the plant, noise
        if exc > self.state_tol or not np.isfinite(q).all():
            self.stats["state_excursions"] += 1
        self._check_current()
        if self.faults.stuck or not self.moving:
            return  # "motion that never finishes" keeps reporting moving; an overload halted it
        if self._ticks_left is not None:
            self._ticks_left -= 1
            if self._ticks_left <= 0:
                self.moving = False
                self._end_move("ticks_done")
            return
        at = np.allclose(self._cmd, self._target)
        reached = at and np.max(np.abs(self.state.positions - self._target)) < self.settle_tol
        still = at and np.max(np.abs(self.state.velocities)) < self.settle_tol
        if reached or (still and self._ticks_done > 2):
            self.moving = False
            self._end_move("reached" if self._error_rad() <= self.reach_tol else "stalled")
        elif self._ticks_done >= self.max_ticks:
            self.moving = False
            if self._error_rad() <= self.reach_tol:  # there, still settling: reached
                self._end_move("reached")
            else:
                self.stats["cut_short"] += 1
                self._end_move("cut_short", f"the server's cap of {self.max_ticks} control periods ended it")

    def _error_rad(self) -> float:
        rec = self._move
        if rec is None:
            return 0.0
        q = np.asarray(self.state.positions, float)
        return float(np.max(np.abs(q - np.asarray(rec["target"], float)), initial=0.0))

    def _end_move(self, state: str, why: str | None = None) -> None:
        """Close the running move's outcome record (``state``: see the module docstring)."""
        rec = self._move
        if rec is None:
            return
        err = self._error_rad()
        rec.update(
            state=state,
            reached=bool(err <= self.reach_tol) and state not in ("superseded", "fault"),
            error_rad=round(err, 6),
            final=_show(self.state.positions),
            ticks=self._ticks_done,
        )
        if why:
            rec["why"] = why
        self._move = None

    def _check_current(self) -> None:
        cur = self.currents()
        if self.error is None and (not np.isfinite(cur).all() or np.max(np.abs(cur)) > self.trip_current):
            self.error = f"overload: |current| {np.max(np.abs(cur)):.2f} A > {self.trip_current} A"
            self._halt("fault", self.error)

    def _halt(self, state: str = "stopped", why: str | None = None) -> bool:
        """Stop now; True if the backend acknowledged. Never raises (an e-stop must always answer).
        A motion still running ends with ``state`` (its outcome record says ``why``)."""
        was_moving = self.moving
        self.moving = False
        self._ticks_left = None
        ok = True
        try:
            self.backend.stop()
            self.state = self.backend.read()
        except Exception:  # noqa: BLE001
            log.exception("arm server: backend stop/read failed")
            ok = False
        self._target = self._cmd = self._clip(self.state.positions)
        if was_moving or self._move is not None:
            self._end_move(state, why)
        return ok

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
        """Motion status plus the state (so a client that sees "idle" has its observation too),
        and each recent move's own outcome (``outcomes`` by id, ``last_move``)."""
        with self.lock:
            st = self.read()
            if not self.moving and self._move is not None:  # ended outside the planner (a backend fault)
                self._end_move("fault" if self.error else "stopped", self.error)
            outs = {k: dict(v) for k, v in self.outcomes.items()}
            last = outs.get(self.last_id)
            st.update(last_id=self.last_id, recent_ids=list(self.recent)[-16:], outcomes=outs, last_move=last)
            return st

    def outcome(self, cid: str) -> dict[str, Any] | None:
        """The outcome record of move ``cid`` (None if it is not among the last 16)."""
        with self.lock:
            rec = self.outcomes.get(cid)
            return None if rec is None else dict(rec)

    def _remember(self, cid: str) -> None:
        self.recent[cid] = None
        while len(self.recent) > 256:
            self.recent.popitem(last=False)
        self.last_id = cid

    def planned_path(self, target: np.ndarray, speed: float | None, ticks: int | None) -> np.ndarray:
        """The waypoints the motion would command (one per tick, at most ``max_ticks`` / ``ticks``)."""
        n_ticks = ticks if ticks is not None else self.max_ticks
        if speed is None:
            return target[None, :]  # one jump; the servo's own controller does the rest
        dist = float(np.max(np.abs(target - self._cmd)))
        k = min(n_ticks, int(np.ceil(dist / max(speed * self.dt, 1e-12))) + 1)
        steps = np.arange(1, k + 1)[:, None] * speed * self.dt
        return self._cmd + np.clip(target - self._cmd, -steps, steps)

    def move(
        self,
        cid: str,
        joints: list[float],
        mode: str = "absolute",
        speed: float | None = None,
        ticks: int | None = None,
    ) -> tuple[int, dict[str, Any]]:
        """Validate, then start a motion. A refused move changes nothing (its id is not recorded)."""
        try:
            m = self.models["move"].model_validate(
                {"id": cid, "joints": joints, "mode": mode, "speed": speed, "ticks": ticks}
            )
        except ValidationError as e:
            self.stats["refused"] += 1
            return 422, {"detail": f"bad move: {short_errors(e)}"}
        with self.wake:
            if m.id in self.recent:
                self.stats["duplicates"] += 1
                return 200, {"id": m.id, "duplicate": True}
            if self.error is not None:
                self.stats["refused"] += 1
                return 409, {"detail": f"arm in error state: {self.error}; POST /recover"}
            j = np.asarray(m.joints, float)
            with np.errstate(over="ignore"):  # 1.7e308 + 1.7e308 = inf: refused just below
                target = j + (self.state.positions if m.mode == "relative" else 0.0)
            # the target first: planning towards an infinite one overflowed (HTTP 500, found by the fuzz)
            off = not np.isfinite(target).all() or self._outside(target)
            path = target[None, :] if off else self.planned_path(target, m.speed, m.ticks)
            bad = [i for i, w in enumerate(path) if not np.isfinite(w).all() or self._outside(w)]
            if off or bad:
                self.stats["violations"] += 1  # counted by the server, whatever the client believes
                self.stats["refused"] += 1
                where = "target" if off else f"path waypoint {bad[0]}"
                return 422, {"detail": f"{where} {_show(target)} outside joint limits"}
            ws = self.workspace
            low = None if ws is None else ws.first_violation(self._cmd, path)
            if ws is not None and low is not None:  # inside the joint limits, but into the table
                self.stats["violations"] += 1
                self.stats["refused"] += 1
                return 422, {
                    "detail": f"path to {_show(target)} goes into the table: waypoint {low[0]} at "
                    f"{low[1]:.3f} m < {ws.min_z:.3f} m"
                }
            if self.moving and self._move is not None:
                self._end_move("superseded", f"move {m.id} started before it ended")
            self._remember(m.id)
            self.stats["moves"] += 1
            self._target, self._speed, self._ticks_left = target, m.speed, m.ticks
            self._ticks_done = 0
            self._move = {"id": m.id, "state": "running", "reached": False, "target": _show(target)}
            self.outcomes[m.id] = self._move
            while len(self.outcomes) > 16:
                self.outcomes.popitem(last=False)
            self.moving = True
            self.wake.notify_all()
            return 200, {"id": m.id, "duplicate": False}

    def stop(self, why: str = "POST /stop") -> tuple[int, dict[str, Any]]:
        with self.lock:
            self.stats["stops"] += 1
            if self._halt("stopped", why):
                return 200, {"stopped": True}
            return 503, {"stopped": False, "detail": "backend did not acknowledge the stop"}

    def release_lease(self, token: str | None) -> tuple[int, dict[str, Any]]:
        """Give the lease back; a motion still running under it is stopped."""
        with self.lock:
            code, body = self.lease.release(token)
            if code == 200 and self.moving:
                self.stats["lease_stops"] += 1
                self._halt("stopped", "control lease released")
            return code, body

    def recover(self) -> tuple[int, dict[str, Any]]:
        with self.lock:
            cur = self.currents()
            if not np.isfinite(cur).all() or np.max(cur) > self.trip_current:
                return 409, {"detail": "cannot recover: over-current persists"}
            self.error = None
            return 200, {"error": None}

    def reset(self, positions: list[float] | None = None, seed: int | None = None) -> dict[str, Any]:
        """Admin: jump the simulated arm to ``positions`` (default zeros, inside the joint limits),
        clear error and motion; ``seed`` re-seeds the sim's observation noise. Bad input: ValueError."""
        try:
            m = self.models["reset"].model_validate({"positions": positions, "seed": seed})
        except ValidationError as e:
            raise ValueError(f"bad reset: {short_errors(e)}") from None
        p = np.zeros(self.n) if m.positions is None else np.asarray(m.positions, float)
        if self._outside(p):
            raise ValueError(f"bad reset: positions {_show(p)} outside joint limits")
        if self.workspace is not None and float(self.workspace.height(p)) < self.workspace.min_z:
            raise ValueError(f"bad reset: positions {_show(p)} put the arm into the table")
        with self.lock:
            rng = None if m.seed is None else np.random.default_rng(m.seed)
            state = self.backend.reset(p, rng=rng) if rng is not None else self.backend.reset(p)
            if self._move is not None:
                self._end_move("stopped", "reset")
            self.moving, self.error, self._ticks_left = False, None, None
            self.state = state
            self._target = self._cmd = self._clip(self.state.positions)
            return self.read()

    def set_faults(self, **kw: Any) -> Faults:
        """Validate and set the injected faults (ValueError naming the field; nothing changes then)."""
        try:
            m = self.models["faults"].model_validate(kw)
        except ValidationError as e:
            raise ValueError(f"bad faults: {short_errors(e)}") from None
        with self.lock:
            d = m.model_dump()
            self.faults = Faults(**{**d, "paths": tuple(d["paths"])})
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
        # Render at one of a few sizes and resize: a renderer per requested size (the sim caches
        # them) would let query parameters grow memory without bound (found by the fuzz).
        bw, bh = next(((a, b) for a, b in RENDER_SIZES if a >= w and b >= h), RENDER_SIZES[-1])
        with self.lock:
            rgb = render(width=bw, height=bh) if render else np.zeros((bh, bw, 3), np.uint8)
        if rgb.shape[:2] != (h, w):
            rgb = cv2.resize(rgb, (w, h), interpolation=cv2.INTER_AREA)
        ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(rgb[:, :, ::-1]))
        return bytes(buf) if ok else b""

    def shutdown(self) -> None:
        with self.wake:
            self._alive = False
            self.wake.notify_all()


def _show(q: np.ndarray) -> list[float]:
    """Joint values for a message (4 significant digits; np.round overflows on 1e308)."""
    return [float(f"{x:.4g}") for x in np.asarray(q, float)]
