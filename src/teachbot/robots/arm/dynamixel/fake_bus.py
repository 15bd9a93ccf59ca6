"""A fake DYNAMIXEL bus on a pseudo-terminal: XM430 servos that speak Protocol 2.0 byte for byte.

``FakeDynamixelBus(...).start()`` opens a pty pair and serves, on the master side in a thread, one
:class:`FakeServo` per ID (a 147-byte XM430 control table each); the slave's path (``/dev/pts/N``)
is what ``dynamixel-sdk``'s PortHandler opens, exactly as it opens ``/dev/ttyUSB0`` of a U2D2.
Framing, byte stuffing and CRC are :mod:`~teachbot.robots.arm.dynamixel.protocol`'s (not the SDK's).

Instructions served: PING, READ, WRITE, SYNC_READ, SYNC_WRITE, REBOOT (others: "instruction error").
Servo behaviour modelled from the XM430 e-manual: EEPROM (address < 64) writes refused with an
access error while torque is on; read-only registers refused; a goal position outside the goal
range refused with a data-limit error (and ignored in a SYNC_WRITE, which has no reply) -- the
Min/Max Position Limit registers in position mode 3, +-1,048,575 in current-based position mode 5; a hardware error (``overload()``) switches the servo's torque off and sets the alert
bit in every status packet until a REBOOT clears it; a request with a bad CRC is answered with the
CRC error number; no status packet for broadcast or SYNC_WRITE.

Physics: every goal-position write is one control period. With ``sim`` (a
:class:`~teachbot.robots.arm.sim.SimArm`) the goals, converted to radians through ``mounting`` (how
the servos are physically mounted: a :class:`Calibration`), drive the MuJoCo arm one step; the
present position/velocity/current registers are then its reading (current = torque x 2.3 A / 4.1 N m,
the XM430-W350's stall ratio). In current-based position mode (5) the Goal Current caps the sim
servo's torque (``actuator_forcerange``), as the real servo caps its current. Without ``sim`` a
servo reaches its goal at once. A torque-off servo ignores goals and holds (an approximation: the
real arm would sag under gravity).

Bus-level audit: every goal-position write (WRITE or SYNC_WRITE, applied or refused) is converted to
radians and counted against ``low``/``high`` (``violations``; ``goal_writes`` counts them all).

Faults: ``mute(id)`` (the servo stops answering), ``corrupt_replies(n, id)`` (the next n status
packets get a wrong CRC), ``corrupt_requests(n)`` (one byte of the next n instruction packets is
flipped "on the wire", so the servo sees a CRC error), ``overload(id)`` (Hardware Error Status bit 5).
"""

from __future__ import annotations

import collections
import threading
from typing import Any

import numpy as np

from teachbot.robots._pty import PtyServer
from teachbot.robots.arm.dynamixel import protocol as P
from teachbot.robots.arm.dynamixel.calibration import Calibration
from teachbot.robots.arm.model import JOINT_HIGH, JOINT_LOW

AMPS_PER_NM = 2.3 / 4.1  # XM430-W350 at 12 V: stall current / stall torque
DEFAULTS = {  # factory values that matter here (XM430-W350 e-manual)
    P.FIRMWARE_VERSION: 48,
    P.BAUD_RATE: 3,
    P.RETURN_DELAY: 0,
    P.OPERATING_MODE: P.MODE_POSITION,
    P.TEMPERATURE_LIMIT: 80,
    P.PWM_LIMIT: 885,
    P.CURRENT_LIMIT: 1193,
    P.VELOCITY_LIMIT: 200,
    P.MAX_POSITION_LIMIT: P.POSITION_MAX,
    P.MIN_POSITION_LIMIT: 0,
    P.SHUTDOWN: 0x34,
    P.STATUS_RETURN_LEVEL: 2,
    P.GOAL_CURRENT: 1193,
    P.PRESENT_INPUT_VOLTAGE: 120,
    P.PRESENT_TEMPERATURE: 30,
}
REGS = {r.addr: r for r in vars(P).values() if isinstance(r, P.Reg)}


