"""The real arm behind the arm server's REST API: ``teachbot robot serve-dynamixel``.

The HTTP side, move validation, joint limits (target and path), move-id de-duplication, current
lockdown, e-stop and token are the arm server's own, shared with the fake
(:class:`~teachbot.robots.arm.server.state.ArmServer` + :func:`~teachbot.robots.arm.server.app.create_app`):
only the backend differs. This module adds what a real bus needs:

* :class:`GuardedArm` wraps the :class:`~teachbot.robots.arm.dynamixel.driver.DynamixelArm`: a fault
  (a servo that stops answering, a corrupt packet that a retry does not cure, a hardware error such
  as an overload) never escapes into the motion thread; it is latched with its message, the arm is
  stopped safely at once (``on_fault="hold"``: goals = present positions; ``"torque-off"``: limp)
  and every later command is ignored until ``recover``;
* :class:`DynamixelServerArm` shows a latched fault as the arm's ``error`` (``/state``, ``/status``;
  moves are refused with 409) and makes ``/recover`` reboot the faulted servo first; it starts by
  holding the arm where it is (never a jump to a home pose) after checking that pose is inside the
  calibrated limits;
* :class:`ClientWatchdog`: when no request from the control lease's holder arrived for ``timeout_s``
  while the arm had been commanded, it stops the arm (``hold``) or switches torque off
  (``torque-off``), once per silence; other clients' reads (a dashboard polling ``/state``) do not
  keep it quiet;
* :func:`real_arm_app` refuses ``/admin/faults`` (fault injection is for the fake) and feeds the watchdog.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from typing import Any

import numpy as np

from teachbot.robots.arm.dynamixel.calibration import Calibration
from teachbot.robots.arm.dynamixel.driver import DynamixelArm
from teachbot.robots.arm.limits import ARM_TABLE
from teachbot.robots.arm.server.state import LEASE_HEADER, ArmServer
from teachbot.robots.base import RobotDriver, RobotError, RobotState

log = logging.getLogger(__name__)
ON_FAULT = ("hold", "torque-off")


class GuardedArm(RobotDriver):
    """A DynamixelArm whose faults are latched (``fault``) and end in a safe stop, never an exception."""

    def __init__(self, arm: DynamixelArm, on_fault: str = "hold"):
        if on_fault not in ON_FAULT:
            raise ValueError(f"on_fault={on_fault!r}: one of {ON_FAULT}")
        self.arm, self.on_fault, self.n_joints = arm, on_fault, arm.n_joints
        self.fault: str | None = None
        self.faults_seen = 0
        self._last: RobotState | None = None

    def _latch(self, e: RobotError) -> None:
        if self.fault is None:
            self.fault = str(e)
            self.faults_seen += 1
            log.error("%s -> safe stop (%s)", e, self.on_fault)
        self.safe_stop()

    def safe_stop(self) -> None:
        """Hold (or torque off); best effort on a bus that may be dead. Never raises."""
        try:
            if self.on_fault == "torque-off":
                self.arm.torque(False)
            else:
                self.arm.stop()
        except Exception as e:  # noqa: BLE001
            log.warning("dynamixel: safe stop not confirmed: %s", e)

    def connect(self) -> None:
        self.arm.connect()

    def read(self) -> RobotState:
        if self.fault is None:
            try:
                self._last = self.arm.read()
            except RobotError as e:
                self._latch(e)
        if self._last is None:
            raise RobotError(self.fault or "dynamixel: no reading yet")
        return self._last

    def command(self, target: np.ndarray, **kwargs: Any) -> None:
        if self.fault is not None:
            return  # latched: nothing moves until recover()
        try:
            self.arm.command(target, **kwargs)
        except RobotError as e:
            self._latch(e)

    def stop(self) -> None:
        self.arm.stop()

    def close(self) -> None:
        self.arm.close()

    def reset(
        self, positions: np.ndarray | None = None, rng: np.random.Generator | None = None
    ) -> RobotState:
        if self.fault is not None:
            raise RobotError(f"cannot reset: {self.fault}; POST /recover first")
        try:
            self._last = self.arm.reset(positions)
        except RobotError as e:
            self._latch(e)
            raise
        return self._last

    def recover(self) -> None:
        """Reboot servos with hardware errors, configure again, clear the latch (RobotError if not)."""
        self._last = self.arm.recover()
        self.fault = None


class DynamixelServerArm(ArmServer):
    """The arm server's state machine over a :class:`GuardedArm` (see the module docstring)."""

    backend: GuardedArm

    def __init__(
        self,
        guarded: GuardedArm,
        cal: Calibration,
        dt: float = 0.05,
        realtime: bool = True,
        poll_s: float = 0.1,
        **kw: Any,
    ):
        guarded.connect()  # refuses a start-up pose outside the calibrated limits (torque stays off)
        q = guarded.arm.read().positions
        low, high = cal.low_array, cal.high_array
        kw.setdefault("trip_current", cal.trip_current_a)
        kw.setdefault("workspace", ARM_TABLE)  # the arm stands on its table: never command into it
        super().__init__(guarded, low, high, dt=dt, realtime=realtime, home=np.clip(q, low, high), **kw)
        self.poll_s = float(poll_s)
        self._poller = threading.Thread(target=self._poll, name="dxl-idle-poll", daemon=True)
        self._poller.start()

    def _poll(self) -> None:
        """While idle, read the bus every ``poll_s``: /state stays fresh (a hand may push the arm)
        and a fault while holding (an overload, a servo gone) is latched at once, not at the next move."""
        while self._alive:
            time.sleep(self.poll_s)
            with self.lock:
                if not self._alive or self.moving:
                    continue
                self.state = self.backend.read()
                cur = np.abs(np.asarray(self.state.efforts if self.state.efforts is not None else 0.0))
                if self.error is None and (not np.isfinite(cur).all() or np.max(cur) > self.trip_current):
                    self.error = f"overload: |current| {np.max(cur):.2f} A > {self.trip_current} A"
                    self.backend.safe_stop()
            self._surface_fault()

    def _surface_fault(self) -> None:
        f = self.backend.fault
        if f is not None and self.error is None:
            with self.lock:
                self.error = f
                self.moving = False

    def read(self) -> dict[str, Any]:
        self._surface_fault()
        return super().read()

    def move(self, *args: Any, **kw: Any) -> tuple[int, dict[str, Any]]:
        self._surface_fault()
        return super().move(*args, **kw)

    def reset(self, positions: list[float] | None = None, seed: int | None = None) -> dict[str, Any]:
        """``/admin/reset`` on a real arm: *drive* to ``positions`` (default zeros) at the driver's
        reset speed as ordinary validated moves -- never a jump, and never holding the lock, so
        ``/stop`` interrupts it (a stop or an error ends the reset). ``seed`` has no meaning here."""
        goal = np.zeros(self.n) if positions is None else np.asarray(positions, float)
        speed = self.backend.arm.reset_speed
        stops = self.stats["stops"]
        for k in range(1000):
            code, body = self.move(f"reset-{time.monotonic_ns()}-{k}", goal.tolist(), "absolute", speed)
            if code != 200:
                raise ValueError(f"bad reset: {body.get('detail')}")
            while self.moving:
                time.sleep(0.005)
            done = np.max(np.abs(self.state.positions - goal)) < 5e-3 or np.allclose(self._cmd, goal)
            if done or self.error is not None or self.stats["stops"] != stops:
                break
        return self.read()

    def recover(self) -> tuple[int, dict[str, Any]]:
        with self.lock:
            if self.backend.fault is not None or self.error is not None:
                try:
                    self.backend.recover()
                except RobotError as e:
                    return 409, {"detail": f"cannot recover: {e}"}
                self.state = self.backend.read()
            return super().recover()


