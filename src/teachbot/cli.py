"""The ``teachbot`` command. Subcommands: list, train, eval, experiment, report, plus every module
in ``teachbot.commands`` (each defines ``add_parser(subparsers)`` and sets ``func``).

Bad input exits with code 2 and a message naming the bad value: unknown names, bad config values,
typo'd keys, missing run directories, corrupt checkpoints.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import json
import pkgutil
import sys
from pathlib import Path
from typing import Any

_DISK_ERRORS = (errno.EACCES, errno.EPERM, errno.EROFS, errno.ENOSPC, errno.EDQUOT)


class UsageError(Exception):
    """Bad user input: printed without a traceback, exit code 2."""


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    from teachbot.config import load_file, split_overrides

    ov: dict[str, Any] = {}
    if getattr(args, "config", None):
        data = load_file(args.config)
        for sec, vals in data.items():
            if sec == "run":  # [run] env = "...", agent = "..." name the pair (flags win)
                continue
            if isinstance(vals, dict):
                for k, v in vals.items():
                    ov[f"{sec}.{k}" if sec != "trainer" else k] = v
            else:
                ov[sec] = vals
    ov.update(split_overrides(args.set or []))
    for k in ("steps", "seed"):
        if getattr(args, k, None) is not None:
            ov[k] = getattr(args, k)
    return ov


def default_out(base: str, force: bool = False) -> str:
    """A default output folder that never collides with an earlier one: ``base``, else ``base-2``,
    ``base-3``, … (the first that does not exist; SB3/TensorBoard number their runs the same way).
    An explicit ``--out`` is never renumbered: there an existing run is an error. ``force``
    (``--force`` without ``--out``): ``base`` itself, the earlier run there is to be replaced."""
    if force:
        return base
    p, i = Path(base), 1
    while p.exists():
        i += 1
        p = Path(f"{base}-{i}")
    if i > 1:
        print(f"note: {base} exists; writing to {p} (name one with --out)", file=sys.stderr)
    return str(p)


def cmd_list(args: argparse.Namespace) -> int:
    from teachbot.registry import KINDS, entries

    for kind in KINDS:
        es = entries(kind)
        print(f"{kind}s:")
        for name, e in es.items():
            extra = f"  [{e.gym_id}]" if e.gym_id else ""
            print(f"  {name:<28} {e.description}{extra}")
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    from teachbot.train import Trainer

    if getattr(args, "seeds", None) is not None:  # issue 17: N seeds in one process
        from teachbot.train_vec import cmd_train_seeds

        return cmd_train_seeds(args, _overrides(args))

    if args.resume:
        ignored = [
            f"--{k}" for k in ("env", "agent", "seed", "out", "set", "config", "force") if getattr(args, k)
        ]
        if ignored:  # they would be silently ignored: the run continues as its config.json says
            raise UsageError(
                f"--resume {args.resume} continues the run as configured: {', '.join(ignored)} "
                "cannot change it (only --steps can)"
            )
        t = Trainer.resume(args.resume, steps=args.steps)
        print(f"resuming {args.resume} at step {t.step} (buffer {len(t.buffer)} transitions)")
    else:
        if args.config:
            from teachbot.config import load_file

            run_sec = load_file(args.config).get("run", {})
            args.env = args.env or run_sec.get("env")
            args.agent = args.agent or run_sec.get("agent")
        if not args.env or not args.agent:
            raise UsageError("train needs --env and --agent (or --resume DIR)")
        out = args.out or default_out(f"runs/{args.env}-{args.agent}-s{args.seed or 0}", args.force)
        from teachbot.config import override
        from teachbot.registry import get
        from teachbot.rundir import prepare_new_run
        from teachbot.train import TrainConfig, split_sections

        ov = _overrides(args)
        get("agent", args.agent)  # bad names and trainer values fail before --force removes anything
        override(TrainConfig(), split_sections(ov)[0])
        prepare_new_run(out, force=args.force)  # only teachbot runs; --force removes only what it wrote
        t = Trainer(args.env, args.agent, out, ov)
    res = t.train()
    print(json.dumps({k: v for k, v in res.items() if not isinstance(v, list)}, indent=2))
    print(f"run directory: {t.run.path}  (report: {t.run.path / 'report.md'})")
    return 0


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


def cmd_experiment(args: argparse.Namespace) -> int:
    from teachbot.config import split_overrides
    from teachbot.experiments.runner import run_experiment
    from teachbot.registry import get

    exp = get("experiment", args.name)
    if args.seeds is not None and args.seeds < 1 or args.workers < 1:
        raise UsageError(f"--seeds {args.seeds} / --workers {args.workers}: must be >= 1")
    if args.first_seed < 0:
        raise UsageError(f"--first-seed {args.first_seed}: must be >= 0")
    seeds = args.seeds if args.seeds is not None else getattr(exp.factory, "default_seeds", 4)
    # --resume without --out continues the default folder itself, not a new numbered one
    out = args.out or default_out(f"runs/experiments/{args.name}", args.force or args.resume)
    path = run_experiment(  # checks the options, then ``out`` (an earlier run's seeds), then runs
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
    print(f"report: {path}")
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    p = Path(args.dir)
    if (p / "experiment.json").is_file():
        from teachbot.experiments.runner import write_experiment_report

        print(write_experiment_report(p))
    elif (p / "config.json").is_file():
        from teachbot.report import write_run_report

        print(write_run_report(p))
    else:
        raise UsageError(
            f"{str(p)!r} is neither a run directory (config.json) nor an experiment (experiment.json)"
        )
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="teachbot", description="Teach robots tasks by learning: sim first, then real hardware."
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    s = sub.add_parser("list", help="registered environments, agents, robots and experiments")
    s.set_defaults(func=cmd_list)

    s = sub.add_parser(
        "train",
        help="train an agent on an env into a run directory",
        description="Train AGENT on ENV. Config keys: trainer fields (steps, batch_size, ...), "
        "agent.<field>, env.<kwarg> (list them: teachbot config show trainer|AGENT|ENV). "
        "Example: --set agent.actor_lr=3e-4 --set env.goal_mode=sphere",
    )
    s.add_argument("--env", help="teachbot env name (see `teachbot list`) or any gymnasium id")
    s.add_argument("--agent", help="agent name (see `teachbot list`)")
    s.add_argument("--steps", type=int, help="total env steps")
    s.add_argument("--seed", type=int, help="seed of every random source")
    s.add_argument("--out", help="run directory (default runs/<env>-<agent>-s<seed>)")
    s.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a config value (repeatable)")
    s.add_argument(
        "--config", help="TOML or JSON file: [run] env/agent names, [trainer], [agent], [env] tables"
    )
    s.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its last checkpoint")
    s.add_argument("--force", action="store_true", help="overwrite an existing run in --out")
    s.add_argument(
        "--seeds", type=int, metavar="N", help="train seeds SEED..SEED+N-1 in one process (ddpg, arm-reach)"
    )
    s.set_defaults(func=cmd_train)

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

    s = sub.add_parser("experiment", help="run a registered experiment over seeds on Ray; write one report")
    s.add_argument("name")
    s.add_argument("--seeds", type=int, help="number of seeds (default: the experiment's)")
    s.add_argument(
        "--first-seed",
        type=int,
        default=0,
        metavar="S",
        help="run seeds S..S+N-1 (fresh seeds for a replication)",
    )
    s.add_argument("--workers", type=int, default=2, help="parallel Ray workers (1: run in-process)")
    s.add_argument("--address", help="address of an existing Ray cluster (default: start a local one)")
    s.add_argument("--out", help="output directory (default runs/experiments/<name>)")
    s.add_argument("--quick", action="store_true", help="small budget (smoke test)")
    s.add_argument("--force", action="store_true", help="replace an earlier run of the experiment in --out")
    s.add_argument(
        "--resume",
        action="store_true",
        help="continue an interrupted run in --out: keep its finished seeds, run the rest (same options)",
    )
    s.add_argument("--set", action="append", metavar="KEY=VALUE", help="experiment option")
    s.set_defaults(func=cmd_experiment)

    s = sub.add_parser("report", help="re-draw a run's or experiment's plots and report.md")
    s.add_argument("dir")
    s.set_defaults(func=cmd_report)

    import teachbot.commands as cmds

    for info in pkgutil.iter_modules(cmds.__path__):
        mod = importlib.import_module(f"teachbot.commands.{info.name}")
        mod.add_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    from teachbot.config import ConfigError
    from teachbot.extras import MissingExtraError
    from teachbot.io import CheckpointError
    from teachbot.registry import UnknownNameError

    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (
        UsageError,
        ConfigError,
        UnknownNameError,
        CheckpointError,
        FileNotFoundError,
        MissingExtraError,
    ) as e:
        print(f"teachbot {args.command}: error: {e}", file=sys.stderr)
        return 2
    except MemoryError as e:  # numpy names the size: "Unable to allocate 7.3 TiB for an array ..."
        print(f"teachbot {args.command}: error: out of memory (a size too large?): {e}", file=sys.stderr)
        return 2
    except OSError as e:  # read-only folder, full disk, no permission: one line, nothing half-written
        if e.errno not in _DISK_ERRORS:
            raise
        print(f"teachbot {args.command}: error: {e.strerror}: {e.filename or ''}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as e:
        from teachbot.extras import install_hint, missing_message

        if e.name is None or install_hint(e.name) is None:
            raise
        print(f"teachbot {args.command}: error: {missing_message(e.name)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as e:  # only train checkpoints as it goes; other commands say what they kept
        ck = getattr(e, "checkpoint", None)  # teachbot.train.TrainingInterrupted: the file it wrote
        if ck is not None:
            saved = f"last checkpoint saved: {ck}"
        elif args.command == "train":
            saved = "stopped at once: no checkpoint written now (one written earlier, if any, is kept)"
        else:
            saved = "stopped before it finished"
        print(f"\ninterrupted: {saved}", file=sys.stderr)
        return 130


if __name__ == "__main__":
    # `python -m teachbot.cli`: run the imported module's main, so the UsageError that commands
    # import from teachbot.cli is the class this handler catches (not a second __main__ copy)
    from teachbot.cli import main as _main

    sys.exit(_main())
