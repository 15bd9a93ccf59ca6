"""The serial line protocol over a pty fake: checksums, garbled lines, timeouts, env equality."""

from __future__ import annotations

import time

import numpy as np
import pytest

from teachbot.envs.arena import make_arena
from teachbot.robots.base import RobotError, RobotTimeout
from teachbot.robots.rover.fake import FakeRover
from teachbot.robots.rover.serial import ProtocolError, SerialRover, checksum, decode, encode
from teachbot.robots.rover.sim import SimRover


def test_line_format_and_checksum():
    # 'H' ^ ' ' ^ '1' = 0x48 ^ 0x20 ^ 0x31 = 0x59
    assert checksum("H 1") == "59"
    assert encode("H", 1) == b"H 1*59\n"
    assert decode(b"M 7 200 -200 250*" + checksum("M 7 200 -200 250").encode() + b"\n") == (
        "M",
        "7",
        ["200", "-200", "250"],
    )
    assert decode(encode("R", 3, 0.1, 1.5707963267948966))[2] == ["0.1", "1.5707963267948966"]  # floats exact
    for bad in (b"H 1*58\n", b"H 1\n", b"H*2A", b"\xff\xfe*00"):
        with pytest.raises(ProtocolError):
            decode(bad)


@pytest.fixture
def fake():
    with FakeRover(SimRover()) as f:
        yield f


def test_env_over_pty_equals_in_process_env(fake):
    local, remote = make_arena(), make_arena(robot=f"serial:{fake.port}")
    a, _ = local.reset(seed=11)
    b, _ = remote.reset(seed=11)
    np.testing.assert_array_equal(a, b)
    rng = np.random.default_rng(0)
    for _ in range(60):
        act = int(rng.integers(4))
        ra, rb = local.step(act), remote.step(act)
        np.testing.assert_array_equal(ra[0], rb[0])
        assert ra[1] == rb[1] and ra[4]["collision"] == rb[4]["collision"]
        np.testing.assert_array_equal(ra[4]["pose"], rb[4]["pose"])
    remote.close()


def test_faulty_sensor_env_over_pty_equals_in_process(fake):
    kw = {"faulty_sensor": "front", "faulty_motor": "right", "start": "bottom-right"}
    local, remote = make_arena(**kw), make_arena(robot=f"serial:{fake.port}", **kw)
    np.testing.assert_array_equal(local.reset(seed=2)[0], remote.reset(seed=2)[0])
    for act in [0, 0, 2, 3, 1, 0, 0, 0, 2, 2]:
        np.testing.assert_array_equal(local.step(act)[0], remote.step(act)[0])


def test_garbled_reply_is_survived_and_the_drive_not_repeated(fake):
    local, remote = make_arena(), make_arena(robot=f"serial:{fake.port}")
    local.reset(seed=4)
    remote.reset(seed=4)
    fake.garble(1)  # the reply to the next request (the drive) arrives with a flipped byte
    ra, rb = local.step(0), remote.step(0)
    assert remote.unwrapped.robot.garbled == 1
    np.testing.assert_array_equal(ra[0], rb[0])  # re-sent with the same seq: replayed, not driven twice
    np.testing.assert_array_equal(ra[4]["pose"], rb[4]["pose"])
    assert sum(r.startswith("M ") for r in fake.received) == 2  # the request was received twice


def test_garbled_request_gets_badline_and_is_resent(fake):
    rover = SerialRover(fake.port, timeout_s=0.3)
    rover.connect()
    assert fake.handle(b"Q 5*00") == encode("E", "-", "badline")  # what the robot answers to garbage
    rover.ser.write(b"garbage\n")  # a stray line on the wire: its badline reply must not confuse us
    st = rover.read()
    assert st.sensors["ultrasonic"].shape == (4,) and fake.bad_lines >= 1
    rover.close()