class ClientWatchdog:
    """Stops the arm once when no authorised request came for ``timeout_s`` (see the module docstring)."""

    def __init__(self, arm: DynamixelServerArm, timeout_s: float = 1.0, action: str = "hold"):
        if action not in ON_FAULT:
            raise ValueError(f"watchdog action {action!r}: one of {ON_FAULT}")
        if not timeout_s > 0:
            raise ValueError(f"watchdog timeout {timeout_s}: must be > 0")
        self.arm, self.timeout_s, self.action = arm, float(timeout_s), action
        self.last_request = time.monotonic()
        self.in_flight = 0  # a request being served (e.g. a slow /recover) is not silence
        self.trips = 0
        self._armed = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="dxl-client-watchdog", daemon=True)
        self._thread.start()

    def seen(self, path: str) -> None:
        self.last_request = time.monotonic()
        if path in ("/move", "/admin/reset"):
            self._armed = True  # a client is driving the arm: its silence now matters

    def _run(self) -> None:
        period = min(0.05, self.timeout_s / 4)
        while not self._stop.wait(period):
            silent = self.in_flight == 0 and time.monotonic() - self.last_request > self.timeout_s
            if self._armed and silent:
                self._armed = False  # once per silence: re-armed by the next move
                self.trips += 1
                log.warning("dynamixel: no request for %.2f s: %s", self.timeout_s, self.action)
                with self.arm.lock:  # the bus is shared with the motion thread and the idle poll
                    self.arm.stop()
                    if self.action == "torque-off":
                        try:
                            self.arm.backend.arm.torque(False)
                        except Exception as e:  # noqa: BLE001
                            log.warning("dynamixel: watchdog torque-off not confirmed: %s", e)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(1.0)