class FakeServo:
    """One XM430's control table and its answers to instructions."""

    def __init__(self, dxl_id: int, model: int = P.MODEL_XM430_W350):
        self.id, self.model = dxl_id, model
        self.mute = False
        self.table = bytearray(P.TABLE_SIZE)
        self.factory()

    def factory(self) -> None:
        """Power-on state (a REBOOT gets here too; EEPROM keeps its values on a real servo)."""
        eeprom = bytes(self.table[:64])
        a, n = P.PRESENT_BLOCK  # the shaft stays where it is
        present = bytes(self.table[a : a + n])
        self.table[:] = bytes(P.TABLE_SIZE)
        self.table[a : a + n] = present
        self.set(P.MODEL_NUMBER, self.model)
        for reg, v in DEFAULTS.items():
            self.set(reg, v)
        if any(eeprom):
            self.table[:64] = eeprom
        self.set(P.ID, self.id)
        self.set(P.GOAL_POSITION, self.get(P.PRESENT_POSITION))

    def get(self, reg: P.Reg, signed: bool = False) -> int:
        return P.from_le(self.table[reg.addr : reg.addr + reg.size], signed)

    def set(self, reg: P.Reg, value: int) -> None:
        self.table[reg.addr : reg.addr + reg.size] = P.le(int(value), reg.size)

    @property
    def torque(self) -> bool:
        return bool(self.table[P.TORQUE_ENABLE.addr])

    @property
    def alert(self) -> int:
        return P.ALERT if self.table[P.HARDWARE_ERROR_STATUS.addr] else 0

    def read(self, addr: int, length: int) -> tuple[int, bytes]:
        if length < 1 or addr + length > P.TABLE_SIZE:
            return P.ERR_DATA_RANGE, b""
        return 0, bytes(self.table[addr : addr + length])

    def write(self, addr: int, data: bytes) -> int:
        """Error number (0: written). Checks access, EEPROM lock and the goal-position limits."""
        if not data or addr + len(data) > P.TABLE_SIZE:
            return P.ERR_DATA_RANGE
        for a in range(addr, addr + len(data)):
            reg = REGS.get(a)
            if reg is not None and (reg.read_only or (reg.eeprom and self.torque)):
                return P.ERR_ACCESS
        g = P.GOAL_POSITION.addr
        if addr <= g and addr + len(data) >= g + 4:
            goal = P.from_le(data[g - addr : g - addr + 4], signed=True)
            if self.get(P.OPERATING_MODE) == P.MODE_POSITION:
                lo, hi = self.get(P.MIN_POSITION_LIMIT), self.get(P.MAX_POSITION_LIMIT)
            else:  # multi-turn modes ignore the position-limit registers
                lo, hi = -P.MULTI_TURN_MAX, P.MULTI_TURN_MAX
            if not lo <= goal <= hi:
                return P.ERR_DATA_LIMIT
        t = P.TORQUE_ENABLE.addr
        if addr <= t < addr + len(data) and data[t - addr] and self.table[P.HARDWARE_ERROR_STATUS.addr]:
            return P.ERR_RESULT_FAIL  # torque cannot come back on until a reboot clears the error
        self.table[addr : addr + len(data)] = data
        return 0


