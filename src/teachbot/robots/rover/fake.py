"""A fake serial rover: the ``sim-rover`` arena behind the serial line protocol, on a pseudo-terminal.

``FakeRover(SimRover(...)).start()`` opens a pty pair, serves the protocol of
:mod:`teachbot.robots.rover.serial` on the master side in a thread and returns the slave's path
(``/dev/pts/N``), which ``SerialRover`` (pyserial) opens like any USB or Bluetooth serial port.
``teachbot rover serve-fake`` runs one in the foreground.

Fault injection for tests and for trying the host's error handling: ``garble(n)`` corrupts the
next n replies (one character flipped, so the checksum fails), ``mute = True`` swallows requests
without answering (a dead link), ``delay_s`` answers late. Every request received is kept in
``received`` (decoded ``CMD SEQ ARGS``) so a test can check that a stop was sent; every request
*executed* in ``executed`` (``(CMD, SEQ)``): the sequence-number rules of protocol version 2
(:mod:`teachbot.robots.rover.serial`) guarantee each SEQ appears there at most once per window.
"""

from __future__ import annotations

import re
import time

import numpy as np

from teachbot.robots._pty import PtyServer
from teachbot.robots.base import RobotError, RobotState
from teachbot.robots.rover.serial import (
    MAX_LINE,
    MAX_SEQ,
    PROTOCOL_VERSION,
    ProtocolError,
    decode,
    encode,
    format_state,
    seq_newer,
)
from teachbot.robots.rover.sim import SimRover


def _int(text: str) -> int:
    """A strict integer field: optional sign and 1-6 ASCII digits (Python's int() takes more)."""
    if not re.fullmatch(r"[+-]?[0-9]{1,6}", text):
        raise ValueError(f"not an integer field: {text!r}")
    return int(text)


class FakeRover(PtyServer):
    """Serves one SimRover over a pty. Use as a context manager or call start()/close()."""

    thread_name = "fake-rover"

    def __init__(self, sim: SimRover | None = None, realtime: bool = False):
        super().__init__()
        self.sim = sim or SimRover()
        self.sim.connect()
        self.realtime = realtime  # sleep for a drive's duration, like the real robot
        self.mute = False
        self.delay_s = 0.0
        self._garble = 0
        self.received: list[str] = []
        self.executed: list[tuple[str, int]] = []
        self.refused = {"stale": 0, "reused": 0, "badseq": 0}
        self.bad_lines = 0
        self._last_line = b""  # the last executed request and its reply (for retries)
        self._last_reply = b""
        self._last_seq = 0  # 0: nothing since start-up (any SEQ is accepted)

    def garble(self, n: int = 1) -> None:
        self._garble += n

    # -- the protocol (start/close/serve_forever and the pty: teachbot.robots._pty) -----------------
    def _serve(self) -> None:
        buf = b""
        for chunk in self._chunks():
            buf += chunk
            while b"\n" in buf:
                line, _, buf = buf.partition(b"\n")
                reply = self.handle(line)
                if reply is None or self.mute:
                    continue
                if self.delay_s:
                    time.sleep(self.delay_s)
                if self._garble > 0:
                    self._garble -= 1
                    i = reply.index(b" ") + 1
                    reply = reply[:i] + bytes([reply[i] ^ 0x01]) + reply[i + 1 :]
                if not self._send(reply):
                    return

    def handle(self, line: bytes) -> bytes | None:
        """The reply to one request line (None for an empty line)."""
        if not line.strip():
            return None
        try:
            if len(line) > MAX_LINE:
                raise ProtocolError(f"request of {len(line)} bytes (at most {MAX_LINE})")
            cmd, seq, args = decode(line)
        except ProtocolError:
            self.bad_lines += 1
            return encode("E", "-", "badline")
        self.received.append(" ".join([cmd, seq, *args]))
        n = int(seq) if seq.isdigit() and len(seq) <= 5 else 0
        if not 1 <= n <= MAX_SEQ:
            self.refused["badseq"] += 1
            return encode("E", "-", "badseq")
        line = line.rstrip(b"\r")
        if cmd != "H" and self._last_seq and n == self._last_seq:
            if line == self._last_line:
                return self._last_reply  # a retry: answer again, do not act again
            self.refused["reused"] += 1
            return encode("E", seq, "reused")
        if cmd != "H" and self._last_seq and not seq_newer(n, self._last_seq):
            self.refused["stale"] += 1
            return encode("E", seq, "stale")  # a late duplicate or a replay: never act twice
        try:
            reply = self._execute(cmd, seq, args)
        except (ValueError, IndexError, RobotError):
            reply = encode("E", seq, "badargs")  # a fixed word, as the firmware's
        self.executed.append((cmd, n))
        self._last_seq, self._last_line, self._last_reply = n, line, reply
        return reply

    def _execute(self, cmd: str, seq: str, args: list[str]) -> bytes:
        sim = self.sim
        want = {"H": 0, "M": 3, "Q": 0, "X": 0, "R": 4}.get(cmd)
        if want is not None and len(args) != want:
            raise ValueError(f"{cmd} takes {want} arguments")
        if cmd == "H":
            return encode("OK", seq, "rover", PROTOCOL_VERSION, "pose,reset,sim")
        if cmd == "M":
            left, right, ms = (_int(a) for a in args)  # strict integers, as the firmware
            if not (abs(left) <= 400 and abs(right) <= 400 and 0 < ms <= 2000):
                return encode("E", seq, "out-of-range")
            sim.command(np.array([left, right]), duration_s=ms / 1000.0)
            if self.realtime:
                time.sleep(ms / 1000.0)
            return encode("OK", seq)
        if cmd == "Q":
            return self._state_reply(seq, sim.read())
        if cmd == "X":
            sim.stop()
            return encode("OK", seq)
        if cmd == "R":
            pose = np.array([float(args[0]), float(args[1]), float(args[2])])
            return self._state_reply(seq, sim.reset_seeded(pose, int(args[3])))
        return encode("E", seq, "unknown-command", cmd)

    @staticmethod
    def _state_reply(seq: str, st: RobotState) -> bytes:
        return encode(
            "S",
            seq,
            *format_state(
                st.sensors["ultrasonic"],
                st.positions,
                bool(st.sensors["collision"][0]),
                st.sensors["pose"],
                st.sensors.get("obstacle"),
            ),
        )
