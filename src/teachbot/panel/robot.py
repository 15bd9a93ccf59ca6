"""The panel's side of the robot: watch it, jog it within the safety layer, stop it.

:class:`ArmLink` talks to a REST arm (``teachbot robot serve-fake``, a Dynamixel arm server, any
arm speaking the API of :mod:`teachbot.robots.arm.rest`) through three driver objects, each with
its own HTTP connection:

* a *watcher* reads the state and status at ``watch_hz`` on its own thread (what the page shows
  and what a recording stores);
* a *commander* sends jog and move targets from the control thread (only while a person holds a
  jog control or asked for a move);
* a *stopper* only ever sends ``POST /stop``, from whichever thread asks (the page's Stop button
  runs on a thread pool of its own), so a stop never queues behind a move, a read or a busy
  training process.

:class:`RoverLink` does the same for the serial rover (one serial line, so one lock; a stop waits
at most for the request in flight, and the rover ends every drive by itself after ``step_ms``).

Jogging is **hold-to-move**: the page sends a jog start, then a heartbeat every 100 ms while the
control is held; the control thread sends a target a short way ahead of the measured position.
Releasing the control, a heartbeat missing for ``deadman_s`` (a lost connection, a closed tab,
a frozen page) or a target the safety layer clips at a joint limit ends the jog with a stop.
Every jog target passes :class:`teachbot.safety.SafetyLayer` (joint limits, a step limit) and the
arm's table check before it is sent; the arm server checks it once more.

The stop is a **software stop**: it asks the robot's controller to halt. It is not a hardware
emergency stop and does not replace one.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from teachbot.robots.base import RobotError, RobotState

log = logging.getLogger(__name__)

#: what the page's joint sliders and messages call the arm's joints
ARM_JOINTS = ("base", "shoulder", "elbow", "wrist")
CART_AXES = ("x", "y", "z")


@dataclass
class Jog:
    """One held jog control: ``axis`` (a joint index, or ``x``/``y``/``z``; for the rover a
    direction) and ``sign`` (+1 / -1)."""

    axis: str
    sign: float
    owner: str
    beat: float


class Messages:
    """A small queue of messages for the page (level, text), read by every tab."""

    def __init__(self) -> None:
        self.items: list[dict[str, Any]] = []
        self.n = 0
        self.lock = threading.Lock()

    def add(self, level: str, text: str) -> None:
        with self.lock:
            self.n += 1
            self.items.append({"id": self.n, "level": level, "text": text, "t": time.time()})
            del self.items[:-50]

    def since(self, n: int) -> list[dict[str, Any]]:
        with self.lock:
            return [m for m in self.items if m["id"] > n]


class Link:
    """The common part of the arm and rover links (watch thread, jog state, stop accounting)."""

    kind = "robot"
    watch_hz = 10.0
    deadman_s = 0.5

    def __init__(self, messages: Messages | None = None):
        self.messages = messages or Messages()
        self.state: RobotState | None = None
        self.status: dict[str, Any] = {}
        self.error = ""  # the last read failure ("" when the robot answers)
        self.jog: Jog | None = None
        self.jog_lock = threading.Lock()
        self.busy = ""  # "move to home", "policy" ... while a commanded motion runs
        self.record_hz = 0.0  # set while a recording runs
        self.stops = 0
        self.last_stop: dict[str, Any] = {}
        self._alive = True
        self._threads: list[threading.Thread] = []
        self.on_stop: list[Callable[[str], None]] = []  # e.g. end a policy run
        self.cmd_lock = threading.Lock()  # held while a jog or move target is on its way
        self._stop_lock = threading.Lock()
        self.last_cmd_t = 0.0

    # -- threads -------------------------------------------------------------------------------
    def start(self) -> None:
        for name, fn in (("panel-watch", self._watch_loop), ("panel-control", self._control_loop)):
            t = threading.Thread(target=fn, name=name, daemon=True)
            t.start()
            self._threads.append(t)

    def close(self) -> None:
        self._alive = False
        for t in self._threads:
            t.join(2.0)

    def _watch_loop(self) -> None:
        next_t = time.monotonic()
        while self._alive:
            period = 1.0 / max(self.watch_hz, self.record_hz)  # a recording gets a reading per step
            try:
                self.poll()
                if self.error:
                    self.messages.add("info", "the robot answers again")
                self.error = ""
            except Exception as e:  # noqa: BLE001 - the watcher reports and keeps going
                if not self.error:
                    self.messages.add("error", f"cannot read the robot: {e}")
                self.error = str(e)[:300]
            next_t += period
            time.sleep(max(0.0, next_t - time.monotonic()))
            if time.monotonic() - next_t > 1.0:
                next_t = time.monotonic()

    def _control_loop(self) -> None:
        while self._alive:
            t0 = time.monotonic()
            with self.jog_lock:
                jog = self.jog
            if jog is not None:
                if t0 - jog.beat > self.deadman_s:
                    self.end_jog(f"jog ended: no signal from the page for {self.deadman_s:.2f} s")
                else:
                    try:
                        why = self.jog_step(jog)
                    except Exception as e:  # noqa: BLE001 - a refused target ends the jog, clearly
                        why = f"jog refused: {e}"
                    if why:
                        self.end_jog(why, level="warn")
            time.sleep(max(0.0, 0.1 - (time.monotonic() - t0)))

    # -- jog -------------------------------------------------------------------------------------
    def start_jog(self, axis: str, sign: float, owner: str) -> None:
        self.check_axis(axis)
        if self.busy:
            raise RobotError(f"the robot is busy ({self.busy}); press Stop first")
        with self.jog_lock:
            self.jog = Jog(str(axis), 1.0 if sign >= 0 else -1.0, owner, time.monotonic())

    def beat(self, owner: str) -> None:
        with self.jog_lock:
            if self.jog is not None and self.jog.owner == owner:
                self.jog.beat = time.monotonic()

    def release(self, owner: str | None = None, why: str = "") -> bool:
        """End the jog of ``owner`` (any when None) with a stop; True if one was active."""
        with self.jog_lock:
            jog = self.jog
            if jog is None or (owner is not None and jog.owner != owner):
                return False
            self.jog = None
        self.halt_now()
        if why:
            self.messages.add("info", why)
        return True

    def end_jog(self, why: str, level: str = "info") -> None:
        with self.jog_lock:
            self.jog = None
        self.halt_now()
        self.messages.add(level, why)

    # -- stop ------------------------------------------------------------------------------------
    def stop(self, who: str = "page") -> dict[str, Any]:
        """The Stop button: end any jog, motion or policy run and halt the robot now. Stops that
        arrive while one is on its way (the page sends one over its WebSocket and one as a POST)
        wait for that one instead of queueing more requests at the robot."""
        if not self._stop_lock.acquire(blocking=False):
            with self._stop_lock:
                return dict(self.last_stop)
        try:
            return self._stop(who)
        finally:
            self._stop_lock.release()

    def _stop(self, who: str) -> dict[str, Any]:
        t0 = time.monotonic()
        with self.jog_lock:
            self.jog = None
        for fn in list(self.on_stop):
            try:
                fn(who)
            except Exception:  # noqa: BLE001 - the stop itself must still go out
                log.exception("panel: a stop hook failed")
        ok = self.halt_now()
        self.busy = ""
        self.stops += 1
        self.last_stop = {
            "ok": ok,
            "t": time.time(),
            "ms": round(1000 * (time.monotonic() - t0), 1),
            "who": who,
        }
        if ok:
            self.messages.add(
                "warn", f"stopped (software stop, acknowledged by the robot in {self.last_stop['ms']} ms)"
            )
        else:
            self.messages.add(
                "error",
                "STOP NOT ACKNOWLEDGED by the robot: use the robot's own power switch or emergency stop",
            )
        return self.last_stop

    def halt_now(self) -> bool:
        """Halt; if a target was on its way meanwhile, halt once more after it landed."""
        t0 = time.monotonic()
        ok = self.halt()
        with self.cmd_lock:
            if self.last_cmd_t >= t0:
                ok = self.halt() and ok
        return ok

    # -- for subclasses ----------------------------------------------------------------------------
    def poll(self) -> None:
        raise NotImplementedError

    def halt(self) -> bool:
        raise NotImplementedError

    def check_axis(self, axis: str) -> None:
        raise NotImplementedError

    def jog_step(self, jog: Jog) -> str:
        """Send one jog target; a non-empty return ends the jog with that message."""
        raise NotImplementedError

    def info(self) -> dict[str, Any]:
        raise NotImplementedError

    def snapshot(self) -> dict[str, Any]:
        raise NotImplementedError

    def recording_state(self, max_age: float = 0.5) -> RobotState:
        """The newest reading for a recording step; RobotError when it is older than ``max_age``."""
        s = self.state
        if s is None or time.monotonic() - s.timestamp > max_age:
            age = "none yet" if s is None else f"{time.monotonic() - s.timestamp:.2f} s old"
            raise RobotError(f"no fresh robot reading ({age}; {self.error or 'no error reported'})")
        return s


class ArmLink(Link):
    """A REST arm (see the module docstring)."""

    kind = "arm"

    def __init__(
        self,
        url: str,
        token: str | None = None,
        messages: Messages | None = None,
        jog_speed: float = 0.5,
        cart_speed: float = 0.05,
    ):
        super().__init__(messages)
        from teachbot.robots.arm.limits import ARM_TABLE
        from teachbot.robots.arm.model import HOME, JOINT_HIGH, JOINT_LOW
        from teachbot.robots.arm.rest import FKRestArm, RestArm
        from teachbot.safety import SafetyLayer, SafetyLimits

        self.url, self.token = url, token
        # reads and stops need no control lease (a stop is accepted from every client); only the
        # commander takes it, when it first sends a target, and gives it back for a policy run
        from dataclasses import fields

        from teachbot.robots.arm.rest_config import RestArmConfig

        free: dict[str, Any] = {"lease": False} if "lease" in {f.name for f in fields(RestArmConfig)} else {}
        self.watcher = FKRestArm(url, token=token, timeout=2.0, read_retries=1, **free)
        self.commander = RestArm(url, token=token, timeout=2.0)
        self.stopper = RestArm(url, token=token, stop_timeout=0.5, **free)
        self.low, self.high, self.home = JOINT_LOW.copy(), JOINT_HIGH.copy(), HOME.copy()
        self.table = ARM_TABLE  # a target whose straight path would go into the table is shortened
        self.safety = SafetyLayer(SafetyLimits(self.low, self.high, np.full(4, 0.2), np.full(4, 6.0)))
        self.jog_speed, self.cart_speed = float(jog_speed), float(cart_speed)
        self.lead_s = 0.25  # a jog target is this far ahead of the measured position
        self.limit_margin = 0.02  # rad: "at the limit" (a servo may settle a little short of it)

    def connect(self) -> None:
        for arm in (self.watcher, self.stopper):
            arm.connect()
        if self.watcher.n_joints != 4:
            raise RobotError(f"the arm at {self.url} has {self.watcher.n_joints} joints; the panel drives 4")

    def close(self) -> None:
        super().close()
        for arm in (self.commander, self.watcher, self.stopper):
            arm.close()

    def command(self, target: np.ndarray, speed: float) -> None:
        """Send one target (taking the arm's control lease first if this panel does not hold it)."""
        if not self.safety.within_limits(target):
            raise RobotError(f"target {np.round(target, 3).tolist()} outside the joint limits (not sent)")
        if self.commander.client is None:
            self.commander.connect()
        self.commander.move(target, wait=False, speed=speed)
        self.last_cmd_t = time.monotonic()

    def let_go(self) -> None:
        """Give the control lease back (another program, e.g. a policy run, commands the arm now)."""
        with self.cmd_lock:
            self.commander.close()

    def poll(self) -> None:
        from teachbot.robots.arm.kinematics import fk

        st = self.watcher.status()  # one call: the motion status carries the state too
        ep = self.watcher.ep
        try:
            q = np.asarray(st[ep.positions_key], float)
            v = np.asarray(st.get(ep.velocities_key, np.zeros_like(q)), float)
            cur = st.get(ep.currents_key)
            eff = None if cur is None else np.asarray(cur, float)
        except (KeyError, TypeError, ValueError) as e:
            raise RobotError(f"the arm's status lacks or garbles {e}") from None
        if q.shape != (4,) or v.shape != (4,) or not np.isfinite(q).all():
            raise RobotError(f"the arm's status has positions {q.tolist()[:8]}")
        s = RobotState(q, v, eff, {"tool": fk(q)})
        self.state, self.status = s, st
        if self.safety.check_effort(s.efforts) and not self.status.get("lockdown_seen"):
            self.halt()
            self.messages.add("error", f"current lockdown: {self.safety.lockdown_reason}; robot stopped")
        self.status["lockdown_seen"] = self.safety.lockdown

    def halt(self) -> bool:
        self.stopper.stop()  # its own connection: never behind a move or a read
        return bool(self.stopper.last_stop_ok)

    def check_axis(self, axis: str) -> None:
        if axis not in CART_AXES and axis not in ("0", "1", "2", "3"):
            raise RobotError(f"unknown jog axis {axis!r}: a joint 0-3 or x/y/z")
        if self.safety.lockdown:
            raise RobotError(
                f"locked down ({self.safety.lockdown_reason}); press 'Clear lockdown' after checking"
            )

    def jog_step(self, jog: Jog) -> str:
        from teachbot.robots.arm.kinematics import fk, ik

        s = self.state
        if s is None or time.monotonic() - s.timestamp > 1.0:
            return "jog ended: no fresh reading of the arm (older than 1 s)"
        q = np.asarray(s.positions, float)
        if jog.axis in CART_AXES:
            k = CART_AXES.index(jog.axis)
            p = fk(q)
            p[k] += jog.sign * self.cart_speed * self.lead_s
            q_t, ok = ik(p, q_ref=q)
            if not bool(ok):
                return f"the tool cannot go further in {'+' if jog.sign > 0 else '-'}{jog.axis} (outside the reachable space); jog stopped"
            target = self.safety.filter(q_t, q)
        else:
            j = int(jog.axis)
            lim = self.high[j] if jog.sign > 0 else self.low[j]
            if abs(q[j] - lim) < self.limit_margin:
                side = "upper" if jog.sign > 0 else "lower"
                return (
                    f"{ARM_JOINTS[j]} (joint {j}) is at its {side} limit {lim:+.2f} rad: "
                    "jogging further is refused; jog the other way"
                )
            want = q.copy()
            want[j] += jog.sign * self.jog_speed * self.lead_s
            target = self.safety.filter(want, q)
        target = self.table.limit(q, target)
        if np.max(np.abs(target - q)) < 1e-3:
            return "the table is in the way: jogging further that way is refused"
        with self.cmd_lock:
            if self.jog is not jog:  # released or stopped while this target was computed
                return ""
            self.command(target, self.jog_speed)
        return ""

    def move_to(self, name: str, speed: float = 0.4) -> None:
        """Start a move to a named pose (``home``, ``zero``) without waiting; Stop ends it."""
        poses = {"home": self.home, "zero": np.zeros(4)}
        if name not in poses:
            raise RobotError(f"unknown pose {name!r}: one of {', '.join(poses)}")
        if self.jog is not None:
            raise RobotError("a jog is active; release it first")
        if self.safety.lockdown:
            raise RobotError(f"locked down ({self.safety.lockdown_reason})")
        s = self.state
        if s is None:
            raise RobotError("no reading of the arm yet")
        q = np.asarray(s.positions, float)
        target = self.table.limit(q, poses[name])
        if np.max(np.abs(target - poses[name])) > 1e-6:
            raise RobotError(f"the straight way to {name} goes into the table: jog clear of it first")
        with self.cmd_lock:
            self.command(target, speed)
        self.messages.add("info", f"moving to {name} at {speed} rad/s")

    def clear_lockdown(self) -> None:
        self.safety.reset()
        try:
            if self.commander.client is None:
                self.commander.connect()
            self.commander.recover()
        except RobotError as e:
            self.messages.add("warn", f"the arm's own error did not clear: {e}")

    def info(self) -> dict[str, Any]:
        return {
            "kind": "arm",
            "url": self.url,
            "joints": list(ARM_JOINTS),
            "low": self.low.tolist(),
            "high": self.high.tolist(),
            "axes": list(CART_AXES),
            "poses": ["home", "zero"],
        }

    def snapshot(self) -> dict[str, Any]:
        s, st = self.state, self.status
        q = None if s is None else np.asarray(s.positions, float)
        near = (
            [] if q is None else [bool(min(q[i] - self.low[i], self.high[i] - q[i]) < 0.05) for i in range(4)]
        )
        return {
            "kind": "arm",
            "ok": not self.error,
            "error": self.error,
            "positions": None if q is None else q.round(4).tolist(),
            "velocities": None if s is None else np.asarray(s.velocities).round(4).tolist(),
            "currents": None if s is None or s.efforts is None else np.asarray(s.efforts).round(3).tolist(),
            "tool": None if s is None or "tool" not in s.sensors else s.sensors["tool"].round(4).tolist(),
            "moving": bool(st.get("moving", False)),
            "arm_error": st.get("error"),
            "near_limit": near,
            "lockdown": self.safety.lockdown_reason if self.safety.lockdown else "",
            "jog": None if self.jog is None else {"axis": self.jog.axis, "sign": self.jog.sign},
            "busy": self.busy,
            "last_stop": self.last_stop,
            "age": None if s is None else round(time.monotonic() - s.timestamp, 3),
        }


class RoverLink(Link):
    """The serial rover (any :class:`~teachbot.robots.base.RobotDriver` with two track PWMs)."""

    kind = "rover"
    watch_hz = 5.0
    DIRS = {"forward": (1, 1), "backward": (-1, -1), "left": (-1, 1), "right": (1, -1)}

    def __init__(self, driver: Any, name: str, messages: Messages | None = None, pwm: float = 200.0):
        super().__init__(messages)
        self.driver, self.name, self.pwm = driver, name, float(pwm)
        self.lock = threading.Lock()

    def connect(self) -> None:
        with self.lock:
            self.driver.connect()

    def close(self) -> None:
        super().close()
        with self.lock:
            self.driver.close()

    def poll(self) -> None:
        with self.lock:
            self.state = self.driver.read()

    def halt(self) -> bool:
        with self.lock:
            try:
                self.driver.stop()
                return True
            except Exception as e:  # noqa: BLE001
                self.messages.add("error", f"rover stop failed: {e}")
                return False

    def check_axis(self, axis: str) -> None:
        if axis not in self.DIRS:
            raise RobotError(f"unknown rover direction {axis!r}: one of {', '.join(self.DIRS)}")

    def jog_step(self, jog: Jog) -> str:
        left, right = self.DIRS[jog.axis]
        with self.lock:  # each drive lasts step_ms and ends by itself on the robot
            self.driver.command(np.array([left * self.pwm, right * self.pwm]))
        return ""

    def info(self) -> dict[str, Any]:
        return {"kind": "rover", "url": self.name, "directions": list(self.DIRS)}

    def snapshot(self) -> dict[str, Any]:
        s = self.state
        sensors = {} if s is None else {k: np.asarray(v).round(2).tolist() for k, v in s.sensors.items()}
        return {
            "kind": "rover",
            "ok": not self.error,
            "error": self.error,
            "pwm": None if s is None else np.asarray(s.positions).round(1).tolist(),
            "sensors": sensors,
            "jog": None if self.jog is None else {"axis": self.jog.axis},
            "busy": self.busy,
            "last_stop": self.last_stop,
            "age": None if s is None else round(time.monotonic() - s.timestamp, 3),
        }
