"""``serial-rover``: an Arduino tracked robot (Human-in-the-loop Transfer Learning §3) over a serial line (USB or Bluetooth SPP).

The line protocol (ASCII, one request -> one reply; full text in docs/hardware/rover.md)::

    line  = body "*" CK "\\n"      CK: two upper-case hex digits, XOR of all bytes of body
    body  = CMD " " SEQ { " " ARG }

    host -> robot                         robot -> host
    H seq                                 OK seq rover <version> <caps>     hello / capabilities
    M seq <left> <right> <ms>             OK seq                            drive tracks at PWM for ms, then stop
    Q seq                                 S seq F B R L LP RP C [X Y TH [OX OY]]
    X seq                                 OK seq                            stop now
    R seq <x> <y> <theta> <noise_seed>    S seq ... | E seq unsupported     place robot (simulators only)
    (any bad line)                        E - badline                       seq unknown
    (SEQ not an integer 1..65535)         E - badseq
    (SEQ older than the last one)         E seq stale                       not executed
    (SEQ = the last one, other line)      E seq reused                      not executed

F B R L: front/rear/right/left ranges in mm (integers); LP RP: the tracks' PWM; C: 1 if the last
motion hit something (0 on robots without bump sensing); X Y [cm], TH [rad] (and OX OY, the
obstacle [cm]) only from robots that know their pose (the fake). SEQ runs 1..65535 and wraps to 1.

Sequence numbers (protocol version 2): the robot remembers the SEQ of the last request it executed.
A request re-sent with the same SEQ and the same bytes (a retry) gets the cached reply and is not
executed again; the same SEQ with other bytes is refused (``E seq reused``); a SEQ *older* than the
last one -- (last - SEQ) mod 65535 in 1..32767, a late duplicate or a replayed line -- is refused
(``E seq stale``) and not executed. So no command acts twice. ``H`` (hello, no motion) is always
executed and restarts the window at its SEQ (a new host connection; after a reboot the robot accepts
any SEQ until a hello). Requests longer than ``MAX_LINE`` bytes are bad lines. The robot stops its
motors when a drive's time is up (at most 2 s). The firmware in ``firmware/rover/`` implements the
same rules in portable C++ (tested against this driver over a pty). Version 1 (no stale check)
robots are refused at hello.

One commander at a time: the driver opens the port exclusively (an advisory lock that every
teachbot process and pyserial program with ``exclusive=True`` honours), so a second host session
on the same rover is refused at connect, naming the port, instead of fighting over the sequence
window.

Host side (this driver): each request waits ``timeout_s`` (plus the drive time) for the reply with
its SEQ; lines with a bad checksum or that do not parse are skipped and counted, replies to other
SEQs (late answers to earlier requests) are discarded, a garbled reply or ``E - badline`` triggers
an immediate re-send. After ``retries`` re-sends the driver sends a best-effort stop ``X`` and
raises :class:`~teachbot.robots.base.RobotTimeout` (no answer) or
:class:`~teachbot.robots.base.RobotError` (only garbage / an error reply), naming the port, the
request and what came back.
"""

from __future__ import annotations

import logging
import threading
import time
import weakref
from typing import Any

import numpy as np

from teachbot.registry import register
from teachbot.robots.base import RobotDriver, RobotError, RobotState, RobotTimeout

log = logging.getLogger(__name__)
PROTOCOL_VERSION = 2
MAX_SEQ = 65535
MAX_LINE = 96  # request bytes before the newline (the firmware's buffer); longer: a bad line
SEQ_WINDOW = 32767  # SEQs up to this far behind the last one are stale
MAX_RANGE_MM = 10_000  # an ultrasonic reading beyond 10 m is not a reading
MAX_POSE_CM = 10_000.0  # a pose beyond 100 m of the origin is not in any arena


#: serial ports this process has open (so its own second driver shares the port, not a new program):
#: port -> the open pyserial objects on it. Weak and checked for ``is_open``: a driver dropped without
#: close() (its port closed by the garbage collector) no longer counts, so a port name the OS reuses
#: (a pty) is not mistaken for one this process holds.
_HELD: dict[str, weakref.WeakSet] = {}
_HELD_LOCK = threading.Lock()


def seq_newer(seq: int, last: int) -> bool:
    """Is ``seq`` after ``last`` in the 1..65535 wrap-around order (within half the range)?"""
    return 1 <= (seq - last) % MAX_SEQ <= SEQ_WINDOW


