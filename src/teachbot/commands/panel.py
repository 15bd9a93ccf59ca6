"""``teachbot panel``: a control panel in the browser -- watch, stop, drive, record, teach, annotate.

    teachbot panel                                   # the simulated arm (an in-process fake arm server)
    teachbot panel --robot http://127.0.0.1:8765     # a REST arm: teachbot robot serve-fake, a real arm's server
    teachbot panel --robot serial:/dev/ttyACM0       # the Arduino rover
    teachbot panel --robot rover-sim                 # the simulated rover behind the serial protocol

It prints one URL (``http://127.0.0.1:PORT/?key=...``); open it in a browser on this machine. The
key is made fresh at each launch and checked on every request and WebSocket; the page refuses
other sites' requests (Origin / Host / Sec-Fetch-Site checks) and serves files only from
``--out`` (and ``--open`` folders). Everything the page writes goes to ``--out``: recorded datasets
(``OUT/<dataset>/``, the files ``teachbot record`` writes; ``OUT/<dataset>/goal.png``), teach/train
runs and policy runs (``OUT/runs/``) and annotation files (``OUT/annotations/``, the files of
``teachbot annotate``).

The Stop button is a software stop: it asks the robot's controller to halt. It is not a hardware
emergency stop; keep the robot's own power switch or e-stop within reach.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from teachbot.commands.robot import robot_errors


def open_link(spec: str, token: str | None, messages: Any) -> tuple[Any, dict[str, Any], list[Any]]:
    """(link, how a child process reaches the robot, things to close) for ``--robot SPEC``."""
    from teachbot.errors import UsageError
    from teachbot.panel.robot import ArmLink, RoverLink

    closers: list[Any] = []
    if spec == "sim":  # the simulated arm behind the real HTTP API, in this process
        import secrets

        from teachbot.robots.arm.server.app import ServerThread, create_app
        from teachbot.robots.arm.server.fake import make_fake_arm

        arm = make_fake_arm(realtime=True)
        tok = secrets.token_urlsafe(24)
        srv = ServerThread(create_app(arm, tok)).__enter__()
        closers += [lambda: srv.__exit__(None, None, None), arm.shutdown]
        return ArmLink(srv.url, tok, messages), {"spec": "sim", "url": srv.url, "token": tok}, closers
    if spec == "rover-sim":
        from teachbot.robots.rover.fake import FakeRover
        from teachbot.robots.rover.serial import SerialRover

        fake = FakeRover(realtime=True)
        port = fake.start()
        closers.append(fake.close)
        return RoverLink(SerialRover(port), "simulated rover", messages), {"spec": "rover-sim"}, closers
    if spec.startswith("serial:"):
        from teachbot.robots.rover.serial import SerialRover

        return RoverLink(SerialRover(spec.removeprefix("serial:")), spec, messages), {"spec": spec}, closers
    url = spec.removeprefix("rest:")
    if not url.startswith(("http://", "https://")):
        raise UsageError(
            f"--robot {spec!r}: sim, rover-sim, a REST arm URL (http://HOST:PORT) or serial:PORT"
        )
    return ArmLink(url, token, messages), {"spec": spec, "url": url, "token": token}, closers


def _size(text: str) -> tuple[int, int]:
    from teachbot.errors import UsageError

    w, _, h = text.lower().partition("x")
    if not (w.isdigit() and h.isdigit() and 8 <= int(w) <= 640 and 8 <= int(h) <= 480):
        raise UsageError(f"--camera-size {text!r}: WxH from 8x8 to 640x480, e.g. 320x240")
    return int(w), int(h)


@robot_errors
def cmd_panel(args: argparse.Namespace) -> int:
    import uvicorn

    from teachbot.errors import UsageError
    from teachbot.extras import require
    from teachbot.panel.app import Panel, create_app
    from teachbot.panel.camera import HttpJpegSource, PanelCamera
    from teachbot.panel.robot import Messages
    from teachbot.panel.security import make_secret
    from teachbot.robots.arm.server.app import LOOPBACK, bind_socket

    require("fastapi", "teachbot panel")
    require("websockets", "teachbot panel (the page's live connection)")
    if args.host not in LOOPBACK:
        print(
            f"teachbot panel: warning: listening on {args.host}: anyone who can reach it and has the URL "
            "can move the robot, and plain HTTP shows the key to the network",
            file=sys.stderr,
        )
    _size(args.camera_size)
    if not 0.5 <= args.fps <= 30:
        raise UsageError(f"--fps {args.fps}: from 0.5 to 30")
    if not 1 <= args.hz <= 60:
        raise UsageError(f"--hz {args.hz}: from 1 to 60")
    for d in args.open or []:
        if not Path(d).is_dir():
            raise UsageError(f"--open {d}: not a folder")
    messages = Messages()
    link, spec, closers = open_link(args.robot, args.token, messages)
    camera = None
    try:
        link.connect()
        if args.camera == "robot":
            if spec.get("url"):
                w, h = _size(args.camera_size)
                camera = PanelCamera(HttpJpegSource(spec["url"], spec.get("token"), w, h), fps=args.fps)
        elif args.camera != "none":
            from teachbot.commands.record import open_source

            camera = PanelCamera(source=open_source(args.camera), fps=args.fps)
        spec["camera"] = args.camera
        if camera is not None:
            camera.start()
        link.start()
        secret = make_secret()
        try:
            sock = bind_socket(args.host, args.port)
        except OSError as e:
            raise UsageError(
                f"cannot listen on {args.host}:{args.port}: {e.strerror} (--port 0 picks a free port)"
            ) from None
        host, port = sock.getsockname()[:2]
        panel = Panel(link, camera, Path(args.out), spec, tuple(Path(d) for d in args.open or ()), args.hz)
        app = create_app(panel, secret, host, port)
        shown = f"[{host}]" if ":" in host else host
        print(f"teachbot panel: open http://{shown}:{port}/?key={secret}", flush=True)
        print(f"  robot: {args.robot}   folder: {Path(args.out).resolve()}   (Ctrl-C ends)", flush=True)
        cfg = uvicorn.Config(
            app,
            log_level=args.log_level,
            lifespan="off",
            timeout_graceful_shutdown=1,
            ws_ping_interval=5,
            ws_ping_timeout=5,
        )
        try:
            uvicorn.Server(cfg).run(sockets=[sock])
        finally:
            panel.close()
            sock.close()
    finally:
        try:
            link.stop("shutdown")
        except Exception:  # noqa: BLE001 - shutting down; the robot may already be gone
            pass
        link.close()
        if camera is not None:
            camera.close()
        for c in reversed(closers):
            c()
        time.sleep(0.05)
    return 0


def add_parser(sub: Any) -> None:
    s = sub.add_parser(
        "panel",
        help="a control panel in the browser: watch, stop, drive, record demos, teach, annotate",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    s.add_argument(
        "--robot",
        default="sim",
        help="sim (default: the simulated arm), a REST arm URL, serial:PORT (the rover) or rover-sim",
    )
    s.add_argument("--token", help="bearer token of the REST arm's API")
    s.add_argument("--port", type=int, default=8770, help="port of the page (0: a free one)")
    s.add_argument("--host", default="127.0.0.1", help="address to listen on (default: this machine only)")
    s.add_argument("--out", default="runs/panel", help="folder for datasets, runs and annotation files")
    s.add_argument(
        "--open", action="append", metavar="DIR", help="another folder whose runs the page may show"
    )
    s.add_argument(
        "--camera",
        default="robot",
        help="'robot' (the arm server's /camera.jpg, default), a device index, video file, stream URL, or 'none'",
    )
    s.add_argument("--fps", type=float, default=5.0, help="camera frames per second on the page")
    s.add_argument(
        "--camera-size", default="320x240", help="WxH of the arm server's camera frames (at most 640x480)"
    )
    s.add_argument("--hz", type=float, default=10.0, help="recording rate of demonstrations")
    s.add_argument("--log-level", default="warning", help="server log level (debug, info, warning, error)")
    s.set_defaults(func=cmd_panel)
