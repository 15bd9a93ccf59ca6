"""DynamixelArm (dynamixel-sdk) against the fake XM430 bus on a pty: every packet type, every fault.

The fake bus parses and builds packets with teachbot's own codec, the driver with the ROBOTIS SDK,
so each test exchanges real Protocol 2.0 bytes over a pseudo-terminal.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("dynamixel_sdk", reason="dynamixel-sdk is the optional [dynamixel] extra")

from teachbot.robots.arm.dynamixel import protocol as P  # noqa: E402
from teachbot.robots.arm.dynamixel.calibration import (  # noqa: E402
    Calibration,
    CalibrationError,
    calibration_from_dict,
    load_calibration,
)
from teachbot.robots.arm.dynamixel.driver import DynamixelArm, DynamixelFault  # noqa: E402
from teachbot.robots.arm.dynamixel.fake_bus import FakeDynamixelBus  # noqa: E402
from teachbot.robots.arm.model import HOME, JOINT_HIGH, JOINT_LOW  # noqa: E402
from teachbot.robots.base import RobotError  # noqa: E402

CAL = load_calibration()
# The fake answers from a Python thread on a shared machine: give it more than a servo's 34 ms.
LATENCY_MS = 150.0


@pytest.fixture
def bus():
    b = FakeDynamixelBus(CAL.ids, mounting=CAL, home=HOME)
    b.start()
    yield b
    b.close()


def arm_on(bus: FakeDynamixelBus, **kw) -> DynamixelArm:
    kw.setdefault("latency_timer_ms", LATENCY_MS)
    arm = DynamixelArm(bus.port, calibration=CAL, pace=False, **kw)
    arm.connect()
    return arm


def test_connect_configures_every_servo_and_holds_where_it_is(bus):
    arm = arm_on(bus)
    for i in CAL.ids:
        s = bus.servos[i]
        assert s.torque and s.get(P.OPERATING_MODE) == P.MODE_CURRENT_POSITION
        assert s.get(P.CURRENT_LIMIT) == s.get(P.GOAL_CURRENT) == round(1.5 / P.AMP_PER_UNIT)
        assert s.get(P.GOAL_POSITION, signed=True) == s.get(P.PRESENT_POSITION, signed=True)
    np.testing.assert_allclose(arm.read().positions, HOME, atol=2 * np.pi / 4096)
    assert bus.counts["PING"] == 4 and bus.counts["READ"] > 0 and bus.counts["WRITE"] > 0
    arm.close()


def test_command_and_read_are_sync_write_and_sync_read_in_servo_units(bus):
    arm = arm_on(bus)
    target = HOME + np.array([0.3, -0.2, 0.1, -0.4])
    n_sw, n_sr = bus.counts["SYNC_WRITE"], bus.counts["SYNC_READ"]
    arm.command(target)
    st = arm.read()
    assert bus.counts["SYNC_WRITE"] == n_sw + 1 and bus.counts["SYNC_READ"] == n_sr + 1
    expect = 2048 + np.rint(target * 4096 / (2 * np.pi))  # hand conversion, zero 2048, direction +1
    got = [bus.servos[i].get(P.GOAL_POSITION, signed=True) for i in CAL.ids]
    np.testing.assert_array_equal(got, expect)
    np.testing.assert_allclose(st.positions, target, atol=0.5 * 2 * np.pi / 4096)
    bus.servos[12].set(P.PRESENT_CURRENT, -372)  # -372 x 2.69 mA = 1.00068 A
    assert arm.read().efforts[1] == pytest.approx(1.00068)
    arm.close()


def test_direction_and_zero_offset_come_from_the_calibration(bus):
    bus.close()
    cal = Calibration(ids=CAL.ids, zero_ticks=(1000, 2048, 3000, 2048), direction=(-1, 1, -1, 1))
    with FakeDynamixelBus(cal.ids, mounting=cal, home=HOME) as b:
        arm = DynamixelArm(b.port, calibration=cal, pace=False, latency_timer_ms=LATENCY_MS)
        arm.connect()
        np.testing.assert_allclose(arm.read().positions, HOME, atol=2 * np.pi / 4096)
        arm.command(HOME + 0.1)
        arm.read()  # a SYNC_WRITE has no reply: the next exchange orders it
        assert b.servos[11].get(P.GOAL_POSITION, signed=True) == round(
            1000 - (HOME[0] + 0.1) * 4096 / (2 * np.pi)
        )
        arm.close()


def test_refuses_targets_outside_the_calibrated_limits_before_the_bus(bus):
    arm = arm_on(bus)
    writes = bus.goal_writes
    for bad in (np.array([0.0, 1.6, 0.0, 0.0]), np.array([np.nan, 0, 0, 0]), np.zeros(3)):
        with pytest.raises(RobotError, match="refusing target"):
            arm.command(bad)
    assert bus.goal_writes == writes and bus.violations == 0
    arm.close()


def test_servo_side_checks_eeprom_lock_and_position_mode_limits(bus):
    arm = arm_on(bus)
    with pytest.raises(DynamixelFault, match="servo ID 11 refused .* access error"):
        arm._write(11, P.OPERATING_MODE, 3)  # EEPROM while torque is on
    arm._write(12, P.TORQUE_ENABLE, 0)
    arm._write(12, P.OPERATING_MODE, P.MODE_POSITION)  # single-turn mode honours the limit registers
    arm._write(12, P.TORQUE_ENABLE, 1)
    with pytest.raises(DynamixelFault, match="servo ID 12 refused .* data limit error"):
        arm._write(12, P.GOAL_POSITION, int(CAL.tick_limits()[1][1]) + 10)
    assert bus.violations == 1  # the bus audit saw that goal too (refused by the servo)
    arm.close()


def test_reboot_clears_an_overload_and_recover_configures_again(bus):
    arm = arm_on(bus)
    bus.overload(13)
    with pytest.raises(
        DynamixelFault, match=r"servo ID 13 reports a hardware error: overload \(Hardware Error Status 0x20\)"
    ):
        arm.read()
    assert not bus.servos[13].torque  # the servo switched itself off
    arm.recover()
    assert bus.counts["REBOOT"] == 1 and bus.servos[13].torque
    assert bus.servos[13].get(P.HARDWARE_ERROR_STATUS) == 0
    arm.read()
    arm.close()


def test_a_servo_that_stops_answering_is_named(bus):
    arm = arm_on(bus)
    bus.mute(13)
    with pytest.raises(DynamixelFault, match="servo ID 13 did not answer to a sync read") as e:
        arm.read()
    assert e.value.kind == "no-answer" and e.value.ids == (13,)
    arm.close()


def test_absent_servo_at_start_up_is_named(bus):
    bus.mute(14)
    with pytest.raises(DynamixelFault, match="servo ID 14 did not answer to a ping"):
        arm_on(bus, retries=0)


def test_crc_errors_one_is_retried_a_persistent_one_is_a_fault(bus):
    arm = arm_on(bus, retries=1)
    bus.corrupt_replies(1, dxl_id=12)
    arm.read()  # one corrupt status packet: the retry reads cleanly
    assert arm.stats["retries"] >= 1
    bus.corrupt_replies(10, dxl_id=12)
    with pytest.raises(
        DynamixelFault, match="servo ID 12 answered with a corrupt packet \\(CRC error\\)"
    ) as e:
        arm.read()
    assert e.value.kind == "crc"
    arm.close()


def test_a_corrupt_instruction_gets_the_crc_error_status(bus):
    arm = arm_on(bus, retries=0)
    bus.corrupt_requests(1)
    with pytest.raises(DynamixelFault, match="servo ID 11 refused .*CRC error"):
        arm._write(11, P.LED, 1)
    assert bus.crc_errors == 1
    arm._write(11, P.LED, 1)  # the next clean packet is accepted
    arm.close()


def test_every_packet_type_was_exchanged(bus):
    """Coverage of the fake's instruction set over one session (each type at least once)."""
    arm = arm_on(bus)
    arm.command(HOME)
    arm.read()
    bus.overload(11)
    with pytest.raises(DynamixelFault):
        arm.read()
    arm.recover()
    assert {"PING", "READ", "WRITE", "SYNC_READ", "SYNC_WRITE", "REBOOT"} <= set(bus.counts)
    arm.close()


