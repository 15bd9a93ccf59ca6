"""``teachbot rover``: the serial rover of human-in-the-loop learning (Oriyama et al. 2025, §3), without
(or with) hardware.

    teachbot rover serve-fake [--moving-obstacle] [--realtime]   # prints /dev/pts/N, serves until Ctrl-C
    teachbot rover ping /dev/pts/N                               # hello + one reading
    teachbot rover serve-firmware                                # the C++ firmware's protocol on a pty (g++)
    teachbot train --env arena --agent hitl --set env.robot=serial:/dev/pts/N

The fake runs the ``sim-rover`` arena behind the line protocol of ``teachbot.robots.rover.serial``
on a pseudo-terminal, so the whole method runs against a serial port exactly as with the robot.
"""

from __future__ import annotations

import argparse
import signal
import sys


def cmd_serve_fake(args: argparse.Namespace) -> int:
    from teachbot.robots.rover.fake import FakeRover
    from teachbot.robots.rover.sim import SimRover

    sim = SimRover(
        width_cm=args.width,
        height_cm=args.height,
        sensor_noise=not args.no_sensor_noise,
        motion_noise=args.motion_noise,
        moving_obstacle=args.moving_obstacle,
    )

    def _term(*_: object) -> None:
        raise KeyboardInterrupt

    # before the port is printed: a caller that read the port and sends SIGTERM gets a clean stop
    signal.signal(signal.SIGTERM, _term)
    fake = FakeRover(sim, realtime=args.realtime)
    try:
        port = fake.start()
        print(f"fake rover serving on {port}", flush=True)
        print(f"  try: teachbot rover ping {port}", flush=True)
        print(f"  or:  teachbot train --env arena --agent hitl --set env.robot=serial:{port}", flush=True)
        fake.serve_forever()
    except KeyboardInterrupt:
        print("fake rover stopped", file=sys.stderr)
    finally:
        fake.close()
    return 0


def cmd_serve_firmware(args: argparse.Namespace) -> int:
    """Compile firmware/rover/protocol.cpp + host/host_main.cpp with g++ and serve it on a pty."""
    import os
    import shutil
    import subprocess
    import tempfile
    import tty
    from pathlib import Path

    from teachbot.errors import UsageError

    firmware_dir = Path(__file__).resolve().parents[3] / "firmware" / "rover"
    gxx = shutil.which("g++")
    if not (firmware_dir / "protocol.cpp").is_file():
        raise UsageError(f"no firmware sources at {firmware_dir} (serve-firmware needs a source checkout)")
    if gxx is None:
        raise UsageError("serve-firmware needs a C++ compiler: g++ not found on PATH")
    exe = Path(tempfile.mkdtemp(prefix="teachbot-fw-")) / "rover_host"
    src = [str(firmware_dir / "protocol.cpp"), str(firmware_dir / "host" / "host_main.cpp")]
    r = subprocess.run([gxx, "-std=c++11", "-O1", "-o", str(exe), *src], capture_output=True, text=True)
    if r.returncode:
        raise UsageError(f"g++ failed: {r.stderr[-500:]}")
    master, slave = os.openpty()
    tty.setraw(slave)
    tty.setraw(master)
    argv = [str(exe), "--time-scale", str(args.time_scale)]
    proc = subprocess.Popen(argv, stdin=master, stdout=master, stderr=subprocess.DEVNULL)
    print(f"rover firmware (C++, protocol v2) serving on {os.ttyname(slave)}", flush=True)
    print(f"  try: teachbot rover ping {os.ttyname(slave)}", flush=True)

    def _term(*_: object) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _term)
    try:
        proc.wait()
    except KeyboardInterrupt:
        print("rover firmware stopped", file=sys.stderr)
    finally:
        proc.terminate()
        proc.wait(5)
        os.close(master)
        os.close(slave)
    return 0


def cmd_ping(args: argparse.Namespace) -> int:
    from teachbot.errors import UsageError
    from teachbot.robots.base import RobotError
    from teachbot.robots.rover.serial import SerialRover

    rover = SerialRover(args.port, baudrate=args.baud, timeout_s=args.timeout)
    try:
        with rover:
            state = rover.read()
    except RobotError as e:
        raise UsageError(str(e)) from None
    print(f"{args.port}: rover protocol, capabilities {sorted(rover.caps)}")
    print(
        "  ultrasonic [cm] front/rear/right/left: "
        + " ".join(f"{v:.1f}" for v in state.sensors["ultrasonic"])
    )
    if "pose" in state.sensors:
        print("  pose x, y [cm], heading [rad]: " + " ".join(f"{v:.3f}" for v in state.sensors["pose"]))
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    group = subparsers.add_parser(
        "rover",
        help="serial rover: run the fake robot on a pty, ping a port",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = group.add_subparsers(dest="rover_command", required=True, metavar="ACTION")
    fake = sub.add_parser(
        "serve-fake", help="serve the arena sim behind the serial protocol on a pseudo-terminal"
    )
    fake.add_argument("--moving-obstacle", action="store_true", help="obstacle robot back and forth (Exp. D)")
    fake.add_argument("--realtime", action="store_true", help="take a drive's duration like the real robot")
    fake.add_argument("--no-sensor-noise", action="store_true", help="exact ultrasonic readings")
    fake.add_argument("--motion-noise", type=float, default=0.03, help="track slip (relative std)")
    fake.add_argument("--width", type=float, default=150.0, help="arena width [cm]")
    fake.add_argument("--height", type=float, default=150.0, help="arena height [cm]")
    fake.set_defaults(func=cmd_serve_fake)
    firmware = sub.add_parser(
        "serve-firmware", help="compile the C++ firmware protocol (g++) and serve it on a pty"
    )
    firmware.add_argument(
        "--time-scale", type=float, default=1.0, help="the firmware clock runs this much faster"
    )
    firmware.set_defaults(func=cmd_serve_firmware)
    ping = sub.add_parser("ping", help="say hello to a rover on PORT and print one reading")
    ping.add_argument("port", help="serial port, e.g. /dev/ttyACM0 or a pty of the fake")
    ping.add_argument("--baud", type=int, default=115200, help="serial baud rate")
    ping.add_argument("--timeout", type=float, default=0.5, help="seconds per try")
    ping.set_defaults(func=cmd_ping)
