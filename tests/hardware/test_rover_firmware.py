"""The rover firmware's portable C++ protocol (firmware/rover/) against the Python driver and fake.

The C++ is compiled with the system g++ and run with its stdin/stdout on a pty master; the
Python ``SerialRover`` opens the slave exactly as it opens /dev/ttyUSB0. A hypothesis fuzz sends
the same random byte streams (new requests, retries, replays of old lines, garbage, flipped bits,
over-long lines) to the C++ robot and to the Python fake, both on ptys, and requires byte-identical
replies and that no command is executed twice.
"""

from __future__ import annotations

import os
import select
import shutil
import subprocess
import time
import tty
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from teachbot.robots.rover.fake import FakeRover
from teachbot.robots.rover.serial import PROTOCOL_VERSION, SerialRover, checksum, encode, seq_newer

FW = Path(__file__).resolve().parents[2] / "firmware" / "rover"
GXX = shutil.which("g++")
pytestmark = pytest.mark.skipif(GXX is None, reason="no system g++ to compile firmware/rover/protocol.cpp")
SENTINEL = encode("H", "00001").rstrip(b"\n")  # a SEQ spelling the generator never makes


@pytest.fixture(scope="module")
def binary(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fw") / "rover_host"
    cmd = [GXX, "-std=c++11", "-O1", "-Wall", "-Wextra", "-Werror", "-o", str(out)]
    subprocess.run([*cmd, str(FW / "protocol.cpp"), str(FW / "host" / "host_main.cpp")], check=True)
    return out


class CppRover:
    """The compiled firmware on a pty: ``port`` for SerialRover, ``fd`` for raw bytes."""

    def __init__(self, binary: Path, *args: str):
        self.master, slave = os.openpty()
        tty.setraw(slave)
        tty.setraw(self.master)
        self.port = os.ttyname(slave)
        self.slave = slave
        self.proc = subprocess.Popen(
            [str(binary), *args], stdin=self.master, stdout=self.master, stderr=subprocess.PIPE
        )

    def log(self) -> list[str]:
        self.close()
        return self.proc.stderr.read().decode().split("\n")

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(5)
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass


def exchange(fd: int, stream: bytes, timeout: float = 10.0) -> bytes:
    """Write ``stream`` + the sentinel hello to ``fd``; the bytes that come back up to its reply."""
    os.write(fd, stream + SENTINEL + b"\n")
    got, end = b"", time.monotonic() + timeout
    while b"OK 00001 rover" not in got:
        r, _, _ = select.select([fd], [], [], 0.05)
        if r:
            got += os.read(fd, 4096)
        assert time.monotonic() < end, f"no sentinel reply; got {got[-200:]!r}"
    while not got.endswith(b"\n"):
        got += os.read(fd, 4096)
    return got


def test_python_driver_talks_to_the_firmware(binary):
    fw = CppRover(binary, "--time-scale", "10")
    try:
        rover = SerialRover(fw.port, timeout_s=1.0)
        rover.connect()
        assert rover.caps == {"fw"}
        st_ = rover.read()
        np.testing.assert_allclose(st_.sensors["ultrasonic"], [70.0, 70.0, 50.0, 50.0])
        t0 = time.monotonic()
        rover.command(np.array([200.0, -150.0]), duration_s=1.0)  # 1 s at time-scale 10 -> 0.1 s
        assert time.monotonic() - t0 >= 0.09  # the reply came when the drive ended
        rover.stop()
        rover.close()
    finally:
        log = fw.log()
    drives = [ln.split()[1:3] for ln in log if ln.startswith("DRIVE")]
    assert ["200", "-150"] in drives and drives[-1] == ["0", "0"]  # motors off at the end
    assert sum(ln.startswith("EXEC") for ln in log) == 4  # H, Q, M, X: each once


def test_version_1_robot_is_refused(binary, tmp_path):
    # a robot answering "rover 1" (a protocol without stale checks) must be refused at hello
    with FakeRover() as fake:
        import teachbot.robots.rover.fake as fake_mod

        old = fake_mod.PROTOCOL_VERSION
        fake_mod.PROTOCOL_VERSION = 1
        try:
            with pytest.raises(Exception, match="speaks protocol 1, we speak 2"):
                SerialRover(fake.port).connect()
        finally:
            fake_mod.PROTOCOL_VERSION = old
    assert PROTOCOL_VERSION == 2


def ok(body: str) -> bytes:
    """A well-formed request line (its right checksum), without the newline."""
    return f"{body}*{checksum(body)}".encode()


LINES = [
    ok("H 1"),
    ok("M 2 200 200 250"),
    ok("M 2 200 200 250"),  # a retry: the cached reply, no second drive
    ok("M 2 100 100 250"),  # the same SEQ, other bytes: reused
    ok("X 3"),
    ok("M 2 200 200 250"),  # a replay of an old line: stale
    ok("M 4 500 0 100"),  # out of range
    ok("M 5 1_0 0 100"),  # Python's int() would take it; the protocol does not
    ok("M 6 10 10"),  # too few arguments
    ok("Z 7"),
    ok("Q 8 1"),
    ok("x 0"),  # SEQ 0: badseq
    b"X 9*4m",  # a bad checksum digit
    ok("X*1 9"),  # two '*'
    ok("X 65535"),  # 32,767+ behind in wrap-around order: stale
    ok("H 65534"),
    ok("X 65535"),
    ok("X 1"),  # 1 follows 65535
    b"\xff\xfe",
    ok("M 3 " + "1" * 100),  # over MAX_LINE
    b"   ",  # blank: no reply
    ok("M 2 0 0 5") + b"\r",  # CR LF line ending
]


def test_fixed_exchange_is_byte_identical_to_the_python_fake(binary):
    fw = CppRover(binary, "--caps", "pose,reset,sim", "--time-scale", "1000")
    try:
        cpp = exchange(fw.slave, b"".join(ln + b"\n" for ln in LINES))
    finally:
        fw.close()
    with FakeRover() as fake:
        master = os.open(fake.port, os.O_RDWR | os.O_NOCTTY)
        tty.setraw(master)
        try:
            py = exchange(master, b"".join(ln + b"\n" for ln in LINES))
        finally:
            os.close(master)
    assert cpp == py
    replies = cpp.split(b"\n")
    assert b"E 2 reused*" in cpp and b"E 2 stale*" in cpp and b"E - badseq*" in cpp
    # the original, the retry's cached copy, and the CR LF line (SEQ 2 again after the wrap)
    assert replies.count(b"OK 2*16") == 3


ops = st.lists(
    st.one_of(
        st.tuples(
            st.just("new"),
            st.sampled_from("HMQX"),
            st.integers(-450, 450),
            st.integers(-450, 450),
            st.integers(0, 2100),
        ),
        st.tuples(st.just("retry")),
        st.tuples(st.just("replay"), st.integers(0, 30)),
        st.tuples(st.just("jump"), st.integers(1, 65535)),
        st.tuples(st.just("garbage"), st.binary(min_size=0, max_size=120).filter(lambda b: b"\n" not in b)),
        st.tuples(st.just("flip"), st.integers(0, 200)),
    ),
    min_size=1,
    max_size=40,
)


def build_stream(program: list[tuple]) -> bytes:
    seq, sent, out = 0, [], []
    for op in program:
        if op[0] == "new":
            seq = seq % 65535 + 1
            _, cmd, a, b, ms = op
            line = encode(cmd, seq, a, b, ms) if cmd == "M" else encode(cmd, seq)
            sent.append(line)
            out.append(line)
        elif op[0] == "retry" and sent:
            out.append(sent[-1])
        elif op[0] == "replay" and sent:
            out.append(sent[op[1] % len(sent)])
        elif op[0] == "jump":
            seq = op[1] - 1  # the host's counter jumps (a restarted host without hello)
        elif op[0] == "garbage":
            out.append(op[1] + b"\n")
        elif op[0] == "flip" and sent:
            line = bytearray(sent[-1])
            i = op[1] % (len(line) - 1)
            line[i] ^= 0x01 if line[i] != 0x0B else 0x02  # never create a newline
            out.append(bytes(line))
    return b"".join(out)


# 40 in CI (~3 s); TEACHBOT_FUZZ_EXAMPLES=2000 for a long hunt (docs/real_robots.md has the counts)
@settings(
    max_examples=int(os.environ.get("TEACHBOT_FUZZ_EXAMPLES", "40")),
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(program=ops)
def test_fuzz_firmware_and_fake_agree_and_never_act_twice(binary, program):
    stream = build_stream(program)
    fw = CppRover(binary, "--caps", "pose,reset,sim", "--time-scale", "1000")
    try:
        cpp = exchange(fw.slave, stream)
    finally:
        log = fw.log()
    with FakeRover() as fake:
        master = os.open(fake.port, os.O_RDWR | os.O_NOCTTY)
        tty.setraw(master)
        try:
            py = exchange(master, stream)
        finally:
            os.close(master)
        executed = fake.executed[:-1]  # the sentinel hello last
    # Q replies differ only where the fake knows its pose: compare everything else byte for byte
    strip = [r for r in cpp.split(b"\n") if not r.startswith(b"S ")]
    assert strip == [r for r in py.split(b"\n") if not r.startswith(b"S ")]
    assert cpp.count(b"\nS ") + cpp.startswith(b"S ") == py.count(b"\nS ") + py.startswith(b"S ")
    n_exec = sum(ln.startswith("EXEC") for ln in log)
    assert n_exec == len(fake.executed)
    last = 0  # between hellos every executed SEQ is newer than the one before: none runs twice
    for cmd, seq in executed:
        if cmd != "H":
            assert last == 0 or seq_newer(seq, last), (cmd, seq, last)
        last = seq


def test_arduino_sketch_compiles_against_a_stub_core(tmp_path):
    """rover.ino with a minimal Arduino.h stub: catches syntax/type errors in the thin hardware part."""
    (tmp_path / "Arduino.h").write_text(
        "#pragma once\n#include <stdint.h>\n#include <stdlib.h>\n#include <stddef.h>\n"
        "#define A0 14\n#define A1 15\n#define A2 16\n#define A3 17\n#define A4 18\n#define A5 19\n"
        "#define HIGH 1\n#define LOW 0\n#define OUTPUT 1\n#define INPUT 0\n"
        "void pinMode(int, int); void digitalWrite(int, int); void analogWrite(int, int);\n"
        "void delayMicroseconds(unsigned); unsigned long pulseIn(int, int, unsigned long);\n"
        "unsigned long millis();\n"
        "struct SerialT { void begin(long); int available(); int read(); size_t write(const uint8_t*, size_t); };\n"
        "extern SerialT Serial;\n"
    )
    src = tmp_path / "rover.cpp"
    src.write_text('#include "Arduino.h"\n' + (FW / "rover.ino").read_text())
    subprocess.run(
        [
            GXX,
            "-std=c++11",
            "-fsyntax-only",
            "-Wall",
            "-Wextra",
            "-I",
            str(tmp_path),
            "-I",
            str(FW),
            str(src),
        ],
        check=True,
    )
