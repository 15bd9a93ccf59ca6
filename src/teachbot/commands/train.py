"""``teachbot train``: train an agent on an env into a run directory (``--resume`` continues one;
``--seeds N`` trains N seeds in one process, :mod:`teachbot.train_vec`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from teachbot.commands.common import default_out, overrides, run_pair_from_config
from teachbot.errors import UsageError


def cmd_train(args: argparse.Namespace) -> int:
    from teachbot.train import Trainer

    if getattr(args, "seeds", None) is not None:  # N seeds in one process
        return cmd_train_seeds(args, overrides(args))

    if args.resume:
        ignored = [
            f"--{k}" for k in ("env", "agent", "seed", "out", "set", "config", "force") if getattr(args, k)
        ]
        if ignored:  # they would be silently ignored: the run continues as its config.json says
            raise UsageError(
                f"--resume {args.resume} continues the run as configured: {', '.join(ignored)} "
                "cannot change it (only --steps can)"
            )
        check_resume_steps(args.resume, args.steps)  # before anything is loaded or rewritten
        trainer = Trainer.resume(args.resume, steps=args.steps)
        print(f"resuming {args.resume} at step {trainer.step} (buffer {len(trainer.buffer)} transitions)")
    else:
        run_pair_from_config(args)
        if not args.env or not args.agent:
            raise UsageError("train needs --env and --agent (or --resume DIR)")
        out = args.out or default_out(f"runs/{args.env}-{args.agent}-s{args.seed or 0}", args.force)
        from teachbot.config import override
        from teachbot.registry import get
        from teachbot.rundir import prepare_new_run
        from teachbot.train import TrainConfig, split_sections

        run_overrides = overrides(args)
        get("agent", args.agent)  # bad names and trainer values fail before --force removes anything
        override(TrainConfig(), split_sections(run_overrides)[0])
        prepare_new_run(out, force=args.force, clear=False)  # every check, nothing removed yet
        # building the trainer checks the env and agent settings (it writes nothing): a bad one
        # fails here, with an earlier run in --out still whole
        trainer = Trainer(args.env, args.agent, out, run_overrides)
        prepare_new_run(out, force=args.force)  # only teachbot runs; --force removes only what it wrote
    figures = trainer.train()
    print(json.dumps({k: v for k, v in figures.items() if not isinstance(v, list)}, indent=2))
    print(f"run directory: {trainer.run.path}  (report: {trainer.run.path / 'report.md'})")
    return 0


def check_resume_steps(run: str, steps: int | None) -> None:
    """``--resume RUN --steps N``: N must go beyond the step the run's snapshot was taken at."""
    from teachbot.rundir import read_snapshot

    if steps is None:
        return
    if steps <= 0:
        raise UsageError(f"--steps {steps}: must be > 0")
    snap = read_snapshot(run) if Path(run).is_dir() else None
    if snap is not None and steps <= snap["step"]:
        raise UsageError(
            f"--steps {steps}: the run in {run} is already at step {snap['step']}; give a larger total "
            f"to train on (the run is left as it is; `teachbot report {run}` rewrites its report)"
        )


def cmd_train_seeds(args: Any, run_overrides: dict[str, Any]) -> int:
    """``teachbot train ... --seeds N``: seeds ``--seed .. --seed + N - 1`` in one process."""

    from teachbot.train_vec import VecTrainer

    if args.seeds < 1:
        raise UsageError(f"--seeds {args.seeds}: must be >= 1")
    if args.resume:
        raise UsageError("--seeds with --resume: resume one seed's folder instead (--resume OUT/s<seed>)")
    run_pair_from_config(args)
    if not args.env or not args.agent:
        raise UsageError("train needs --env and --agent")
    base = int(run_overrides.pop("seed", 0) or 0)
    seeds = list(range(base, base + args.seeds))
    out = Path(args.out or f"runs/{args.env}-{args.agent}-seeds{seeds[0]}-{seeds[-1]}")
    for s in seeds:
        d = out / f"s{s}"
        if (d / "checkpoints" / "last.pt").exists() and not args.force:
            raise UsageError(f"{d} already holds a run; use another --out or --force")
        if args.force and d.is_dir():
            from teachbot.rundir import RunDirError, remove_run

            try:
                remove_run(d)  # only what teachbot wrote there; a user's files stay
            except RunDirError as e:
                raise UsageError(str(e)) from None
    figures = VecTrainer(args.env, args.agent, out, seeds, run_overrides).train()
    scalars = [{k: v for k, v in f.items() if not isinstance(v, list)} for f in figures]
    print(json.dumps({f"s{s}": f for s, f in zip(seeds, scalars)}, indent=2))
    print(f"run directories: {out}/s{{{','.join(map(str, seeds))}}}")
    return 0


def add_parser(sub: Any) -> None:
    parser = sub.add_parser(
        "train",
        help="train an agent on an env into a run directory",
        description="Train AGENT on ENV. Config keys: trainer fields (steps, batch_size, ...), "
        "agent.<field>, env.<kwarg> (list them: teachbot config show trainer|AGENT|ENV). "
        "Example: --set agent.actor_lr=3e-4 --set env.goal_mode=sphere",
    )
    parser.add_argument("--env", help="teachbot env name (see `teachbot list`) or any gymnasium id")
    parser.add_argument("--agent", help="agent name (see `teachbot list`)")
    parser.add_argument("--steps", type=int, help="total env steps")
    parser.add_argument("--seed", type=int, help="seed of every random source")
    parser.add_argument("--out", help="run directory (default runs/<env>-<agent>-s<seed>)")
    parser.add_argument(
        "--set", action="append", metavar="KEY=VALUE", help="override a config value (repeatable)"
    )
    parser.add_argument(
        "--config", help="TOML or JSON file: [run] env/agent names, [trainer], [agent], [env] tables"
    )
    parser.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its last checkpoint")
    parser.add_argument("--force", action="store_true", help="overwrite an existing run in --out")
    parser.add_argument(
        "--seeds", type=int, metavar="N", help="train seeds SEED..SEED+N-1 in one process (ddpg, arm-reach)"
    )
    parser.set_defaults(func=cmd_train)
