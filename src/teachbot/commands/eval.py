"""``teachbot eval RUN``: evaluate a run's checkpoint (on its env, another env or a robot); print
the figures as JSON and save them (and optional videos) in the run directory."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from teachbot.errors import UsageError


def cmd_eval(args: argparse.Namespace) -> int:
    from teachbot.evaluate import evaluate_run

    if args.episodes < 1:
        raise UsageError(f"--episodes {args.episodes}: must be >= 1")

    if args.video < 0:
        raise UsageError(f"--video {args.video}: must be >= 0")
    if args.video > args.episodes:  # it renders the first N of the evaluation episodes
        raise UsageError(
            f"--video {args.video}: more than the {args.episodes} evaluation episode(s); "
            f"at most --episodes (add --episodes {args.video} for that many videos)"
        )
    env_overrides = check_eval_args(args)  # before any env is built or file written
    res = evaluate_run(
        args.run,
        episodes=args.episodes,
        env=args.env,
        seed=args.seed,
        env_overrides=env_overrides,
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
    if args.video > 0 and not res["interrupted"]:  # the run's report shows the new videos
        from teachbot.report import write_run_report

        res["outputs"].append(str(write_run_report(args.run)))
    print("wrote:\n  " + "\n  ".join(res["outputs"]), file=sys.stderr)  # stdout stays pure JSON
    return 130 if res["interrupted"] else 0


def check_eval_args(args: argparse.Namespace) -> dict[str, str]:
    """The run can be evaluated as asked (or UsageError naming what is wrong): ``--set`` pairs,
    a config.json that still matches its checkpoint, ``--env`` with the run's spaces."""
    from teachbot.config import split_overrides
    from teachbot.io import load_torch
    from teachbot.rundir import read_config

    pairs = split_overrides(args.set or [])
    cfg = read_config(args.run)
    ck = Path(args.run) / "checkpoints" / "last.pt"
    if ck.is_file():
        meta = load_torch(ck).get("meta", {})
        for key in ("env", "agent"):
            if key in meta and meta[key] != cfg[key]:
                raise UsageError(
                    f"{args.run}: config.json names {key} {cfg[key]!r} but its checkpoint was trained with "
                    f"{meta[key]!r} (config.json edited?); restore it or train again"
                )
    if args.env and args.env != cfg["env"] and args.robot is None:
        from teachbot.registry import make_env

        spaces = []
        for name, kw in ((cfg["env"], cfg["env_kwargs"]), (args.env, {})):
            e = make_env(name, **kw)
            spaces.append((e.observation_space, e.action_space))
            e.close()
        if spaces[0] != spaces[1]:
            raise UsageError(
                f"--env {args.env}: its spaces (observation {_shape(spaces[1][0])}, action "
                f"{_shape(spaces[1][1])}) differ from the run's env {cfg['env']!r} (observation "
                f"{_shape(spaces[0][0])}, action {_shape(spaces[0][1])}): the policy cannot act there"
            )
    return pairs


def _shape(space: Any) -> Any:
    sub = getattr(space, "spaces", None)
    if isinstance(sub, dict):
        return {k: _shape(v) for k, v in sub.items()}
    return getattr(space, "shape", space)


def add_parser(sub: Any) -> None:
    parser = sub.add_parser("eval", help="evaluate a run's checkpoint; print and save figures")
    parser.add_argument("run", help="run directory")
    parser.add_argument(
        "--episodes", type=int, default=20, help="evaluation episodes, without exploration noise"
    )
    parser.add_argument("--env", help="evaluate on another env (same spaces), e.g. the perturbed 'real' arm")
    parser.add_argument("--seed", type=int, default=12345, help="seed of the evaluation episodes")
    parser.add_argument("--set", action="append", metavar="KEY=VALUE", help="env kwarg override")
    parser.add_argument(
        "--robot",
        metavar="SPEC",
        help="evaluate on this robot (a robot spec: sim-real, rest:URL, fake, serial:PORT, ...)",
    )
    parser.add_argument(
        "--video",
        type=int,
        default=0,
        metavar="N",
        help="also render the first N evaluation episodes to H.264 mp4 + filmstrip PNG in RUN/videos",
    )
    parser.set_defaults(func=cmd_eval)