class ProtocolError(ValueError):
    """A line that is not a valid protocol line (bad framing, checksum or fields)."""


class _Stale(Exception):
    """The robot refused a request's SEQ as stale or reused: it did not execute it."""


def checksum(body: str) -> str:
    ck = 0
    for b in body.encode("ascii"):
        ck ^= b
    return f"{ck:02X}"


def encode(cmd: str, seq: int | str, *args: Any) -> bytes:
    """One protocol line: ``CMD SEQ ARGS*CK\\n``. Floats are written exactly (repr)."""
    parts = [cmd, str(seq), *[repr(a) if isinstance(a, float) else str(a) for a in args]]
    body = " ".join(parts)
    if "*" in body or "\n" in body:
        raise ProtocolError(f"field contains a reserved character: {body!r}")
    return f"{body}*{checksum(body)}\n".encode("ascii")


def decode(line: bytes | str) -> tuple[str, str, list[str]]:
    """(CMD, SEQ, ARGS) of one line; ProtocolError for bad framing or checksum."""
    try:
        text = line.decode("ascii") if isinstance(line, bytes) else line
    except UnicodeDecodeError:
        raise ProtocolError(f"non-ASCII line {line!r}") from None
    text = text.strip("\r\n")
    body, star, ck = text.rpartition("*")
    if not star or len(ck) != 2 or "*" in body:
        raise ProtocolError(f"no checksum (or more than one '*') in {text!r}")
    if checksum(body) != ck.upper():
        raise ProtocolError(f"bad checksum in {text!r} (expected {checksum(body)})")
    fields = body.split()
    if len(fields) < 2:
        raise ProtocolError(f"too few fields in {text!r}")
    return fields[0], fields[1], fields[2:]


def parse_state(args: list[str]) -> RobotState:
    """The RobotState of an ``S`` reply's fields (see the module docstring)."""
    if len(args) not in (7, 10, 12):
        raise ProtocolError(f"sensor reply has {len(args)} fields, expected 7, 10 or 12: {args}")
    try:
        mm = np.array([int(v) for v in args[:4]], float)
        pwm = np.array([float(args[4]), float(args[5])])
        coll = float(int(args[6]))
        extra = [float(v) for v in args[7:]]
    except ValueError:
        raise ProtocolError(f"non-numeric field in sensor reply {args}") from None
    if not np.isfinite(mm).all() or not np.isfinite(pwm).all() or not np.isfinite(extra).all():
        raise ProtocolError(f"non-finite value in sensor reply {args}")
    # physically possible readings only: a garbled or buggy robot must not feed a policy nonsense
    if np.any(mm < 0) or np.any(mm > MAX_RANGE_MM):
        raise ProtocolError(f"range reading outside 0..{MAX_RANGE_MM} mm in sensor reply {args[:4]}")
    if np.any(np.abs(pwm) > 400) or coll not in (0.0, 1.0):
        raise ProtocolError(f"track PWM outside +-400 or collision flag not 0/1 in sensor reply {args[4:7]}")
    if extra and (np.any(np.abs(np.asarray(extra)) > MAX_POSE_CM) or abs(extra[2]) > 8 * np.pi):
        raise ProtocolError(
            f"pose outside +-{MAX_POSE_CM:g} cm (or heading beyond 8 pi) in sensor reply {args[7:]}"
        )
    sensors = {"ultrasonic": mm / 10.0, "collision": np.array([coll])}
    if extra:
        sensors["pose"] = np.array(extra[:3])
    if len(extra) == 5:
        sensors["obstacle"] = np.array(extra[3:])
    return RobotState(pwm, np.zeros(2), None, sensors)


def format_state(
    ultrasonic_cm: np.ndarray,
    pwm: np.ndarray,
    collision: bool,
    pose: np.ndarray | None = None,
    obstacle: np.ndarray | None = None,
) -> list[Any]:
    """The fields of an ``S`` reply (robot side; the fake uses it)."""
    out: list[Any] = [int(round(float(v) * 10.0)) for v in ultrasonic_cm]
    out += [int(round(float(p))) for p in pwm] + [int(bool(collision))]
    if pose is not None:
        out += [float(v) for v in pose]
        if obstacle is not None:
            out += [float(v) for v in obstacle]
    return out