def test_timeout_raises_clear_error_sends_stop_and_does_not_hang(fake):
    rover = SerialRover(fake.port, timeout_s=0.2, retries=1)
    rover.connect()
    fake.mute = True  # a dead Bluetooth link: requests arrive, nothing comes back
    t0 = time.monotonic()
    with pytest.raises(RobotTimeout, match=r"did not answer 'M .*within .*\(2 tries\); robot stopped"):
        rover.command(np.array([200.0, 200.0]))
    assert time.monotonic() - t0 < 2 * (0.2 + 0.25) + 0.5  # bounded: (timeout + drive) per try
    time.sleep(0.2)
    assert fake.received[-1].startswith("X ")  # the best-effort stop went out
    fake.mute = False
    assert rover.read().sensors["ultrasonic"].shape == (4,)  # and the link recovers
    rover.close()


def test_only_garbage_raises_robot_error(fake):
    rover = SerialRover(fake.port, timeout_s=0.2, retries=2)
    rover.connect()
    fake.garble(10)
    with pytest.raises(RobotError, match="no valid reply .* bad checksum"):
        rover.read()
    rover.close()


def test_unopenable_port_and_non_rover():
    with pytest.raises(RobotError, match="cannot open"):
        SerialRover("/dev/does-not-exist").connect()
    with pytest.raises(ValueError, match="moving_obstacle"):
        make_arena(robot="serial:/dev/null", moving_obstacle=True)


def test_killed_fake_gives_a_clear_error_not_a_hang():
    fake = FakeRover(SimRover())
    port = fake.start()
    rover = SerialRover(port, timeout_s=0.2, retries=1)
    rover.connect()
    rover.read()
    fake.close()  # the robot's end of the link goes away
    t0 = time.monotonic()
    with pytest.raises(RobotError, match=r"link to .* lost|did not answer"):
        rover.read()
    assert time.monotonic() - t0 < 2.0
    rover.stop()  # stop on a dead link logs, does not raise
    rover.close()


def test_whole_method_over_the_serial_port(fake, tmp_path):
    """Random walk, Algorithm 2, pre-training and online learning, all through the pty."""
    from teachbot.agents.hitl.annotate import Annotations, label_all, random_walk, rule_label
    from teachbot.train import Trainer

    walk_env = make_arena(robot=f"serial:{fake.port}")
    walk = random_walk(walk_env, 100, seed=0)
    ann = Annotations.new(walk["readings"])
    ann.labels = label_all(ann.readings, rule_label)
    ann.save(tmp_path / "walk.json")
    walk_env.close()  # one host on the port at a time
    t = Trainer(
        "arena",
        "hitl",
        tmp_path / "run",
        {
            "steps": 50,
            "learning_starts": 0,
            "eval_every": 0,
            "eval_episodes": 1,
            "progress": False,
            "env.robot": f"serial:{fake.port}",
            "agent.annotations": str(tmp_path / "walk.json"),
        },
    )
    t.train()
    assert t.updates == 50 and sum(r.startswith("M ") for r in fake.received) >= 100 + 50


# --- protocol v2: sequence numbers (issue 16/19) ---------------------------------------------------
def _drives(fake: FakeRover) -> list[int]:
    return [seq for cmd, seq in fake.executed if cmd == "M"]


def test_retry_replay_and_reuse_never_act_twice():
    fake = FakeRover(SimRover())
    m2 = encode("M", 2, 200, 200, 250).rstrip(b"\n")
    assert fake.handle(encode("H", 1).rstrip(b"\n")).startswith(b"OK 1 rover 2 ")
    first = fake.handle(m2)
    assert first == encode("OK", 2)
    assert fake.handle(m2) == first  # a retry: the cached reply
    assert fake.handle(encode("M", 2, 100, 100, 250).rstrip(b"\n")) == encode("E", 2, "reused")
    assert fake.handle(encode("X", 3).rstrip(b"\n")) == encode("OK", 3)
    assert fake.handle(m2) == encode("E", 2, "stale")  # a replay after newer requests
    assert _drives(fake) == [2]  # the drive ran exactly once
    assert fake.refused == {"stale": 1, "reused": 1, "badseq": 0}
    assert fake.handle(b"Q 0*" + checksum("Q 0").encode()) == encode("E", "-", "badseq")
    assert fake.handle(b"Q 1 " + b"9" * 100 + b"*00") == encode("E", "-", "badline")  # over MAX_LINE


