"""``teachbot robot serve-dynamixel``: the real OpenMANIPULATOR-X behind the fake server's REST API.

    teachbot robot serve-dynamixel --port /dev/ttyUSB0 [--baud 1000000] [--ids 11,12,13,14]
                                   [--calibration FILE] [--token T] [--host 127.0.0.1] [--http-port 8765]
                                   [--on-fault hold|torque-off] [--watchdog 1.0] [--watchdog-action hold]
    teachbot robot serve-dynamixel --fake-bus      # no hardware: a fake XM430 bus on a pty (MuJoCo arm)

Any REST client of the fake arm (``rest-arm``, ``arm-reach-rest``, ``teachbot deploy``) drives the
real arm unchanged. The first line printed is ``dynamixel arm: serving on <url>``. See
docs/hardware/openmanipulator-x.md for wiring, calibration and the first-run checklist.
"""

from __future__ import annotations

import argparse
import signal
import sys
from typing import Any


def _ids(text: str) -> tuple[int, ...]:
    try:
        ids = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--ids {text!r}: comma-separated integers, e.g. 11,12,13,14"
        ) from None
    return ids


def cmd_serve_dynamixel(args: argparse.Namespace) -> int:
    import uvicorn

    from teachbot.errors import UsageError
    from teachbot.robots.arm.dynamixel.calibration import CalibrationError, load_calibration
    from teachbot.robots.arm.dynamixel.server import ClientWatchdog, build, real_arm_app
    from teachbot.robots.arm.server.app import bind_socket, check_bind
    from teachbot.robots.base import RobotError

    try:
        check_bind(args.host, args.token)
        cal = load_calibration(args.calibration, ids=args.ids)
    except (ValueError, CalibrationError) as e:
        raise UsageError(str(e)) from None
    bus = None
    port = args.port
    if args.fake_bus:
        from teachbot.robots.arm.dynamixel.fake_bus import FakeDynamixelBus
        from teachbot.robots.arm.sim import SimArm

        bus = FakeDynamixelBus(cal.ids, mounting=cal, sim=SimArm())
        port = bus.start()
        print(f"fake dynamixel bus on {port}", flush=True)
        # a Python thread in this busy process answers, not a servo: allow it time on a loaded machine
        args.latency_timer, args.retries = max(args.latency_timer, 250.0), max(args.retries, 2)
    elif not port:
        raise UsageError("serve-dynamixel needs --port DEVICE (e.g. /dev/ttyUSB0) or --fake-bus")
    try:
        arm = build(
            port,
            args.baud,
            cal,
            on_fault=args.on_fault,
            realtime=True,
            retries=args.retries,
            latency_timer_ms=args.latency_timer,
        )
    except (RobotError, ValueError) as e:
        if bus is not None:
            bus.close()
        raise UsageError(str(e)) from None
    watchdog = ClientWatchdog(arm, args.watchdog, args.watchdog_action) if args.watchdog > 0 else None
    sock = bind_socket(args.host, args.http_port)
    host, hport = sock.getsockname()[:2]
    shown = f"[{host}]" if ":" in host else host
    print(
        f"dynamixel arm: serving on http://{shown}:{hport}" + (" (token required)" if args.token else ""),
        flush=True,
    )
    print(f"  servos {list(cal.ids)} on {port} at {args.baud} baud; calibration {cal.source}", flush=True)
    cfg = uvicorn.Config(
        real_arm_app(arm, args.token, watchdog),
        log_level=args.log_level,
        lifespan="off",
        timeout_graceful_shutdown=1,
    )

    def _term(*_: object) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _term)
    try:
        uvicorn.Server(cfg).run(sockets=[sock])
    except KeyboardInterrupt:
        pass
    finally:
        if watchdog is not None:
            watchdog.close()
        arm.stop()  # hold where it is; torque stays on (a limp arm would fall)
        arm.shutdown()
        arm.backend.close()
        sock.close()
        if bus is not None:
            bus.close()
        print("dynamixel arm: stopped (holding position, torque on)", file=sys.stderr)
    return 0


def add_serve_parser(commands: Any) -> None:
    """Adds ``serve-dynamixel`` to ``teachbot robot``'s subcommands."""
    parser = commands.add_parser(
        "serve-dynamixel",
        help="serve the real OpenMANIPULATOR-X (XM430 servos, Protocol 2.0) over the REST API",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--port", default="", help="serial device of the U2D2 / OpenCR, e.g. /dev/ttyUSB0")
    parser.add_argument("--baud", type=int, default=1_000_000, help="bus baud rate (the servos' setting)")
    parser.add_argument(
        "--ids", type=_ids, default=None, help="servo IDs, joint 1..4 (default: the calibration's)"
    )
    parser.add_argument("--calibration", default=None, help="calibration JSON (default: the packaged one)")
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (non-loopback needs --token)")
    parser.add_argument("--http-port", type=int, default=8765, help="HTTP port (0: a free one)")
    parser.add_argument("--token", help="require 'Authorization: Bearer TOKEN' on every call")
    parser.add_argument(
        "--on-fault", choices=("hold", "torque-off"), default="hold", help="safe stop on a bus fault"
    )
    parser.add_argument(
        "--watchdog", type=float, default=1.0, help="seconds without a request -> stop (0: off)"
    )
    parser.add_argument(
        "--watchdog-action",
        choices=("hold", "torque-off"),
        default="hold",
        help="what the watchdog does: hold position, or switch the torque off",
    )
    parser.add_argument(
        "--retries", type=int, default=1, help="re-reads of a packet lost or corrupt, then fault"
    )
    parser.add_argument(
        "--fake-bus", action="store_true", help="no hardware: fake XM430 bus on a pty (MuJoCo arm)"
    )
    parser.add_argument(
        "--latency-timer", type=float, default=16.0, help="ms; the SDK waits 2x this + 2 ms for a reply"
    )
    parser.add_argument(
        "--log-level", default="warning", help="server log level (debug, info, warning, error)"
    )
    parser.set_defaults(func=cmd_serve_dynamixel)


def add_parser(sub: Any) -> None:
    """No top-level command: ``serve-dynamixel`` lives under ``teachbot robot`` (commands/robot.py
    calls :func:`add_serve_parser`)."""
