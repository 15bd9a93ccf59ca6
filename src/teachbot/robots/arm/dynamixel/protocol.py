"""DYNAMIXEL Protocol 2.0 framing and the XM430 control table, written from the ROBOTIS e-manual.

This codec is independent of ``dynamixel-sdk`` on purpose: the fake bus
(:mod:`teachbot.robots.arm.dynamixel.fake_bus`) speaks it servo-side, the server's driver speaks the
SDK host-side, so a test over the pty checks one implementation against the other byte for byte.

Packet (instruction and status alike)::

    FF FF FD 00 | ID | LEN_L LEN_H | INST | [ERR] | PARAMS... | CRC_L CRC_H

``LEN`` counts INST, ERR (status only), the (stuffed) parameters and the CRC. Byte stuffing: after
every ``FF FF FD`` inside INST..PARAMS an extra ``FD`` is sent (so a header never appears inside a
packet); the CRC covers the stuffed bytes from the header on. CRC-16: polynomial 0x8005
(x^16 + x^15 + x^2 + 1), initial value 0, not reflected, no final XOR (the e-manual's table).
The e-manual's ping example ``FF FF FD 00 01 03 00 01 19 4E`` is checked in the tests.

Status error byte: bit 7 (``ALERT``) = the device has a hardware error (read Hardware Error Status,
address 70); bits 0-6 = the error number of this instruction (``ERRORS``).
"""

from __future__ import annotations

from dataclasses import dataclass

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE

# --- instructions -------------------------------------------------------------------------------
PING, READ, WRITE, REG_WRITE, ACTION, FACTORY_RESET, REBOOT, CLEAR = (
    0x01,
    0x02,
    0x03,
    0x04,
    0x05,
    0x06,
    0x08,
    0x10,
)
STATUS, SYNC_READ, SYNC_WRITE, BULK_READ, BULK_WRITE = 0x55, 0x82, 0x83, 0x92, 0x93
INSTRUCTIONS = {
    PING: "PING",
    READ: "READ",
    WRITE: "WRITE",
    REG_WRITE: "REG_WRITE",
    ACTION: "ACTION",
    FACTORY_RESET: "FACTORY_RESET",
    REBOOT: "REBOOT",
    CLEAR: "CLEAR",
    STATUS: "STATUS",
    SYNC_READ: "SYNC_READ",
    SYNC_WRITE: "SYNC_WRITE",
    BULK_READ: "BULK_READ",
    BULK_WRITE: "BULK_WRITE",
}

# --- status error numbers (bits 0-6) and the alert bit ------------------------------------------
ALERT = 0x80
ERR_RESULT_FAIL, ERR_INSTRUCTION, ERR_CRC, ERR_DATA_RANGE, ERR_DATA_LENGTH, ERR_DATA_LIMIT, ERR_ACCESS = (
    range(1, 8)
)
ERRORS = {
    ERR_RESULT_FAIL: "result fail",
    ERR_INSTRUCTION: "instruction error",
    ERR_CRC: "CRC error",
    ERR_DATA_RANGE: "data range error",
    ERR_DATA_LENGTH: "data length error",
    ERR_DATA_LIMIT: "data limit error",
    ERR_ACCESS: "access error",
}

# --- Hardware Error Status (address 70) bits ----------------------------------------------------
HW_ERRORS = {
    0x01: "input voltage error",
    0x04: "overheating",
    0x08: "motor encoder error",
    0x10: "electrical shock",
    0x20: "overload",
}


def hw_error_text(bits: int) -> str:
    names = [name for bit, name in HW_ERRORS.items() if bits & bit]
    return ", ".join(names) if names else f"unknown hardware error 0x{bits:02X}"


def status_error_text(err: int) -> str:
    parts = []
    if err & 0x7F:
        parts.append(ERRORS.get(err & 0x7F, f"error {err & 0x7F}"))
    if err & ALERT:
        parts.append("hardware alert")
    return ", ".join(parts) or "ok"


# --- XM430 control table (address, size); EEPROM below 64 (writable only with torque off) --------
@dataclass(frozen=True)
class Reg:
    addr: int
    size: int
    eeprom: bool = False
    read_only: bool = False


MODEL_NUMBER = Reg(0, 2, True, True)
FIRMWARE_VERSION = Reg(6, 1, True, True)
ID = Reg(7, 1, True)
BAUD_RATE = Reg(8, 1, True)
RETURN_DELAY = Reg(9, 1, True)
DRIVE_MODE = Reg(10, 1, True)
OPERATING_MODE = Reg(11, 1, True)
HOMING_OFFSET = Reg(20, 4, True)
TEMPERATURE_LIMIT = Reg(31, 1, True)
PWM_LIMIT = Reg(36, 2, True)
CURRENT_LIMIT = Reg(38, 2, True)
VELOCITY_LIMIT = Reg(44, 4, True)
MAX_POSITION_LIMIT = Reg(48, 4, True)
MIN_POSITION_LIMIT = Reg(52, 4, True)
SHUTDOWN = Reg(63, 1, True)
TORQUE_ENABLE = Reg(64, 1)
LED = Reg(65, 1)
STATUS_RETURN_LEVEL = Reg(68, 1)
HARDWARE_ERROR_STATUS = Reg(70, 1, read_only=True)
GOAL_CURRENT = Reg(102, 2)
GOAL_VELOCITY = Reg(104, 4)
PROFILE_ACCELERATION = Reg(108, 4)
PROFILE_VELOCITY = Reg(112, 4)
GOAL_POSITION = Reg(116, 4)
MOVING = Reg(122, 1, read_only=True)
PRESENT_CURRENT = Reg(126, 2, read_only=True)
PRESENT_VELOCITY = Reg(128, 4, read_only=True)
PRESENT_POSITION = Reg(132, 4, read_only=True)
PRESENT_INPUT_VOLTAGE = Reg(144, 2, read_only=True)
PRESENT_TEMPERATURE = Reg(146, 1, read_only=True)
TABLE_SIZE = 147
#: current, velocity and position are contiguous: one sync read of 10 bytes gets all three
PRESENT_BLOCK = (PRESENT_CURRENT.addr, PRESENT_CURRENT.size + PRESENT_VELOCITY.size + PRESENT_POSITION.size)

