"""``rest-arm``: a robot arm driven over a REST API with httpx (Teaching Real Robots §2.3).

The Teaching Real Robots paper (§2.3) controls the arm "using RestAPI request[s] ... low-level API control": read the
joint angles and motor currents, send angle targets, wait for the movement to finish, then
acquire the observation. This driver does that with the failure handling a real network needs:

* **a deadline on every whole call** (``timeout``: connect, headers and the whole body, not per
  read, so a server trickling bytes cannot stretch it; replies over 1 MiB are refused);
* the config is validated when built (timeouts, retries, ``speed`` finite and > 0, the URL);
* **reads are retried** with exponential backoff (``read_retries``, ``backoff_s``) on transport
  errors, 5xx and malformed JSON; after that a :class:`RobotTimeout` / :class:`RobotError` says why;
* **moves are never retried blindly**: each carries a client-generated command id that the server
  de-duplicates. When a move's outcome is unknown (timeout, dropped connection, 5xx, garbage) the
  driver asks ``status`` whether that id arrived; only if the server says it did not, and
  ``dedup_ids`` is set, is the same body (same id) sent once more. So no move runs twice.
* ``wait_idle`` polls the motion status until idle, bounded by ``move_timeout``; a motion that
  never ends sends a stop and raises RobotTimeout.
* **one commander at a time**: ``connect`` takes the server's control lease (``POST /lease``; see
  :mod:`teachbot.robots.arm.server.app`) and sends its token (``X-Lease``) with every call, which
  renews it; a lease that lapsed while the driver was idle is taken again transparently, and
  ``close`` releases it. Another client holding it: RobotError naming the holder and when its
  lease ends (or, with ``lease_wait_s``, wait up to that long for it). A server without a lease
  API (404) is driven as before.
* **each move's own outcome**: when the arm is idle again the driver reads *that* move's outcome
  (``outcomes`` in the status): a move the server cut short (its tick cap), stopped, superseded or
  ended in a fault raises :class:`MoveNotReached` with the target, where the arm ended and how far
  off; ``last_move`` keeps the record (``reached``, ``error_rad``), also for moves that stalled.
* ``stop`` uses its own client and short timeout (it is idempotent, so it may be repeated) and
  never raises: it returns whether the arm acknowledged. ``last_ok`` is the monotonic time of the
  last successful call, for the watchdog of :mod:`teachbot.envs.arm.rest`.

Endpoints and JSON field names are a :class:`RestArmEndpoints` dataclass so a user can point the
driver at their own arm's API (``RestArmEndpoints.from_dict`` reads a JSON/TOML table).
"""

from __future__ import annotations

import json
import os
import socket
import threading
import time
import uuid
from typing import Any

import httpx
import numpy as np

from teachbot.registry import register
from teachbot.robots.arm.kinematics import fk
from teachbot.robots.arm.limits import ARM_TABLE, TableWorkspace
from teachbot.robots.arm.model import JOINT_HIGH, JOINT_LOW
from teachbot.robots.arm.rest_config import MAX_REPLY, RestArmConfig, RestArmEndpoints, is_finite_number
from teachbot.robots.arm.rest_transport import deadline, deadline_transport
from teachbot.robots.base import RobotDriver, RobotError, RobotState, RobotTimeout

#: this process's control leases by (url, token, client name): {"token", "users"} (see RestArm._acquire_lease)
_SHARED_LEASES: dict[tuple[str, str | None, str], dict[str, Any]] = {}
_SHARED_LOCK = threading.Lock()


class BadReply(Exception):
    """A move's outcome is unknown (no or garbled reply)."""


class MoveNotReached(RobotError):
    """The arm is idle, but the move did not get to its target (cut short, stopped, superseded)."""


class _LeaseLost(Exception):
    """A command was refused because our control lease lapsed (nobody else may hold it)."""


