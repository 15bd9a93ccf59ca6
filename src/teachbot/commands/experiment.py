"""``teachbot experiment NAME``: a registered experiment over seeds (on Ray), one report."""

from __future__ import annotations

import argparse
from typing import Any

from teachbot.commands.common import default_out
from teachbot.errors import UsageError


def cmd_experiment(args: argparse.Namespace) -> int:
    from teachbot.config import split_overrides
    from teachbot.registry import get

    exp = get("experiment", args.name)
    if args.seeds is not None and args.seeds < 1 or args.workers < 1:
        raise UsageError(f"--seeds {args.seeds} / --workers {args.workers}: must be >= 1")
    if args.first_seed < 0:
        raise UsageError(f"--first-seed {args.first_seed}: must be >= 0")
    seeds = args.seeds if args.seeds is not None else getattr(exp.factory, "default_seeds", 4)
    # --resume without --out continues the default folder itself, not a new numbered one
    out = args.out or default_out(f"runs/experiments/{args.name}", args.force or args.resume)
    try:
        path = _run(args, seeds, out, split_overrides)
    except Exception as e:  # a seed failed on a Ray worker: its cause in one line, exit 1
        if type(e).__module__.split(".")[0] != "ray":
            raise
        import sys

        from teachbot.sweep import one_line_cause

        print(
            f"teachbot experiment: error: a seed failed: {one_line_cause(str(e))} (finished seeds are kept in {out}; --resume continues)",
            file=sys.stderr,
        )
        return 1
    print(f"report: {path}")
    return 0


def _run(args: argparse.Namespace, seeds: int, out: Any, split_overrides: Any) -> Any:
    from teachbot.experiments.runner import run_experiment

    return run_experiment(  # checks the options, then ``out`` (an earlier run's seeds), then runs
        args.name,
        seeds,
        args.workers,
        out,
        quick=args.quick,
        address=args.address,
        options=split_overrides(args.set or []),
        force=args.force,
        first_seed=args.first_seed,
        resume=args.resume,
    )


def add_parser(sub: Any) -> None:
    parser = sub.add_parser(
        "experiment", help="run a registered experiment over seeds on Ray; write one report"
    )
    parser.add_argument("name", help="experiment name (see teachbot list)")
    parser.add_argument("--seeds", type=int, help="number of seeds (default: the experiment's)")
    parser.add_argument(
        "--first-seed",
        type=int,
        default=0,
        metavar="S",
        help="run seeds S..S+N-1 (fresh seeds for a replication)",
    )
    parser.add_argument("--workers", type=int, default=2, help="parallel Ray workers (1: run in-process)")
    parser.add_argument("--address", help="address of an existing Ray cluster (default: start a local one)")
    parser.add_argument("--out", help="output directory (default runs/experiments/<name>)")
    parser.add_argument("--quick", action="store_true", help="small budget (smoke test)")
    parser.add_argument(
        "--force", action="store_true", help="replace an earlier run of the experiment in --out"
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue an interrupted run in --out: keep its finished seeds, run the rest (same options)",
    )
    parser.add_argument("--set", action="append", metavar="KEY=VALUE", help="experiment option")
    parser.set_defaults(func=cmd_experiment)
