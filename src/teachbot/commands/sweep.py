"""``teachbot sweep``: config ranges of one env/agent pair on Ray Tune, one report (see teachbot.sweep).

    teachbot sweep --env point-reach --agent ddpg --steps 2000 \\
        --param agent.actor_lr=loguniform:1e-4:3e-3 --param batch_size=64,256 --samples 4 --seeds 2
"""

from __future__ import annotations

import argparse
from typing import Any


def cmd_sweep(args: argparse.Namespace) -> int:
    from teachbot.commands.common import default_out
    from teachbot.config import split_overrides
    from teachbot.errors import UsageError
    from teachbot.sweep import SweepError, run_sweep

    if not args.param:
        raise UsageError("sweep needs at least one --param KEY=SPEC")
    if min(args.samples, args.seeds, args.workers) < 1:
        raise UsageError(f"--samples {args.samples} / --seeds {args.seeds} / --workers {args.workers}: >= 1")
    base: dict[str, Any] = dict(split_overrides(args.set or []))
    if args.steps is not None:
        base["steps"] = args.steps
    out = args.out or default_out(f"runs/sweeps/{args.env}-{args.agent}")
    try:
        path = run_sweep(
            args.env, args.agent, args.param, out, base, args.samples, args.seeds, args.metric,
            args.mode, args.workers, args.address, args.search,
        )  # fmt: skip
    except SweepError as e:
        raise UsageError(str(e)) from e
    from teachbot.sweep import failed_trials

    failed, total, cause = failed_trials(path.parent)
    print(
        f"wrote: {path} ({path.parent / 'sweep.json'}, {path.parent / 'plots'}, trial runs in {path.parent / 'trials'})"
    )
    if failed:
        import sys

        print(f"teachbot sweep: error: {failed} of {total} trials failed; first: {cause}", file=sys.stderr)
        return 1
    return 0


def add_parser(sub: Any) -> None:
    parser = sub.add_parser(
        "sweep",
        help="train over config ranges on Ray Tune (grid, random or Optuna); one report",
        description="Ranges: --param KEY=v1,v2 (grid) or KEY=loguniform:LO:HI, uniform:LO:HI, "
        "randint:LO:HI, choice:a,b (sampled --samples times). KEYs as for train --set "
        "(teachbot config show trainer|AGENT|ENV). "
        "Example: teachbot sweep --env point-reach --agent ddpg --param agent.actor_lr=1e-4,1e-3",
    )
    parser.add_argument("--env", required=True, help="env name or gymnasium id")
    parser.add_argument("--agent", required=True, help="agent name")
    parser.add_argument("--param", action="append", metavar="KEY=SPEC", help="a range (repeatable)")
    parser.add_argument("--set", action="append", metavar="KEY=VALUE", help="a fixed setting of every trial")
    parser.add_argument("--steps", type=int, help="env steps per trial")
    parser.add_argument("--samples", type=int, default=1, help="draws of the sampled ranges (default 1)")
    parser.add_argument("--seeds", type=int, default=1, help="seeds 0..N-1 of every configuration")
    parser.add_argument("--metric", default="success_rate", help="final-evaluation figure to rank by")
    parser.add_argument(
        "--mode", default="max", choices=("max", "min"), help="rank by the highest or the lowest metric"
    )
    parser.add_argument(
        "--search",
        default="random",
        choices=("random", "optuna"),
        help="how sampled ranges are drawn: random, or Optuna's TPE ([optuna] extra)",
    )
    parser.add_argument("--workers", type=int, default=2, help="trials in parallel (local Ray)")
    parser.add_argument("--address", help="Ray cluster address (default: a private local instance)")
    parser.add_argument("--out", help="output folder (default runs/sweeps/<env>-<agent>, numbered)")
    parser.set_defaults(func=cmd_sweep)