@register(
    "robot",
    "rest-arm",
    description="robot arm over a REST API (httpx): timeouts, read retries, de-duplicated moves",
)
class RestArm(RobotDriver):
    def __init__(
        self,
        url: str = "http://127.0.0.1:8765",
        endpoints: RestArmEndpoints | None = None,
        n_joints: int | None = None,
        **config: Any,
    ):
        self.cfg = RestArmConfig(url=url, **config)
        self.ep = endpoints or RestArmEndpoints()
        self.n_joints = n_joints or 0
        self.client: httpx.Client | None = None
        self._stop_client: httpx.Client | None = None
        self.last_ok = time.monotonic()
        self.last_stop_ok = False
        self._idle_reply: dict[str, Any] | None = None
        self._idle_t = 0.0
        self.move_extra: dict[str, Any] = {}  # added to every command() body
        self.lease_token: str | None = None
        self._joined = False  # counted among this process's users of the shared lease
        self.last_move: dict[str, Any] | None = None  # the server's outcome record of the last move
        self.calls = {
            "reads": 0,
            "read_retries": 0,
            "moves": 0,
            "move_resends": 0,
            "stops": 0,
            "stop_failures": 0,
        }
        self._lock = threading.Lock()

    # -- connection ------------------------------------------------------------------------
    def _make_client(self, timeout: float) -> httpx.Client:
        headers = {"Authorization": f"Bearer {self.cfg.token}"} if self.cfg.token else {}
        t = httpx.Timeout(timeout, connect=min(self.cfg.connect_timeout, timeout))
        # plain http: no certificate store to load (that alone took seconds on a loaded machine)
        verify = self.cfg.url.startswith("https://")
        return httpx.Client(
            base_url=self.cfg.url, timeout=t, headers=headers, transport=deadline_transport(verify)
        )

    def connect(self) -> None:
        if self.client is None:
            self.client = self._make_client(self.cfg.timeout)
            self._stop_client = self._make_client(self.cfg.stop_timeout)
        if self.lease_token is None:
            self._acquire_lease(self.cfg.lease_wait_s)
        st = self.read()
        self.n_joints = len(st.positions)

    def close(self) -> None:
        self._release_lease()
        for c in (self.client, self._stop_client):
            if c is not None:
                c.close()
        self.client = self._stop_client = None

    # -- the control lease -----------------------------------------------------------------
    @property
    def client_name(self) -> str:
        return self.cfg.client_name or f"rest-arm@{socket.gethostname()[:32]} pid {os.getpid()}"

    def _acquire_lease(self, wait_s: float, stale: str | None = None) -> None:
        """Take the server's control lease (see the module docstring); no-op on a server without one.

        One program is one commander: drivers of this process to the same arm under the same
        ``client_name`` (a training env and its evaluation env) share one lease. ``stale``: a token the server no longer accepts."""
        if not self.cfg.lease or self.client is None:
            return
        key = (self.cfg.url, self.cfg.token, self.client_name)
        with _SHARED_LOCK:
            sh = _SHARED_LEASES.get(key)
            if sh is not None and sh["token"] != stale:
                self._join(sh)
                return
        method, path = self.ep.route("lease")
        body = {"client": self.client_name, "ttl_s": float(self.cfg.lease_ttl_s)}
        t_end = time.monotonic() + wait_s
        while True:
            try:
                status, content = self._request(self.client, method, path, body)
            except (httpx.TransportError, BadReply) as e:
                raise RobotTimeout(
                    f"rest-arm {self.cfg.url}: could not ask for the control lease: {type(e).__name__}: {e}"
                ) from None
            if status in (404, 405):
                self.lease_token = None  # an arm API without leases: nothing to take
                return
            try:
                data = json.loads(content)
            except ValueError:
                data = {}
            if status == 200 and isinstance(data, dict) and isinstance(data.get("lease"), str):
                with _SHARED_LOCK:
                    sh = _SHARED_LEASES.setdefault(key, {"token": data["lease"], "users": 0})
                    sh["token"] = data["lease"]
                    self._join(sh)
                return
            detail = data.get("detail") if isinstance(data, dict) else None
            left = t_end - time.monotonic()
            if status == 409 and left > 0:
                h = data.get("holder") if isinstance(data, dict) else None
                exp = h.get("expires_in_s", 0.5) if isinstance(h, dict) else 0.5
                time.sleep(min(max(float(exp) if is_finite_number(exp) else 0.5, 0.05), 0.5, left))
                continue
            waited = f" (waited {wait_s:.1f} s)" if wait_s > 0 else ""
            text = detail or content[:200].decode("utf-8", errors="replace")
            raise RobotError(f"rest-arm {self.cfg.url}: cannot take control{waited}: HTTP {status}: {text}")

    def _join(self, sh: dict[str, Any]) -> None:
        """Use the process's shared lease (called with _SHARED_LOCK held)."""
        if not self._joined:
            sh["users"] += 1
            self._joined = True
        self._set_lease(sh["token"])

    def _set_lease(self, token: str | None) -> None:
        self.lease_token = token
        for c in (self.client, self._stop_client):
            if c is None:
                continue
            if token is None:
                c.headers.pop(self.ep.lease_header, None)
            else:
                c.headers[self.ep.lease_header] = token

    def _release_lease(self) -> None:
        """Give the lease back (best effort: a lease not released lapses after ``lease_ttl_s``)."""
        if not self._joined:
            return
        key = (self.cfg.url, self.cfg.token, self.client_name)
        with _SHARED_LOCK:
            sh = _SHARED_LEASES.get(key)
            last = sh is not None and sh["users"] <= 1
            if sh is not None:
                sh["users"] -= 1
                if last:
                    del _SHARED_LEASES[key]
            self._joined = False
        token = sh["token"] if sh is not None else None
        self._set_lease(None)
        if not last or token is None or self._stop_client is None:
            return  # another driver of this process still commands the arm with it
        method, path = self.ep.route("lease_release")
        try:
            self._request(self._stop_client, method, path, {}, {self.ep.lease_header: token})
        except (httpx.HTTPError, BadReply):
            pass

    # -- low-level calls -------------------------------------------------------------------
    def _call(
        self, name: str, body: dict[str, Any] | None = None, client: httpx.Client | None = None
    ) -> dict[str, Any]:
        """One request, no retry. Raises httpx errors, BadReply (5xx / garbage) or RobotError (4xx)."""
        c = client or self.client
        if c is None:
            raise RobotError(f"rest-arm {self.cfg.url}: {name} before connect()")
        method, path = self.ep.route(name)
        status, content = self._request(c, method, path, body)
        text = content[:400].decode("utf-8", errors="replace")
        if status == 409 and self.lease_token is not None and c is self.client:
            if _lease_reason(content) in ("expired", "missing"):
                raise _LeaseLost(text)
        if 400 <= status < 500:
            raise RobotError(f"rest-arm {method} {path}: HTTP {status}: {text[:200]}")
        if status >= 500:
            raise BadReply(f"HTTP {status}: {text[:200]}")
        try:
            data = json.loads(content)
        except (json.JSONDecodeError, ValueError):
            raise BadReply(f"malformed JSON reply {text[:80]!r}") from None
        if not isinstance(data, dict):
            raise BadReply(f"reply is not a JSON object: {text[:80]!r}")
        if c is self.client:  # a stop answered is not the work the watchdog waits for
            self.last_ok = time.monotonic()
        return data

    def _command_call(self, name: str, body: dict[str, Any]) -> dict[str, Any]:
        """A command (refused by the server, so not executed, when our lease lapsed): take the
        lease again once if nobody else holds it, then send the same body once more."""
        try:
            return self._call(name, body)
        except _LeaseLost:
            self._acquire_lease(0.0, stale=self.lease_token)  # RobotError naming another holder
            return self._call(name, body)

    def _request(
        self,
        c: httpx.Client,
        method: str,
        path: str,
        body: dict[str, Any] | None,
        headers: dict[str, str] | None = None,
    ) -> tuple[int, bytes]:
        """One request under a deadline for the *whole* call (connect, headers and every body
        chunk), not per read: a server that trickles bytes cannot stretch it. Replies are capped."""
        limit = c.timeout.read if c.timeout.read is not None else self.cfg.timeout
        t_end = time.monotonic() + limit
        t = httpx.Timeout(limit, connect=min(self.cfg.connect_timeout, limit))
        kw: dict[str, Any] = {"timeout": t} if body is None else {"timeout": t, "json": body}
        if headers:
            kw["headers"] = headers
        data = bytearray()
        # every socket operation gets at most the time left (rest_transport): a server that drips
        # its status line, headers or body cannot stretch the call past ``limit``
        try:
            with deadline(limit), c.stream(method, path, **kw) as r:
                for chunk in r.iter_bytes():
                    data += chunk
                    if len(data) > MAX_REPLY:
                        raise BadReply(f"reply over {MAX_REPLY} bytes")
                    if time.monotonic() > t_end:
                        raise httpx.ReadTimeout(f"reply not complete within the {limit:.2f} s deadline")
                if time.monotonic() > t_end:
                    raise httpx.ReadTimeout(f"reply not complete within the {limit:.2f} s deadline")
                return r.status_code, bytes(data)
        except httpx.TimeoutException as e:
            if "deadline" in str(e):
                raise
            raise type(e)(f"no complete reply within the {limit:.2f} s deadline ({e})") from None

    def _read_call(self, name: str) -> dict[str, Any]:
        """A read with retries and exponential backoff (reads are safe to repeat)."""
        err: BaseException | None = None
        for k in range(self.cfg.read_retries + 1):
            if k:
                self.calls["read_retries"] += 1
                time.sleep(self.cfg.backoff_s * 2 ** (k - 1))
            try:
                return self._call(name)
            except (httpx.TransportError, BadReply) as e:
                err = e
        method, path = self.ep.route(name)
        what = f"rest-arm {method} {self.cfg.url}{path} failed {self.cfg.read_retries + 1} times: {type(err).__name__}: {err}"
        if isinstance(err, (httpx.TimeoutException, httpx.NetworkError)):
            raise RobotTimeout(what)
        raise RobotError(what)

    # -- reading ---------------------------------------------------------------------------
    def read(self) -> RobotState:
        """Joint angles, velocities, currents (``efforts``) and gripper. If the status reply that
        ended the last move carried the state (``state_in_status``), that reply is used once: it is
        the reading "when the robot finishes its movement" (Teaching Real Robots §2.3) and saves a round trip."""
        self.calls["reads"] += 1
        d, self._idle_reply = self._idle_reply, None
        if d is None or time.monotonic() - self._idle_t > 0.05:  # only straight after the move
            d = self._read_call("state")
        return self._parse_state(d)

    def _parse_state(self, d: dict[str, Any]) -> RobotState:
        ep = self.ep
        try:
            pos = np.asarray(d[ep.positions_key], dtype=np.float64)
            vel = np.asarray(d.get(ep.velocities_key, np.zeros_like(pos)), dtype=np.float64)
            cur = d.get(ep.currents_key)
            eff = None if cur is None else np.asarray(cur, dtype=np.float64)
        except (KeyError, TypeError, ValueError) as e:
            raise RobotError(f"rest-arm: state reply lacks or garbles {e}: {str(d)[:200]}") from None
        if (
            pos.ndim != 1
            or pos.size == 0
            or (self.n_joints and pos.shape != (self.n_joints,))
            or vel.shape != pos.shape
        ):
            raise RobotError(f"rest-arm: state reply has positions {pos.shape}, velocities {vel.shape}")
        vals = (("positions", pos), ("velocities", vel), ("currents", eff))
        bad = [k for k, v in vals if v is not None and not np.isfinite(v).all()]
        if bad:  # a NaN reading must never reach an observation
            raise RobotError(f"rest-arm: state reply has non-finite {', '.join(bad)}: {str(d)[:200]}")
        sensors: dict[str, np.ndarray] = {}
        if ep.gripper_key in d and d[ep.gripper_key] is not None:
            sensors["gripper"] = np.atleast_1d(np.asarray(d[ep.gripper_key], dtype=np.float64))
        if d.get(ep.error_key):
            sensors["error"] = np.array([1.0])
        return RobotState(pos, vel, eff, sensors)

    def status(self) -> dict[str, Any]:
        """The arm's motion status (moving, error, recent move ids), read with retries."""
        return self._read_call("status")

    # -- moving ----------------------------------------------------------------------------
    def move(
        self,
        joints: np.ndarray,
        relative: bool = False,
        speed: float | None = None,
        wait: bool = True,
        timeout: float | None = None,
        extra: dict[str, Any] | None = None,
    ) -> str:
        """Move to absolute joint targets (or by offsets if ``relative``); returns the command id.
        ``extra``: more JSON fields for the arm's API (e.g. the fake server's ``ticks``)."""
        j = np.asarray(joints, dtype=np.float64)
        if j.shape != (self.n_joints,) or not np.isfinite(j).all():
            raise RobotError(f"rest-arm: refusing move {j} (expected {self.n_joints} finite values)")
        if speed is not None and not (is_finite_number(speed) and speed > 0):
            raise RobotError(f"rest-arm: refusing move with speed {speed!r} (must be a finite number > 0)")
        ep, cid = self.ep, uuid.uuid4().hex
        body: dict[str, Any] = {
            ep.id_key: cid,
            ep.joints_key: j.tolist(),
            ep.mode_key: "relative" if relative else "absolute",
        }
        sp = speed if speed is not None else self.cfg.speed
        if sp is not None:
            body[ep.speed_key] = float(sp)
        body.update(extra or {})
        self._idle_reply = None
        self._send_once(body, cid)
        if wait:
            self.wait_idle(cid, timeout)
        return cid

    def _send_once(self, body: dict[str, Any], cid: str) -> None:
        with self._lock:
            self.calls["moves"] += 1
            for attempt in range(2 if self.cfg.dedup_ids else 1):
                try:
                    self._command_call("move", body)
                    return
                except (httpx.TransportError, BadReply) as e:
                    why = f"{type(e).__name__}: {e}"
                # Outcome unknown: did the server get it? (Never resend without asking.)
                if self._accepted(cid):
                    return
                if attempt == 0 and self.cfg.dedup_ids:
                    self.calls["move_resends"] += 1  # same id: a server that got it after all drops the copy
            raise RobotError(
                f"rest-arm: move {cid[:8]} not confirmed by the arm ({why}); not retried further"
            )

    def _accepted(self, cid: str) -> bool:
        try:
            ids = self.status().get(self.ep.recent_ids_key) or []
        except RobotError as e:
            raise RobotError(f"rest-arm: move {cid[:8]} outcome unknown and status unreachable: {e}") from e
        return cid in ids

    def wait_idle(self, cid: str | None = None, timeout: float | None = None) -> dict[str, Any]:
        """Poll the status until the arm is idle (after ``cid`` if given); stop + RobotTimeout past ``timeout``."""
        limit = self.cfg.move_timeout if timeout is None else timeout
        t_end = time.monotonic() + limit
        ep = self.ep
        pause = 0.001
        while True:
            st = self.status()
            if st.get(ep.error_key):
                raise RobotError(f"rest-arm: arm reports error state {st[ep.error_key]!r}; call recover()")
            seen = cid is None or cid in (st.get(ep.recent_ids_key) or [cid])
            if seen and not st.get(ep.moving_key, False):
                if self.cfg.state_in_status and ep.positions_key in st:
                    self._idle_reply, self._idle_t = st, time.monotonic()
                if cid is not None:
                    self._check_outcome(cid, st)
                return st
            if time.monotonic() >= t_end:
                self.stop()
                raise RobotTimeout(
                    f"rest-arm: motion {str(cid)[:8]} did not finish within {limit:.2f} s; stop sent"
                )
            time.sleep(pause)
            pause = min(2 * pause, self.cfg.poll_s)

    def _check_outcome(self, cid: str, st: dict[str, Any]) -> None:
        """Did move ``cid`` itself reach its target? (A server without outcomes: not checked.)"""
        outs = st.get(self.ep.outcomes_key)
        rec = outs.get(cid) if isinstance(outs, dict) else None
        if not isinstance(rec, dict):
            return
        self.last_move = rec
        state = rec.get("state")
        if state in ("cut_short", "stopped", "superseded", "fault"):
            why = f": {rec['why']}" if rec.get("why") else ""
            raise MoveNotReached(
                f"rest-arm: move {cid[:8]} ended {state}{why}; target {rec.get('target')}, the arm is at "
                f"{rec.get('final')} ({rec.get('error_rad')} rad off)"
            )

    def command(self, target: np.ndarray, **kwargs: Any) -> None:
        """RobotDriver API: an absolute joint target, waiting until the motion is done (Teaching Real Robots §2.3).

        An env's step is one such command; a move the server's tick cap cut short is an outcome the
        env observes in the next reading (``last_move`` keeps it), not an error. A move that was
        stopped, superseded or ended in a fault still raises :class:`MoveNotReached`."""
        extra = kwargs.get("extra") or self.move_extra
        try:
            self.move(
                target, relative=False, speed=kwargs.get("speed"), wait=kwargs.get("wait", True), extra=extra
            )
        except MoveNotReached:
            if (self.last_move or {}).get("state") != "cut_short":
                raise

    def gripper(self, close: bool) -> None:
        body = {self.ep.id_key: uuid.uuid4().hex, "action": "close" if close else "open"}
        try:
            self._command_call("gripper", body)
        except (httpx.TransportError, BadReply) as e:
            raise RobotError(f"rest-arm: gripper {'close' if close else 'open'} failed: {e}") from e

    # -- safety ----------------------------------------------------------------------------
    def stop(self) -> None:
        """Ask the arm to halt now (own client, short timeout, up to 2 tries; idempotent). Never raises;
        ``last_stop_ok`` says whether the arm acknowledged."""
        self.calls["stops"] += 1
        self.last_stop_ok = False
        if self._stop_client is None:
            return
        for _ in range(2):
            try:
                self._call("stop", {}, client=self._stop_client)
                self.last_stop_ok = True
                return
            except (httpx.HTTPError, BadReply, RobotError):
                continue
        self.calls["stop_failures"] += 1

    def recover(self) -> RobotState:
        """Clear the arm's error state (e.g. after an overload) and check that it cleared."""
        try:
            self._command_call("recover", {})
        except (httpx.TransportError, BadReply) as e:
            raise RobotError(f"rest-arm: recover failed: {e}") from e
        st = self.read()
        if "error" in st.sensors:
            raise RobotError("rest-arm: arm still in error state after recover")
        return st

    def reset(
        self, positions: np.ndarray | None = None, rng: np.random.Generator | None = None
    ) -> RobotState:
        """Drive to ``positions`` (default: all zeros) after clearing any error; wait until idle."""
        if self.client is None:
            self.connect()
        st = self.read()
        if "error" in st.sensors:
            self.recover()
        self.move(np.zeros(self.n_joints) if positions is None else positions, wait=True)
        return self.read()