class FakeDynamixelBus(PtyServer):
    """Servos ``ids`` on one pty; see the module docstring. Use as a context manager or start()/close()."""

    def __init__(
        self,
        ids: tuple[int, ...] = (11, 12, 13, 14),
        mounting: Calibration | None = None,
        sim: Any = None,
        low: np.ndarray = JOINT_LOW,
        high: np.ndarray = JOINT_HIGH,
        home: np.ndarray | None = None,
    ):
        super().__init__()
        self.ids = tuple(ids)
        self.mounting = mounting or Calibration(ids=self.ids)
        self.servos = {i: FakeServo(i) for i in self.ids}
        self.sim = sim
        self.low, self.high = np.asarray(low, float), np.asarray(high, float)
        self.counts: collections.Counter[str] = collections.Counter()  # instruction packets by name
        self.replies = 0
        self.crc_errors = 0  # instruction packets that arrived with a bad CRC
        self.goal_writes = 0
        self.violations = 0
        self.worst_excess = 0.0  # rad beyond the limits of the worst violating goal
        self.steps = 0
        self._corrupt_out: list[int | None] = []
        self._corrupt_in = 0
        self.lock = threading.RLock()
        if sim is not None:
            sim.connect()
            sim.reset(home)
        else:  # ideal servos start at ``home`` (default: all joints at 0)
            q0 = np.zeros(len(self.ids)) if home is None else np.asarray(home, float)
            for s, t in zip(self.servos.values(), self.mounting.to_ticks(q0)):
                s.set(P.PRESENT_POSITION, int(t))
        self._sync_present()
        for s in self.servos.values():
            s.set(P.GOAL_POSITION, s.get(P.PRESENT_POSITION, signed=True))

    # -- faults ------------------------------------------------------------------------------
    def mute(self, dxl_id: int, on: bool = True) -> None:
        self.servos[dxl_id].mute = on

    def corrupt_replies(self, n: int = 1, dxl_id: int | None = None) -> None:
        with self.lock:
            self._corrupt_out += [dxl_id] * n

    def corrupt_requests(self, n: int = 1) -> None:
        with self.lock:
            self._corrupt_in += n

    def overload(self, dxl_id: int) -> None:
        """The servo detects an overload: Hardware Error Status bit 5, torque off (Shutdown 0x34)."""
        with self.lock:
            s = self.servos[dxl_id]
            s.table[P.HARDWARE_ERROR_STATUS.addr] |= 0x20
            s.table[P.TORQUE_ENABLE.addr] = 0

    # -- physics -----------------------------------------------------------------------------
    def joint_goals(self) -> np.ndarray:
        ticks = [self.servos[i].get(P.GOAL_POSITION, signed=True) for i in self.ids]
        return self.mounting.to_rad(np.array(ticks))

    def positions(self) -> np.ndarray:
        ticks = [self.servos[i].get(P.PRESENT_POSITION, signed=True) for i in self.ids]
        return self.mounting.to_rad(np.array(ticks))

    def _audit(self, dxl_id: int, goal_ticks: int) -> None:
        k = self.ids.index(dxl_id)
        q = float(self.mounting.to_rad(np.full(len(self.ids), goal_ticks))[k])
        self.goal_writes += 1
        excess = max(self.low[k] - q, q - self.high[k])
        if excess > 0.5 * 2 * np.pi / P.TICKS_PER_REV:  # beyond half a tick of rounding
            self.violations += 1
            self.worst_excess = max(self.worst_excess, excess)

    def _step(self) -> None:
        self.steps += 1
        if self.sim is None:
            for s in self.servos.values():
                if s.torque:
                    s.set(P.PRESENT_POSITION, s.get(P.GOAL_POSITION, signed=True))
            return
        q_now = self.sim.read().positions
        target = np.where(
            [self.servos[i].torque for i in self.ids], self.joint_goals(), q_now
        )  # a torque-off servo holds where it is (see the module docstring)
        fr = getattr(getattr(self.sim, "model", None), "actuator_forcerange", None)
        if fr is not None:
            for k, i in enumerate(self.ids):
                s = self.servos[i]
                if s.get(P.OPERATING_MODE) == P.MODE_CURRENT_POSITION:
                    cap = min(4.1, s.get(P.GOAL_CURRENT) * P.AMP_PER_UNIT / AMPS_PER_NM)
                    fr[k] = (-cap, cap)
        self.sim.command(np.clip(target, self.low - 0.05, self.high + 0.05))
        self._sync_present()

    def _sync_present(self) -> None:
        if self.sim is None:
            return
        st = self.sim.read()
        ticks = self.mounting.to_ticks(st.positions)
        vel = self.mounting.rad_s_to_vel(st.velocities)
        eff = np.zeros(len(self.ids)) if st.efforts is None else np.asarray(st.efforts, float)
        for k, i in enumerate(self.ids):
            s = self.servos[i]
            s.set(P.PRESENT_POSITION, int(ticks[k]))
            s.set(P.PRESENT_VELOCITY, int(vel[k]))
            s.set(P.PRESENT_CURRENT, int(round(eff[k] * AMPS_PER_NM / P.AMP_PER_UNIT)))
            s.table[P.MOVING.addr] = int(abs(st.velocities[k]) > 0.02)

    # -- the protocol ------------------------------------------------------------------------
    def handle(self, pkt: P.Packet) -> list[bytes]:
        """The status packets that answer one instruction packet (none for broadcast writes)."""
        with self.lock:
            name = P.INSTRUCTIONS.get(pkt.instruction, f"0x{pkt.instruction:02X}")
            self.counts[name] += 1
            if not pkt.crc_ok:
                self.crc_errors += 1
                s = self.servos.get(pkt.id)
                return [] if s is None or s.mute else [P.status(s.id, P.ERR_CRC | s.alert)]
            if pkt.instruction == P.SYNC_READ:
                return self._sync_read(pkt.params)
            if pkt.instruction == P.SYNC_WRITE:
                self._sync_write(pkt.params)
                return []
            s = self.servos.get(pkt.id)
            if s is None or s.mute:
                return []
            return [self._unicast(s, pkt)]

    def _unicast(self, s: FakeServo, pkt: P.Packet) -> bytes:
        inst, prm = pkt.instruction, pkt.params
        if inst == P.PING:
            return P.status(s.id, s.alert, P.le(s.model, 2) + bytes([s.get(P.FIRMWARE_VERSION)]))
        if inst == P.READ:
            if len(prm) != 4:
                return P.status(s.id, P.ERR_DATA_LENGTH | s.alert)
            err, data = s.read(P.from_le(prm[:2]), P.from_le(prm[2:4]))
            return P.status(s.id, err | s.alert, data)
        if inst == P.WRITE:
            if len(prm) < 3:
                return P.status(s.id, P.ERR_DATA_LENGTH | s.alert)
            addr, data = P.from_le(prm[:2]), prm[2:]
            err = self._write(s, addr, data)
            if err == 0 and self._touches_goal(addr, len(data)):
                self._step()
            return P.status(s.id, err | s.alert)
        if inst == P.REBOOT:
            s.factory()
            self._sync_present()
            s.set(P.GOAL_POSITION, s.get(P.PRESENT_POSITION, signed=True))
            return P.status(s.id, 0)
        return P.status(s.id, P.ERR_INSTRUCTION | s.alert)

    @staticmethod
    def _touches_goal(addr: int, n: int) -> bool:
        return addr <= P.GOAL_POSITION.addr < addr + n

    def _write(self, s: FakeServo, addr: int, data: bytes) -> int:
        g = P.GOAL_POSITION.addr
        if addr <= g and addr + len(data) >= g + 4:
            self._audit(s.id, P.from_le(data[g - addr : g - addr + 4], signed=True))
        return s.write(addr, data)

    def _sync_read(self, prm: bytes) -> list[bytes]:
        if len(prm) < 5:
            return []
        addr, length = P.from_le(prm[:2]), P.from_le(prm[2:4])
        out = []
        for i in prm[4:]:  # each servo answers in the order of the ID list
            s = self.servos.get(i)
            if s is None or s.mute:
                continue
            err, data = s.read(addr, length)
            out.append(P.status(i, err | s.alert, data))
        return out

    def _sync_write(self, prm: bytes) -> None:
        if len(prm) < 4:
            return
        addr, length = P.from_le(prm[:2]), P.from_le(prm[2:4])
        body, touched = prm[4:], False
        for k in range(0, len(body) - length, length + 1):
            s = self.servos.get(body[k])
            if s is not None and not s.mute:  # a muted servo hears nothing either
                touched |= self._write(s, addr, body[k + 1 : k + 1 + length]) == 0
        if touched and self._touches_goal(addr, length):
            self._step()

    # -- transport (the pty: teachbot.robots._pty) ----------------------------------------------
    thread_name = "fake-dxl-bus"

    def _serve(self) -> None:
        reader = P.PacketReader()
        for chunk in self._chunks():
            data = bytearray(chunk)
            with self.lock:
                if self._corrupt_in and len(data) > 8:
                    self._corrupt_in -= 1
                    data[8] ^= 0x01  # a flipped bit on the wire: the CRC no longer matches
            for pkt in reader.feed(bytes(data)):
                for reply in self.handle(pkt):
                    with self.lock:
                        if self._corrupt_out and self._corrupt_out[0] in (None, reply[4]):
                            self._corrupt_out.pop(0)
                            reply = reply[:-1] + bytes([reply[-1] ^ 0xFF])
                        self.replies += 1
                    if not self._send(reply):
                        return