class RealArmGuard:
    """ASGI wrapper: refuses fault injection, tells the watchdog about every authorised request."""

    REFUSED = ("/admin/faults",)

    def __init__(self, app: Any, watchdog: ClientWatchdog | None):
        self.app, self.watchdog = app, watchdog

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope.get("type") != "http":
            return await self.app(scope, receive, send)
        path = scope.get("path", "")
        if path in self.REFUSED:
            body = json.dumps({"detail": f"{path} is not available on a real arm"}).encode()
            await send(
                {
                    "type": "http.response.start",
                    "status": 403,
                    "headers": [
                        (b"content-type", b"application/json"),
                        (b"content-length", b"%d" % len(body)),
                    ],
                }
            )
            await send({"type": "http.response.body", "body": body})
            return None

        wd = self.watchdog
        lease = dict(scope.get("headers") or []).get(LEASE_HEADER.encode(), b"").decode("latin-1")
        # only the commander's requests count as "alive" (a dashboard polling /state must not
        # keep the watchdog quiet while the commander is gone)
        holder = wd is not None and wd.arm.lease.holds(lease)

        async def noting(msg: Any) -> None:
            if holder and msg.get("type") == "http.response.start" and msg.get("status") != 401:
                assert wd is not None
                wd.seen(path)
            await send(msg)

        if holder:
            assert wd is not None
            wd.in_flight += 1
        try:
            return await self.app(scope, receive, noting)
        finally:
            if holder:
                assert wd is not None
                wd.in_flight -= 1


def real_arm_app(arm: DynamixelServerArm, token: str | None, watchdog: ClientWatchdog | None) -> Any:
    from teachbot.robots.arm.server.app import create_app

    return RealArmGuard(create_app(arm, token), watchdog)


def build(
    port: str,
    baud: int,
    cal: Calibration,
    on_fault: str = "hold",
    realtime: bool = True,
    retries: int = 1,
    latency_timer_ms: float = 16.0,
    **kw: Any,
) -> DynamixelServerArm:
    """Open the bus, configure the servos and wrap them in the server's state machine."""
    dxl = DynamixelArm(port, baud, cal, retries=retries, pace=realtime, latency_timer_ms=latency_timer_ms)
    try:
        return DynamixelServerArm(GuardedArm(dxl, on_fault), cal, dt=dxl.control_dt, realtime=realtime, **kw)
    except BaseException:
        dxl.close()
        raise
