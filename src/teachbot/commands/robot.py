"""``teachbot robot``: run the fake REST arm, or look at an arm's API.

    teachbot robot serve-fake [--host 127.0.0.1] [--port 8765] [--token T] [--real]
                              [--latency 0.2] [--drop-rate 0.1] [--error-rate 0.1] [--malformed-rate 0.1]
                              [--stuck] [--overcurrent 5.0]
    teachbot robot state http://127.0.0.1:8765 [--token T]

``serve-fake`` serves the MuJoCo arm (``--real``: the perturbed dynamics of ``arm-reach-real``)
with the API of :mod:`teachbot.robots.arm.server.fake`. It binds 127.0.0.1 unless told otherwise
and refuses any other address without ``--token``; requests from a browser page (an ``Origin``
header) are refused unless ``--allow-origin`` names that origin. Faults given here are active from the start;
``POST /admin/faults`` changes them at run time. ``--port 0`` picks a free port; the first line
printed is always ``fake arm: serving on <url>``.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any


def robot_errors(fn: Any) -> Any:
    """CLI wrapper: a RobotError/SafetyError is printed as one clear line, exit code 1."""

    def wrapped(args: argparse.Namespace) -> int:
        from teachbot.robots.base import RobotError
        from teachbot.safety import SafetyError

        try:
            return int(fn(args))
        except (RobotError, SafetyError) as e:
            print(f"teachbot {args.command}: robot error: {type(e).__name__}: {e}", file=sys.stderr)
            return 1

    return wrapped


def cmd_serve_fake(args: argparse.Namespace) -> int:
    import uvicorn

    from teachbot.errors import UsageError
    from teachbot.robots.arm.server.app import bind_socket, check_bind, create_app
    from teachbot.robots.arm.server.fake import make_fake_arm

    try:
        check_bind(args.host, args.token)
    except ValueError as e:
        raise UsageError(str(e)) from None
    arm = make_fake_arm(real=args.real, realtime=args.realtime)
    try:
        arm.set_faults(
            latency_s=args.latency,
            drop_rate=args.drop_rate,
            error_rate=args.error_rate,
            malformed_rate=args.malformed_rate,
            stuck=args.stuck,
            overcurrent=args.overcurrent,
            seed=args.fault_seed,
        )
    except ValueError as e:  # e.g. --drop-rate 2: the same validation as POST /admin/faults
        arm.shutdown()
        raise UsageError(str(e)) from None
    sock = bind_socket(args.host, args.port)
    host, port = sock.getsockname()[:2]
    shown = f"[{host}]" if ":" in host else host
    print(
        f"fake arm: serving on http://{shown}:{port}" + (" (token required)" if args.token else ""),
        flush=True,
    )
    cfg = uvicorn.Config(
        create_app(arm, args.token, tuple(args.allow_origin or ())),
        log_level=args.log_level,
        lifespan="off",
        timeout_graceful_shutdown=1,
    )
    try:
        uvicorn.Server(cfg).run(sockets=[sock])
    finally:
        arm.shutdown()
        sock.close()
    return 0


@robot_errors
def cmd_state(args: argparse.Namespace) -> int:
    from teachbot.robots.arm.rest import RestArm

    # reading is not commanding: no control lease, so the state of an arm that another client
    # drives (a deploy, the panel) can be looked at
    arm = RestArm(args.url, token=args.token, lease=False)
    with arm:
        state = arm.read()
        status = arm.status()
    json.dump(
        {
            "positions": state.positions.tolist(),
            "velocities": state.velocities.tolist(),
            "currents": None if state.efforts is None else state.efforts.tolist(),
            "moving": status.get("moving"),
            "error": status.get("error"),
        },
        sys.stdout,
        indent=2,
    )
    print()
    return 0


def add_parser(sub: Any) -> None:
    group = sub.add_parser(
        "robot",
        help="run the fake REST arm server; read an arm's state",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    commands = group.add_subparsers(dest="robot_command", required=True, metavar="ROBOT_COMMAND")
    parser = commands.add_parser("serve-fake", help="serve the simulated arm over REST, with optional faults")
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (non-loopback needs --token)")
    parser.add_argument("--port", type=int, default=8765, help="port (0: a free one)")
    parser.add_argument("--token", help="require 'Authorization: Bearer TOKEN' on every call")
    parser.add_argument("--real", action="store_true", help="perturbed 'real' dynamics (arm-reach-real's)")
    parser.add_argument(
        "--realtime", action="store_true", help="motions take wall-clock time (50 ms per control period)"
    )
    parser.add_argument("--latency", type=float, default=0.0, help="seconds added to every call")
    parser.add_argument("--drop-rate", type=float, default=0.0, help="fraction of replies cut off mid-way")
    parser.add_argument("--error-rate", type=float, default=0.0, help="fraction of calls answered HTTP 500")
    parser.add_argument(
        "--malformed-rate", type=float, default=0.0, help="fraction of replies with broken JSON"
    )
    parser.add_argument("--stuck", action="store_true", help="motions never finish")
    parser.add_argument("--overcurrent", type=float, default=0.0, help="amps added to every current reading")
    parser.add_argument("--fault-seed", type=int, default=0, help="seed of the random faults")
    parser.add_argument(
        "--allow-origin",
        action="append",
        metavar="ORIGIN",
        help="a browser origin (e.g. http://127.0.0.1:3000) allowed to call the API; default none",
    )
    parser.add_argument(
        "--log-level", default="warning", help="server log level (debug, info, warning, error)"
    )
    parser.set_defaults(func=cmd_serve_fake)
    parser = commands.add_parser("state", help="print an arm's joint angles, currents and status")
    parser.add_argument("url", help="the arm API's URL, e.g. http://127.0.0.1:8765")
    parser.add_argument("--token", help="bearer token of the arm API")
    parser.set_defaults(func=cmd_state)
    from teachbot.commands.dynamixel import add_serve_parser  # the real arm

    add_serve_parser(commands)
