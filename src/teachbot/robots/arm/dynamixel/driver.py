"""``dynamixel-arm``: the real OpenMANIPULATOR-X's four XM430 servos over ``dynamixel-sdk`` (Protocol 2.0).

The Deep RL for Robotic Manipulation paper trains on this arm; the Teaching Real Robots paper (§2.3) drives its arm over REST -- ``teachbot robot
serve-dynamixel`` puts this driver behind the same REST API as the fake server.

``connect()`` opens the port (a U2D2 on /dev/ttyUSB0, or the fake bus's pty), pings every ID and
checks the model, refuses a servo that reports a hardware error, then -- torque off -- writes the
operating mode (5, current-based position: the servo itself caps its current at
``current_limit_a``), Current Limit, Velocity Limit and Profile Velocity, and the Min/Max Position
Limit registers from the calibration (clipped to 0..4095; mode 5 ignores them -- they guard a servo
switched back to mode 3 -- so the joint limits are enforced here: ``command`` refuses any goal
outside the calibrated limits, and the server's path check before it); sets Goal Position =
Present Position and switches torque on (the arm holds where it is).

Each ``read()`` is one SYNC_READ of present current, velocity and position (10 contiguous bytes
per servo); each ``command()`` one SYNC_WRITE of the goal positions. Every status packet's alert
bit is checked: a servo with a hardware error (overload, overheating, ...) raises
:class:`DynamixelFault` naming the servo and the error bits. A read that gets no answer or a
corrupt one (bad CRC) is retried ``retries`` times; then the servos are pinged one by one so the
message names the one that stopped answering. ``stop()`` holds the present positions (torque on,
as the sim's stop); ``torque(False)`` lets the arm go limp. ``recover()`` reboots servos with a
hardware error (clearing it) and configures them again.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from teachbot.registry import register
from teachbot.robots.arm.dynamixel import protocol as P
from teachbot.robots.arm.dynamixel.calibration import Calibration, load_calibration
from teachbot.robots.base import RobotDriver, RobotError, RobotState


class DynamixelFault(RobotError):
    """A servo stopped answering, answered garbage, refused, or reports a hardware error."""

    def __init__(self, message: str, kind: str, ids: tuple[int, ...] = ()):
        super().__init__(message)
        self.kind, self.ids = kind, ids


def _sdk() -> Any:
    try:
        import dynamixel_sdk
    except ImportError:
        raise RobotError(
            "dynamixel-arm needs the ROBOTIS SDK: pip install 'teachbot[dynamixel]' (or pip install dynamixel-sdk)"
        ) from None
    return dynamixel_sdk


@register("robot", "dynamixel-arm", description="OpenMANIPULATOR-X: 4 XM430 servos over dynamixel-sdk")
class DynamixelArm(RobotDriver):
    n_joints = 4

    def __init__(
        self,
        port: str = "/dev/ttyUSB0",
        baudrate: int = 1_000_000,
        calibration: Calibration | str | None = None,
        retries: int = 1,
        reset_speed: float = 0.5,
        control_dt: float = 0.05,
        pace: bool = True,
        latency_timer_ms: float = 16.0,
    ):
        if int(baudrate) not in P.BAUD_CODES:
            raise ValueError(f"baud rate {baudrate}: the XM430 supports {sorted(P.BAUD_CODES)}")
        cal = calibration if isinstance(calibration, Calibration) else load_calibration(calibration)
        self.port_name, self.baudrate, self.cal = port, int(baudrate), cal
        self.ids = tuple(cal.ids)
        self.retries, self.reset_speed, self.control_dt, self.pace = (
            int(retries),
            reset_speed,
            control_dt,
            pace,
        )
        # The SDK waits 2 x LATENCY_TIMER + 2 ms for a reply (16 ms: the FTDI default of a U2D2).
        self.latency_timer_ms = float(latency_timer_ms)
        self.tick_low, self.tick_high = cal.tick_limits()
        self.port: Any = None
        self.ph: Any = None
        self.stats = {"reads": 0, "writes": 0, "retries": 0, "faults": 0}
        self._last = RobotState(np.zeros(4), np.zeros(4), np.zeros(4))
        self._last_ticks: np.ndarray | None = None

    # -- transport -------------------------------------------------------------------------------
    def _where(self) -> str:
        return f"{self.port_name} at {self.baudrate} baud"

    def connect(self) -> None:
        if self.port is not None:
            return
        sdk = _sdk()
        import dynamixel_sdk.port_handler as sdk_port

        sdk_port.LATENCY_TIMER = self.latency_timer_ms  # module-wide in the SDK (one bus per process)
        self.port, self.ph = sdk.PortHandler(self.port_name), sdk.PacketHandler(2.0)
        try:
            ok = self.port.openPort() and self.port.setBaudRate(self.baudrate)
        except Exception as e:  # pyserial raises SerialException / OSError for a missing port
            self.port = None
            raise RobotError(f"dynamixel-arm: cannot open {self.port_name}: {e}") from None
        if not ok:
            self.port = None
            raise RobotError(f"dynamixel-arm: cannot open {self.port_name} at {self.baudrate} baud")
        # The SDK polls a non-blocking port in a busy loop while it waits for a status packet; a
        # 1 ms blocking read instead frees the CPU (and the GIL) without adding latency.
        self.port.ser.timeout = 0.001
        try:
            self.configure()
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        if self.port is not None:
            try:
                self.port.closePort()
            finally:
                self.port = None

    def _comm(self, what: str, result: int, dxl_id: int | None = None) -> DynamixelFault:
        sdk = _sdk()
        kind = "crc" if result == sdk.COMM_RX_CORRUPT else "no-answer"
        who = f"servo ID {dxl_id}" if dxl_id is not None else "the bus"
        why = "answered with a corrupt packet (CRC error)" if kind == "crc" else "did not answer"
        return DynamixelFault(
            f"dynamixel-arm: {who} {why} to {what} on {self._where()} "
            f"({self.ph.getTxRxResult(result)}); check its cable, ID and baud rate",
            kind,
            () if dxl_id is None else (dxl_id,),
        )

    def _check_status(self, what: str, dxl_id: int, err: int) -> None:
        if err & P.ALERT:
            self.stats["faults"] += 1
            bits = self._hw_error(dxl_id)
            raise DynamixelFault(
                f"dynamixel-arm: servo ID {dxl_id} reports a hardware error: {P.hw_error_text(bits)} "
                f"(Hardware Error Status 0x{bits:02X}); it has switched its torque off. Remove the cause "
                "(load, heat, supply), then recover (POST /recover reboots the servo)",
                "hardware",
                (dxl_id,),
            )
        if err & 0x7F:
            raise DynamixelFault(
                f"dynamixel-arm: servo ID {dxl_id} refused {what}: {P.status_error_text(err)}",
                "refused",
                (dxl_id,),
            )

    def _hw_error(self, dxl_id: int) -> int:
        val, res, _ = self.ph.read1ByteTxRx(self.port, dxl_id, P.HARDWARE_ERROR_STATUS.addr)
        return int(val) if res == _sdk().COMM_SUCCESS else 0

    def _write(self, dxl_id: int, reg: P.Reg, value: int) -> None:
        fn = {1: self.ph.write1ByteTxRx, 2: self.ph.write2ByteTxRx, 4: self.ph.write4ByteTxRx}[reg.size]
        what = f"a write of {value} to address {reg.addr}"
        for attempt in range(self.retries + 1):
            res, err = fn(self.port, dxl_id, reg.addr, int(value) & ((1 << (8 * reg.size)) - 1))
            if res == _sdk().COMM_SUCCESS and not (err & 0x7F == P.ERR_CRC and attempt < self.retries):
                self._check_status(what, dxl_id, err)
                return
            if attempt < self.retries:
                self.stats["retries"] += 1
        if res == _sdk().COMM_SUCCESS:  # the servo kept seeing a corrupt request
            self._check_status(what, dxl_id, err)
        raise self._comm(what, res, dxl_id)

    def _read(self, dxl_id: int, reg: P.Reg) -> int:
        fn = {1: self.ph.read1ByteTxRx, 2: self.ph.read2ByteTxRx, 4: self.ph.read4ByteTxRx}[reg.size]
        for attempt in range(self.retries + 1):
            val, res, err = fn(self.port, dxl_id, reg.addr)
            if res == _sdk().COMM_SUCCESS and not (err & 0x7F == P.ERR_CRC and attempt < self.retries):
                self._check_status(f"a read of address {reg.addr}", dxl_id, err)
                return int(val)
            if attempt < self.retries:
                self.stats["retries"] += 1
        if res == _sdk().COMM_SUCCESS:
            self._check_status(f"a read of address {reg.addr}", dxl_id, err)
        raise self._comm(f"a read of address {reg.addr}", res, dxl_id)

    def _who_is_silent(self) -> tuple[int, ...]:
        sdk = _sdk()
        silent = []
        for i in self.ids:
            _, res, _ = self.ph.ping(self.port, i)
            if res != sdk.COMM_SUCCESS:
                silent.append(i)
        return tuple(silent)

    # -- set-up ----------------------------------------------------------------------------------
    def configure(self) -> None:
        """Ping, check models and errors, write modes and limits (torque off), hold, torque on.

        A servo whose torque is already on with the right EEPROM settings keeps its torque (so a
        ``recover`` after one servo's fault never lets the healthy joints go limp)."""
        sdk, cal = _sdk(), self.cal
        for i in self.ids:
            for attempt in range(self.retries + 1):
                model, res, err = self.ph.ping(self.port, i)
                if res == sdk.COMM_SUCCESS:
                    break
                self.stats["retries"] += attempt < self.retries
            if res != sdk.COMM_SUCCESS:
                raise self._comm("a ping (is it powered, with this ID and baud rate?)", res, i)
            if model not in P.KNOWN_MODELS:
                raise DynamixelFault(
                    f"dynamixel-arm: servo ID {i} is model {model}, not an XM430 ({sorted(P.KNOWN_MODELS)})",
                    "refused",
                    (i,),
                )
            self._check_status("a ping", i, err)
        vel = max(1, int(round(cal.velocity_limit_rad_s * 60 / (2 * np.pi) / P.RPM_PER_UNIT)))
        cur = max(1, cal.amps_to_cur(cal.current_limit_a))
        enable = []
        for k, i in enumerate(self.ids):
            eeprom = (
                (P.OPERATING_MODE, P.MODE_CURRENT_POSITION),
                (P.CURRENT_LIMIT, cur),
                (P.VELOCITY_LIMIT, vel),
                (P.MAX_POSITION_LIMIT, int(np.clip(self.tick_high[k], 0, P.POSITION_MAX))),
                (P.MIN_POSITION_LIMIT, int(np.clip(self.tick_low[k], 0, P.POSITION_MAX))),
            )
            stale = [(reg, v) for reg, v in eeprom if self._read(i, reg) != v]
            if stale or not self._read(i, P.TORQUE_ENABLE):
                self._write(i, P.TORQUE_ENABLE, 0)
                for reg, v in stale:  # EEPROM: write only what differs (it wears)
                    self._write(i, reg, v)
                enable.append(k)
            self._write(i, P.GOAL_CURRENT, cur)
            self._write(i, P.PROFILE_VELOCITY, vel)
        ticks = self._present_ticks()
        q, low, high = cal.to_rad(ticks), cal.low_array, cal.high_array
        for k in range(len(q)):  # torque on here would pull the joint into its limits at full speed
            if not low[k] - 1e-3 <= q[k] <= high[k] + 1e-3:
                raise DynamixelFault(
                    f"dynamixel-arm: joint {k + 1} (servo ID {self.ids[k]}) is at {q[k]:.3f} rad, outside "
                    f"the calibrated limits [{low[k]:.3f}, {high[k]:.3f}] ({cal.source}); torque left off: "
                    "move it inside by hand, or fix the calibration's zero_ticks/direction",
                    "refused",
                    (self.ids[k],),
                )
        for k in enable:  # goal = where it is, then torque: the joint holds, it does not jump
            i = self.ids[k]
            self._write(i, P.GOAL_POSITION, int(np.clip(ticks[k], self.tick_low[k], self.tick_high[k])))
            self._write(i, P.TORQUE_ENABLE, 1)
        self._last_ticks = ticks

    def _present_ticks(self) -> np.ndarray:
        return np.array([self._read(i, P.PRESENT_POSITION) for i in self.ids], np.int64).astype(np.int32)

    # -- RobotDriver -----------------------------------------------------------------------------
    def _need_port(self, what: str) -> None:
        if self.port is None:
            raise RobotError(f"dynamixel-arm: {what} before connect()")

    def read(self) -> RobotState:
        self._need_port("read()")
        sdk = _sdk()
        addr, n = P.PRESENT_BLOCK
        param = list(self.ids)
        self.stats["reads"] += 1
        for attempt in range(self.retries + 1):
            res = self.ph.syncReadTx(self.port, addr, n, param, len(param), False)
            rows, bad = [], None
            if res == sdk.COMM_SUCCESS:
                wait = max((11 + n) * len(param), 2 * self.latency_timer_ms + 2)
                self.port.setPacketTimeoutMillis(wait)  # the SDK's own wait ignores the latency timer
                for i in self.ids:
                    data, res, err = self.ph.readRx(self.port, i, n)
                    if res != sdk.COMM_SUCCESS:
                        bad = i
                        break
                    rows.append((i, bytes(data), err))
            if bad is None and res == sdk.COMM_SUCCESS:
                break
            if attempt < self.retries:
                self.stats["retries"] += 1
                time.sleep(0.002)
        else:
            self.stats["faults"] += 1
            silent = self._who_is_silent() if res != sdk.COMM_RX_CORRUPT else ()
            raise self._comm("a sync read of the present state", res, silent[0] if silent else bad)
        for i, _, err in rows:
            self._check_status("a sync read", i, err)
        cur = np.array([P.from_le(d[0:2], True) for _, d, _ in rows])
        vel = np.array([P.from_le(d[2:6], True) for _, d, _ in rows])
        pos = np.array([P.from_le(d[6:10], True) for _, d, _ in rows])
        self._last_ticks = pos
        cal = self.cal
        self._last = RobotState(cal.to_rad(pos), cal.vel_to_rad_s(vel), cal.cur_to_amps(cur))
        return self._last

    def command(self, target: np.ndarray, **kwargs: Any) -> None:
        self._need_port("command()")
        t = np.asarray(target, dtype=np.float64)
        if t.shape != (4,) or not np.isfinite(t).all():
            raise RobotError(f"dynamixel-arm: refusing target {t} (need 4 finite angles)")
        ticks = self.cal.to_ticks(t)
        if np.any(ticks < self.tick_low) or np.any(ticks > self.tick_high):
            raise RobotError(
                f"dynamixel-arm: refusing target {np.round(t, 4).tolist()} rad: outside the calibrated "
                f"limits {list(self.cal.low)} .. {list(self.cal.high)}"
            )
        self._goal(ticks)

    def _goal(self, ticks: np.ndarray) -> None:
        sdk = _sdk()
        param: list[int] = []
        for i, v in zip(self.ids, ticks):
            param += [i, *P.le(int(v), 4)]
        self.stats["writes"] += 1
        res = self.ph.syncWriteTxOnly(self.port, P.GOAL_POSITION.addr, 4, param, len(param))
        if res != sdk.COMM_SUCCESS:
            raise self._comm("a sync write of goal positions", res)

    def stop(self) -> None:
        """Hold: goal = the last present positions read (torque stays on). Never raises."""
        if self.port is None or self._last_ticks is None:
            return
        try:
            self._goal(np.clip(self._last_ticks, self.tick_low, self.tick_high))
        except Exception:  # noqa: BLE001 - a dead bus must not mask the first error
            pass

    def torque(self, on: bool) -> None:
        """Switch every servo's torque (SYNC_WRITE, no reply; off = the arm goes limp)."""
        self._need_port("torque()")
        param: list[int] = []
        for i in self.ids:
            param += [i, int(bool(on))]
        self.ph.syncWriteTxOnly(self.port, P.TORQUE_ENABLE.addr, 1, param, len(param))

    def recover(self) -> RobotState:
        """Reboot the servos that report a hardware error (this clears it) and configure them again;
        healthy servos keep their torque (and their hold)."""
        self._need_port("recover()")
        sdk = _sdk()
        for i in self.ids:
            if self._hw_error(i):
                res, _ = self.ph.reboot(self.port, i)
                if res != sdk.COMM_SUCCESS:
                    raise self._comm("a reboot", res, i)
                time.sleep(0.5 if self.pace else 0.0)  # an XM430 takes a moment to boot
        self.configure()
        return self.read()

    def reset(
        self, positions: np.ndarray | None = None, rng: np.random.Generator | None = None
    ) -> RobotState:
        """Drive (never jump) to ``positions`` at ``reset_speed`` rad/s; None: hold where it is."""
        self.connect()
        st = self.read()
        if positions is None:
            self.stop()
            return st
        goal = np.asarray(positions, float)
        if goal.shape != (4,) or not np.isfinite(goal).all():
            raise RobotError(f"dynamixel-arm: bad reset angles {goal}")
        start = st.positions
        n = max(1, int(np.ceil(np.max(np.abs(goal - start)) / (self.reset_speed * self.control_dt))))
        for k in range(1, n + 1):
            self.command(start + (goal - start) * k / n)
            if self.pace:
                time.sleep(self.control_dt)
        return self.read()