@register(
    "robot",
    "serial-rover",
    description="Arduino tracked robot over a serial line (USB/Bluetooth), line protocol with checksums",
)
class SerialRover(RobotDriver):
    """The host side of the protocol. ``port``: /dev/ttyUSB0, /dev/rfcomm0, a pty of the fake, ..."""

    n_joints = 2

    def __init__(
        self,
        port: str,
        baudrate: int = 115200,
        step_ms: int = 250,
        timeout_s: float = 0.5,
        retries: int = 2,
        exclusive: bool = True,
    ):
        if not 1 <= step_ms <= 2000:
            raise ValueError(f"step_ms={step_ms}: must be in [1, 2000]")
        if "@" in port:  # the robot spec "serial:/dev/ttyUSB0@57600" names the baud rate too
            port, _, baud = port.rpartition("@")
            try:
                baudrate = int(baud)
            except ValueError:
                raise ValueError(
                    f"serial-rover port {port}@{baud}: the baud rate after '@' is not a number"
                ) from None
        self.port, self.baudrate, self.step_ms = port, int(baudrate), int(step_ms)
        self.timeout_s, self.retries = float(timeout_s), int(retries)
        self.exclusive = bool(exclusive)  # False only to test the protocol's multi-host rules
        self.ser: Any = None
        self.seq = 0
        self.garbled = 0  # lines skipped for bad framing / checksum
        self.resyncs = 0  # requests refused as stale, re-sent after a hello
        self.caps: set[str] = set()
        self._buf = b""
        self._last = RobotState(np.zeros(2), np.zeros(2), None, {})

    # -- transport ---------------------------------------------------------------------------------
    def connect(self) -> None:
        if self.ser is not None:
            return
        import serial  # pyserial

        # exclusive: one commander at a time (an flock on the port; a second program is refused).
        # Drivers of this process (a training env and its evaluation env) share the port.
        with _HELD_LOCK:
            mine = any(getattr(s, "is_open", False) for s in _HELD.get(self.port, ()))
        excl = self.exclusive and not mine
        try:
            self.ser = serial.Serial(
                self.port, self.baudrate, timeout=0.05, write_timeout=1.0, exclusive=excl
            )
        except (serial.SerialException, OSError) as e:
            if "exclusively lock" in str(e):
                raise RobotError(
                    f"serial-rover: {self.port} is in use by another program (another host session "
                    "commands this rover); close it first: one commander at a time"
                ) from None
            raise RobotError(f"serial-rover: cannot open {self.port}: {e}") from None
        with _HELD_LOCK:
            _HELD.setdefault(self.port, weakref.WeakSet()).add(self.ser)
        self.ser.reset_input_buffer()
        self._buf = b""
        _, args = self.request("H")
        if len(args) < 2 or args[0] != "rover":
            self.close()
            raise RobotError(
                f"serial-rover: {self.port} does not speak the rover protocol (hello reply {args})"
            )
        if args[1] != str(PROTOCOL_VERSION):
            self.close()
            raise RobotError(
                f"serial-rover: {self.port} speaks protocol {args[1]}, we speak {PROTOCOL_VERSION}"
            )
        self.caps = set(args[2].split(",")) if len(args) > 2 else set()

    def close(self) -> None:
        if self.ser is not None:
            ser = self.ser
            try:
                ser.close()
            finally:
                self.ser = None
                with _HELD_LOCK:
                    _HELD.get(self.port, weakref.WeakSet()).discard(ser)

    def _readline(self, deadline: float) -> bytes | None:
        while b"\n" not in self._buf:
            if time.monotonic() >= deadline:
                return None
            try:
                chunk = self.ser.read(max(1, self.ser.in_waiting))
            except (OSError, ValueError) as e:  # serial.SerialException is an OSError
                raise RobotError(f"serial-rover: link to {self.port} lost while reading: {e}") from None
            self._buf += chunk
        line, _, self._buf = self._buf.partition(b"\n")
        return line

    def request(self, cmd: str, *args: Any, extra_s: float = 0.0) -> tuple[str, list[str]]:
        """Send one request and return (reply CMD, reply ARGS); retries, then stop + raise.

        ``E seq stale`` / ``E seq reused`` mean the robot did *not* execute this request (another
        host moved its window, or it rebooted into an old one): the host says hello again (which
        restarts the window) and sends the request once more under a new SEQ (``resyncs``)."""
        try:
            return self._request(cmd, args, extra_s)
        except _Stale:
            self.resyncs += 1
            log.warning("serial-rover: %s refused our SEQ as stale; hello and resend once", self.port)
            self._request("H", (), 0.0)
            try:
                return self._request(cmd, args, extra_s)
            except _Stale as e:
                raise RobotError(
                    f"serial-rover: {self.port} keeps refusing our SEQ ({e}); is another host talking?"
                ) from None

    def _request(self, cmd: str, args: tuple[Any, ...], extra_s: float) -> tuple[str, list[str]]:
        if self.ser is None:
            raise RobotError(f"serial-rover: {cmd} before connect()")
        self.seq = self.seq % MAX_SEQ + 1
        seq = str(self.seq)
        line = encode(cmd, seq, *args)
        seen: list[str] = []
        for _attempt in range(self.retries + 1):
            try:
                self.ser.write(line)
            except (OSError, ValueError) as e:
                raise RobotError(f"serial-rover: link to {self.port} lost while writing: {e}") from None
            deadline = time.monotonic() + self.timeout_s + extra_s
            while True:
                raw = self._readline(deadline)
                if raw is None:
                    break  # timeout: re-send
                try:
                    rcmd, rseq, rargs = decode(raw)
                except ProtocolError as e:
                    self.garbled += 1
                    seen.append(str(e))
                    break  # garbled: re-send at once (the robot replays its cached reply)
                if rcmd == "E" and rseq == "-":
                    seen.append("robot: bad line")
                    break
                if rseq != seq:
                    continue  # a late reply to an earlier request
                if rcmd == "E" and rargs[:1] in (["stale"], ["reused"]) and cmd != "H":
                    raise _Stale(f"{line.decode().strip()!r}: {rargs[0]}")
                if rcmd == "E":
                    raise RobotError(
                        f"serial-rover: {self.port} refused {line.decode().strip()!r}: {' '.join(rargs)}"
                    )
                return rcmd, rargs
        if cmd != "X":
            self._best_effort_stop()
        req = line.decode().strip()
        if seen:
            raise RobotError(
                f"serial-rover: no valid reply from {self.port} to {req!r} after "
                f"{self.retries + 1} tries; got: {'; '.join(seen[-3:])}"
            )
        raise RobotTimeout(
            f"serial-rover: {self.port} did not answer {req!r} within "
            f"{self.timeout_s + extra_s:.2f} s ({self.retries + 1} tries); robot stopped"
        )

    def _best_effort_stop(self) -> None:
        try:
            self.seq = self.seq % MAX_SEQ + 1
            self.ser.write(encode("X", self.seq))
        except Exception as e:  # the port may be gone; stopping must not mask the first error
            log.warning("serial-rover: stop after failure could not be sent: %s", e)

    # -- RobotDriver -------------------------------------------------------------------------------
    def _state(self, reply: tuple[str, list[str]]) -> RobotState:
        cmd, args = reply
        if cmd != "S":
            raise RobotError(f"serial-rover: expected a sensor reply S, got {cmd} {args}")
        try:
            self._last = parse_state(args)
        except ProtocolError as e:
            raise RobotError(f"serial-rover: {e}") from None
        return self._last

    def read(self) -> RobotState:
        return self._state(self.request("Q"))

    def command(self, target: np.ndarray, **kwargs: Any) -> None:
        t = np.asarray(target, dtype=np.float64)
        if t.shape != (2,) or not np.isfinite(t).all() or np.any(np.abs(t) > 400):
            raise RobotError(f"serial-rover: refusing track command {t} (need 2 finite PWM values in +-400)")
        ms = int(round(1000 * float(kwargs["duration_s"]))) if "duration_s" in kwargs else self.step_ms
        self.request("M", int(round(t[0])), int(round(t[1])), ms, extra_s=ms / 1000.0)

    def stop(self) -> None:
        if self.ser is None:
            return
        try:
            self.request("X")
        except RobotError as e:
            log.warning("serial-rover: stop not confirmed: %s", e)

    def reset(
        self, positions: np.ndarray | None = None, rng: np.random.Generator | None = None
    ) -> RobotState:
        """Simulators jump to ``positions`` (x, y, heading) with the noise seed
        :func:`~teachbot.robots.rover.sim.noise_seed` draws from ``rng`` (as the in-process sim does);
        a real robot cannot, so it is stopped and must be placed at the start mark by hand."""
        from teachbot.robots.rover.sim import noise_seed

        self.connect()
        if positions is not None and "reset" in self.caps:
            p = np.asarray(positions, float)
            seed = noise_seed(rng) or 0
            return self._state(self.request("R", float(p[0]), float(p[1]), float(p[2]), seed))
        self.stop()
        if positions is not None:
            log.warning("serial-rover: %s cannot place itself; put it at %s by hand", self.port, positions)
        return self.read()