def test_sequence_window_wraps_and_hello_restarts_it():
    fake = FakeRover(SimRover())
    line = lambda *a: encode(*a).rstrip(b"\n")  # noqa: E731
    fake.handle(line("H", 65534))
    assert fake.handle(line("X", 65535)) == encode("OK", 65535)
    assert fake.handle(line("X", 1)) == encode("OK", 1)  # 1 follows 65535
    assert fake.handle(line("X", 40000)) == encode("E", 40000, "stale")  # 32,767+ behind 1 (wrapped)
    assert fake.handle(line("H", 40000)).startswith(b"OK 40000 rover")  # a new host session
    assert fake.handle(line("X", 40001)) == encode("OK", 40001)


def test_two_hosts_on_one_robot_resync_and_never_double_drive(fake):
    # the protocol's own rules, below the driver's exclusive open (which refuses a second host)
    a = SerialRover(fake.port, timeout_s=1.0, exclusive=False)
    b = SerialRover(fake.port, timeout_s=1.0, exclusive=False)
    a.connect()
    for _ in range(5):
        a.command(np.array([100.0, 100.0]))
    b.connect()  # b's hello restarts the window at 1: a's next SEQ (7) is still newer
    b.command(np.array([50.0, 50.0]))  # SEQ 2
    for _ in range(3):
        a.command(np.array([100.0, 100.0]))  # a runs far ahead...
    b.command(np.array([50.0, 50.0]))  # ...so b's SEQ 3 is stale: b says hello and resends once
    assert b.resyncs == 1 and a.resyncs == 0
    drives = _drives(fake)
    assert len(drives) == 10  # 10 commands, 10 drives: the stale one did not run, its resend did
    a.close()
    b.close()


@pytest.mark.parametrize("seed", range(3))
def test_fuzzed_streams_on_the_pty_never_act_twice(seed):
    """Random retries, replays and garbage written raw to the fake's pty (no g++ needed; the C++
    firmware gets the same fuzz in tests/hardware/test_rover_firmware.py)."""
    import os
    import select
    import tty

    rng = np.random.default_rng(seed)
    sent: list[bytes] = []
    stream = []
    seq = 0
    for _ in range(300):
        r = rng.random()
        if r < 0.5 or not sent:
            seq = seq % 65535 + 1
            sent.append(
                encode(str(rng.choice(list("MQX"))), seq, *([int(rng.integers(-400, 401))] * 2 + [5]))
            )
            if not sent[-1].startswith(b"M"):
                sent[-1] = encode(sent[-1][:1].decode(), seq)
            stream.append(sent[-1])
        elif r < 0.7:
            stream.append(sent[-1])  # retry
        elif r < 0.9:
            stream.append(sent[int(rng.integers(len(sent)))])  # replay
        else:
            stream.append(
                bytes(rng.integers(0, 256, int(rng.integers(1, 40)), dtype=np.uint8)).replace(b"\n", b"")
                + b"\n"
            )
    with FakeRover(SimRover()) as fake:
        fd = os.open(fake.port, os.O_RDWR | os.O_NOCTTY)
        tty.setraw(fd)
        os.write(fd, b"".join(stream) + encode("H", "00001"))
        got, end = b"", time.monotonic() + 20
        while b"OK 00001 rover" not in got and time.monotonic() < end:
            if select.select([fd], [], [], 0.05)[0]:
                got += os.read(fd, 65536)
        os.close(fd)
        assert b"OK 00001 rover" in got
        seqs = [s for c, s in fake.executed if c != "H"]
    assert len(seqs) == len(set(seqs)) and seqs == sorted(seqs)  # no wrap in 300 requests
    assert len(seqs) <= len({ln for ln in sent})