def sim_arm_backend(real: bool = False, real_seed: int = 0) -> tuple[Any, np.ndarray, np.ndarray, float]:
    """(sim-arm driver, joint low, joint high, control period) for the fake server.

    ``real``: ``arm-reach-real``'s arm (REAL_RANGES drawn with ``real_seed``, 2 ms physics, delay, noise)."""
    from teachbot.robots.arm.sim import SimArm, real_arm

    robot = real_arm(real_seed) if real else SimArm()  # the very robot arm-reach / arm-reach-real use
    return robot, JOINT_LOW.copy(), JOINT_HIGH.copy(), robot.control_dt


class FKRestArm(RestArm):
    """A REST arm whose ``sensors["tool"]`` is the forward kinematics of the reported angles.

    ``jump_reset`` (only for the fake server): reset by ``POST /admin/reset`` (jump to the start
    angles at rest, noise re-seeded from the episode's rng) instead of driving there, so seeded
    episodes are reproducible bit for bit; a real arm always drives.
    """

    jump_reset = False
    #: the arm's table: a target whose joint-space path would go into it is shortened to the last
    #: clear point before it is sent (the server refuses such a move; a policy's step must not fail)
    workspace: TableWorkspace | None = ARM_TABLE

    def command(self, target: np.ndarray, **kwargs: Any) -> None:
        t = np.asarray(target, dtype=np.float64)
        if self.workspace is not None and t.shape == (self.n_joints,) and np.isfinite(t).all():
            start = self._sent if self._sent is not None else self.read().positions
            t = self.workspace.limit(start, t)
        super().command(t, **kwargs)
        self._sent = t

    _sent: np.ndarray | None = None  # the last target sent (the server plans its path from it)

    def stop(self) -> None:
        self._sent = None  # halted somewhere on the way: plan the next command from the measured pose
        super().stop()

    def reset(
        self, positions: np.ndarray | None = None, rng: np.random.Generator | None = None
    ) -> RobotState:
        self._sent = None  # the next command plans from the measured pose
        if not self.jump_reset:
            return super().reset(positions, rng)
        if self.client is None:
            self.connect()
        assert self.client is not None
        q = np.zeros(self.n_joints) if positions is None else np.asarray(positions, float)
        body: dict[str, Any] = {"positions": q.tolist()}
        if rng is not None:
            body["seed"] = int(rng.integers(2**31))
        r = self.client.post("/admin/reset", json=body)
        if r.status_code == 409 and self.lease_token is not None and _lease_reason(r.content):
            self._acquire_lease(
                0.0, stale=self.lease_token
            )  # our lease lapsed between episodes: take it again once
            r = self.client.post("/admin/reset", json=body)
        if r.status_code != 200:
            raise RobotError(f"fake arm: /admin/reset answered HTTP {r.status_code}: {r.text[:200]}")
        return self.read()

    def read(self) -> RobotState:
        s = super().read()
        s.sensors["tool"] = fk(s.positions)
        return s


def _lease_reason(content: bytes) -> str | None:
    """The ``reason`` of a lease refusal (409) from the arm server, if that is what it is."""
    try:
        d = json.loads(content)
    except ValueError:
        return None
    r = d.get("reason") if isinstance(d, dict) else None
    return r if isinstance(r, str) else None


class Watchdog:
    """Sends ``robot.stop()`` once whenever no call succeeded for ``timeout`` s while armed."""

    def __init__(self, robot: RestArm, timeout: float):
        self.robot, self.timeout = robot, timeout
        self.armed = False
        self.trips = 0
        self._fired_for = -1.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="rest-arm-watchdog", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        period = min(0.05, self.timeout / 4)
        while not self._stop.wait(period):
            last = self.robot.last_ok
            if self.armed and time.monotonic() - last > self.timeout and self._fired_for != last:
                self._fired_for = last  # once per silence: re-armed by the next successful call
                self.trips += 1
                self.robot.stop()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(1.0)
