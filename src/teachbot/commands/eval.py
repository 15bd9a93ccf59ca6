"""``teachbot eval RUN``: evaluate a run's checkpoint (on its env, another env or a robot); print
the figures as JSON and save them (and optional videos) in the run directory."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from teachbot.errors import UsageError


def cmd_eval(args: argparse.Namespace) -> int:
    from teachbot.evaluate import evaluate_run

    if args.episodes < 1:
        raise UsageError(f"--episodes {args.episodes}: must be >= 1")

    if args.video < 0:
        raise UsageError(f"--video {args.video}: must be >= 0")
    res = evaluate_run(
        args.run,
        episodes=args.episodes,
        env=args.env,
        seed=args.seed,
        env_overrides=dict(s.split("=", 1) for s in (args.set or [])),
        video=args.video,
        robot=args.robot,
    )
    print(json.dumps({k: v for k, v in res.items() if not isinstance(v, list)}, indent=2))
    if res["interrupted"]:
        print(
            f"interrupted by {res['interrupted']} after {res['episodes_done']} of {res['episodes']} "
            "episodes: the files below hold those episodes only",
            file=sys.stderr,
        )
    print("wrote:\n  " + "\n  ".join(res["outputs"]), file=sys.stderr)  # stdout stays pure JSON
    return 130 if res["interrupted"] else 0


def add_parser(sub: Any) -> None:
    s = sub.add_parser("eval", help="evaluate a run's checkpoint; print and save figures")
    s.add_argument("run", help="run directory")
    s.add_argument("--episodes", type=int, default=20)
    s.add_argument("--env", help="evaluate on another env (same spaces), e.g. the perturbed 'real' arm")
    s.add_argument("--seed", type=int, default=12345, help="seed of the evaluation episodes")
    s.add_argument("--set", action="append", metavar="KEY=VALUE", help="env kwarg override")
    s.add_argument(
        "--robot",
        metavar="SPEC",
        help="evaluate on this robot (a robot spec: sim-real, rest:URL, fake, serial:PORT, ...)",
    )
    s.add_argument(
        "--video",
        type=int,
        default=0,
        metavar="N",
        help="also render the first N evaluation episodes to H.264 mp4 + filmstrip PNG in RUN/videos",
    )
    s.set_defaults(func=cmd_eval)