@pytest.mark.parametrize(
    "change, match",
    [
        ({"ids": [11, 11, 13, 14]}, "distinct"),
        ({"direction": [1, 0, 1, 1]}, "direction"),
        ({"high": [3.2, 1.5, 1.4, 1.97]}, "joint 1: limits .* beyond the arm's"),
        ({"low": [-3.0, -1.5, 1.5, -1.7]}, "joint 3: low 1.5 / high 1.4"),
        ({"zero_ticks": [2048, 2048, 2e6, 2048]}, "joint 3 low .* outside the goal range"),
        ({"trip_current_a": -1}, "trip_current_a=-1.0"),
        ({"colour": "red"}, "unknown field"),
        ({"format": 9}, "format 9"),
    ],
)
def test_calibration_is_checked_against_the_joint_limits(change, match):
    base = {"ids": [11, 12, 13, 14], "low": JOINT_LOW.tolist(), "high": JOINT_HIGH.tolist()}
    with pytest.raises(CalibrationError, match=match):
        calibration_from_dict({**base, **change}, "test.json")


def test_calibration_files(tmp_path):
    assert CAL.ids == (11, 12, 13, 14) and np.allclose(CAL.low, JOINT_LOW)
    with pytest.raises(CalibrationError, match="not found"):
        load_calibration(tmp_path / "nope.json")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(CalibrationError, match="bad.json: cannot read JSON"):
        load_calibration(tmp_path / "bad.json")
    assert load_calibration(None, ids=(1, 2, 3, 4)).ids == (1, 2, 3, 4)
    q = np.array([-np.pi, -1.5, 0.0, 1.97])
    np.testing.assert_allclose(CAL.to_rad(CAL.to_ticks(q)), q, atol=np.pi / 4096)


def test_recover_never_lets_the_healthy_joints_go_limp(bus):
    arm = arm_on(bus)
    torque_log = []
    orig = bus.servos[11].write

    def spy(addr, data, _orig=orig):
        if addr == P.TORQUE_ENABLE.addr:
            torque_log.append(data[0])
        return _orig(addr, data)

    bus.servos[11].write = spy  # servo 11 stays healthy
    bus.overload(13)
    with pytest.raises(DynamixelFault):
        arm.read()
    arm.recover()
    assert torque_log == [] and bus.servos[11].torque  # never switched off during the recovery
    assert bus.servos[13].torque
    arm.close()
