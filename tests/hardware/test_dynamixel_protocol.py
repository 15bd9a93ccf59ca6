"""Protocol 2.0 codec: the ROBOTIS e-manual's example packets, byte stuffing, the stream parser."""

from __future__ import annotations

import os

import pytest

from teachbot.robots.arm.dynamixel import protocol as P

# Instruction / status packets printed in the ROBOTIS Protocol 2.0 e-manual (each ends in its CRC).
EMANUAL = {
    "ping ID 1": ("FF FF FD 00 01 03 00 01 19 4E", (1, P.PING, b"", None)),
    "ping status (XM430-W210, fw 38)": (
        "FF FF FD 00 01 07 00 55 00 06 04 26 65 5D",
        (1, P.STATUS, bytes([0x06, 0x04, 0x26]), 0),
    ),
    "read present position": (
        "FF FF FD 00 01 07 00 02 84 00 04 00 1D 15",
        (1, P.READ, bytes([0x84, 0, 4, 0]), None),
    ),
    "read status (166)": (
        "FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0",
        (1, P.STATUS, bytes([0xA6, 0, 0, 0]), 0),
    ),
    "write goal 512": (
        "FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89",
        (1, P.WRITE, bytes([0x74, 0, 0, 2, 0, 0]), None),
    ),
    "write status": ("FF FF FD 00 01 04 00 55 00 A1 0C", (1, P.STATUS, b"", 0)),
    "reboot": ("FF FF FD 00 01 03 00 08 2F 4E", (1, P.REBOOT, b"", None)),
    "sync read ID 1, 2": (
        "FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA",
        (0xFE, P.SYNC_READ, bytes([0x84, 0, 4, 0, 1, 2]), None),
    ),
    "sync write ID 1 = 150, ID 2 = 170": (
        "FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87",
        (0xFE, P.SYNC_WRITE, bytes([0x74, 0, 4, 0, 1, 0x96, 0, 0, 0, 2, 0xAA, 0, 0, 0]), None),
    ),
}


@pytest.mark.parametrize("name", sorted(EMANUAL))
def test_emanual_packets_encode_and_parse_byte_for_byte(name):
    hexs, (dxl_id, inst, params, err) = EMANUAL[name]
    raw = bytes.fromhex(hexs)
    assert P.crc16(raw[:-2]) == raw[-2] | (raw[-1] << 8)
    built = P.status(dxl_id, err, params) if inst == P.STATUS else P.packet(dxl_id, inst, params)
    assert built == raw
    (pkt,) = P.PacketReader().feed(raw)
    assert (pkt.id, pkt.instruction, pkt.params, pkt.error, pkt.crc_ok) == (dxl_id, inst, params, err, True)


def test_crc_table_and_sdk_agree_on_random_data():
    sdk = pytest.importorskip("dynamixel_sdk", reason="dynamixel-sdk is the optional [dynamixel] extra")
    ph = sdk.Protocol2PacketHandler()
    assert P.CRC_TABLE[:4] == [0x0000, 0x8005, 0x800F, 0x000A]  # the e-manual's table starts so
    for n in (1, 7, 64, 300):
        data = os.urandom(n)
        assert P.crc16(data) == ph.updateCRC(0, list(data), n)


def test_byte_stuffing_round_trip_and_matches_the_sdk():
    params = bytes([0xFF, 0xFF, 0xFD, 0x01, 0xFF, 0xFF, 0xFD])
    raw = P.packet(3, P.WRITE, params)
    assert raw.count(b"\xff\xff\xfd\xfd") == 2  # each header-like run got its extra FD
    assert P.unstuff(P.stuff(bytes([P.WRITE]) + params)) == bytes([P.WRITE]) + params
    (pkt,) = P.PacketReader().feed(raw)
    assert pkt.params == params and pkt.crc_ok
    sdk = pytest.importorskip("dynamixel_sdk", reason="dynamixel-sdk is the optional [dynamixel] extra")
    tx = [0] * 7 + [P.WRITE, *params] + [0, 0]
    tx[4], tx[5], tx[6] = 3, (len(params) + 3) & 0xFF, 0
    stuffed = sdk.Protocol2PacketHandler().addStuffing(tx)
    assert bytes(stuffed[7:-2]) == raw[7:-2]


def test_reader_resyncs_after_garbage_split_reads_and_flags_bad_crc():
    good = P.packet(1, P.PING)
    bad = bytearray(P.packet(2, P.PING))
    bad[-1] ^= 0xFF
    stream = b"\x00\xff\x12" + good + bytes(bad) + good
    r = P.PacketReader()
    got = []
    for i in range(0, len(stream), 3):  # three bytes at a time, as a slow UART delivers them
        got += r.feed(stream[i : i + 3])
    assert [(p.id, p.crc_ok) for p in got] == [(1, True), (2, False), (1, True)]
    assert r.discarded == 3


def test_status_and_hardware_error_texts():
    assert P.status_error_text(P.ERR_CRC) == "CRC error"
    assert P.status_error_text(P.ALERT | P.ERR_DATA_LIMIT) == "data limit error, hardware alert"
    assert P.hw_error_text(0x24) == "overheating, overload"
    assert P.le(-2, 4) == b"\xfe\xff\xff\xff" and P.from_le(b"\xfe\xff\xff\xff", signed=True) == -2