MODEL_XM430_W350 = 1020
MODEL_XM430_W210 = 1030
KNOWN_MODELS = {MODEL_XM430_W350: "XM430-W350", MODEL_XM430_W210: "XM430-W210"}
MODE_POSITION, MODE_CURRENT_POSITION = 3, 5
BAUD_CODES = {9600: 0, 57600: 1, 115200: 2, 1_000_000: 3, 2_000_000: 4, 3_000_000: 5, 4_000_000: 6}
# Units (XM430 e-manual): 4096 position ticks per turn, 0.229 rpm per velocity unit, 2.69 mA per
# current unit. Position mode (3) takes goals 0..4095 and enforces the Min/Max Position Limit
# registers; current-based position mode (5) takes -1,048,575..1,048,575 (multi-turn) and ignores them.
TICKS_PER_REV = 4096
POSITION_MAX = 4095
MULTI_TURN_MAX = 1_048_575
RPM_PER_UNIT = 0.229
AMP_PER_UNIT = 0.00269


# --- CRC ------------------------------------------------------------------------------------------
def _crc_table() -> list[int]:
    table = []
    for i in range(256):
        c = i << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x8005) if c & 0x8000 else (c << 1)
        table.append(c & 0xFFFF)
    return table


CRC_TABLE = _crc_table()  # CRC_TABLE[1] == 0x8005, CRC_TABLE[2] == 0x800F (the e-manual's table)


def crc16(data: bytes | bytearray) -> int:
    crc = 0
    for b in data:
        crc = ((crc << 8) ^ CRC_TABLE[((crc >> 8) ^ b) & 0xFF]) & 0xFFFF
    return crc


# --- framing --------------------------------------------------------------------------------------
def stuff(body: bytes) -> bytes:
    """Insert an ``FD`` after every ``FF FF FD`` in INST..PARAMS."""
    out = bytearray()
    for b in body:
        out.append(b)
        if b == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF:
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    out = bytearray()
    i = 0
    while i < len(body):
        out.append(body[i])
        if body[i] == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF:
            i += 1  # skip the stuffed FD
        i += 1
    return bytes(out)


def packet(dxl_id: int, instruction: int, params: bytes = b"", error: int | None = None) -> bytes:
    """An instruction packet, or a status packet when ``error`` is given (instruction 0x55)."""
    if not 0 <= dxl_id <= 0xFE:
        raise ValueError(f"DYNAMIXEL id {dxl_id} outside 0..254")
    body = bytes([instruction]) + (bytes([error]) if error is not None else b"") + bytes(params)
    body = stuff(body)
    length = len(body) + 2
    head = HEADER + bytes([dxl_id, length & 0xFF, length >> 8])
    crc = crc16(head + body)
    return head + body + bytes([crc & 0xFF, crc >> 8])


def status(dxl_id: int, error: int = 0, params: bytes = b"") -> bytes:
    return packet(dxl_id, STATUS, params, error=error)


@dataclass(frozen=True)
class Packet:
    """One received packet: ``error`` is None for instruction packets; ``crc_ok`` False if corrupt."""

    id: int
    instruction: int
    params: bytes
    error: int | None
    crc_ok: bool
    raw: bytes


class PacketReader:
    """Stream parser: ``feed(bytes)`` returns the complete packets found (resyncs on garbage)."""

    def __init__(self, max_length: int = 1024):
        self.buf = bytearray()
        self.max_length = max_length
        self.discarded = 0  # bytes skipped while looking for a header

    def feed(self, data: bytes) -> list[Packet]:
        self.buf += data
        out: list[Packet] = []
        while True:
            i = self.buf.find(HEADER)
            if i < 0:
                keep = 3  # a header may be split across reads
                self.discarded += max(0, len(self.buf) - keep)
                del self.buf[: max(0, len(self.buf) - keep)]
                return out
            if i:
                self.discarded += i
                del self.buf[:i]
            if len(self.buf) < 7:
                return out
            length = self.buf[5] | (self.buf[6] << 8)
            if length < 3 or length > self.max_length:
                self.discarded += 1
                del self.buf[:1]  # not a real header: look further on
                continue
            total = 7 + length
            if len(self.buf) < total:
                return out
            raw = bytes(self.buf[:total])
            del self.buf[:total]
            crc_ok = crc16(raw[:-2]) == (raw[-2] | (raw[-1] << 8))
            body = unstuff(raw[7:-2])
            inst = body[0]
            if inst == STATUS and len(body) >= 2:
                out.append(Packet(raw[4], inst, body[2:], body[1], crc_ok, raw))
            else:
                out.append(Packet(raw[4], inst, body[1:], None, crc_ok, raw))


def le(value: int, size: int) -> bytes:
    """``value`` as ``size`` little-endian bytes (two's complement for negatives)."""
    return int(value & ((1 << (8 * size)) - 1)).to_bytes(size, "little")


def from_le(data: bytes | bytearray, signed: bool = False) -> int:
    return int.from_bytes(bytes(data), "little", signed=signed)
