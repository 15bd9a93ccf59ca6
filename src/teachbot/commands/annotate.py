"""``teachbot annotate``: the human part of human-in-the-loop learning (Oriyama et al. 2025, §2.1,
Algorithms 1-2).

    teachbot annotate walk --out walk.json [--steps 100] [--seed 0] [--robot serial:/dev/pts/3]
    teachbot annotate label walk.json                 # interactive: a person labels each reading
    teachbot annotate label walk.json --rule          # Algorithm 2 (nearest obstacle -> move away)
    teachbot annotate label walk.json --expr "'backward' if front < 25 else 'forward'"
    teachbot annotate show walk.json
    teachbot train --env arena --agent hitl --set agent.annotations=walk.json

Interactive labelling saves the file after every label (atomically), so it can be stopped at any
point (q, Ctrl-D, Ctrl-C) and resumed by running the same command again.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TextIO

import numpy as np

HELP = "f/b/r/l (forward/backward/right/left) or 0-3; Enter = suggestion; u = undo; q = quit"


def cmd_walk(args: argparse.Namespace) -> int:
    from teachbot.agents.hitl.annotate import Annotations, random_walk
    from teachbot.config import split_overrides
    from teachbot.envs.arena import make_arena
    from teachbot.train import coerce_env_kwargs

    kw = coerce_env_kwargs(
        "arena", {k.removeprefix("env."): v for k, v in split_overrides(args.set or []).items()}
    )
    if args.robot:
        kw["robot"] = args.robot
    if Path(args.out).exists():  # it may hold an annotator's labels: never overwrite them
        raise ValueError(f"{args.out} exists (it may hold labels): name a new file with --out")
    env = make_arena(**kw)
    try:
        walk = random_walk(env, args.steps, args.seed)
    finally:
        env.close()
    ann = Annotations.new(
        walk["readings"],
        source=args.robot or "sim",
        seed=args.seed,
        steps=args.steps,
        actions=walk["actions"].tolist(),
    )
    ann.save(args.out)
    print(f"{len(ann.readings)} readings from a {args.steps}-step random walk -> {args.out}")
    print(f"label them: teachbot annotate label {args.out}")
    return 0


def interactive(ann: object, path: str, stdin: TextIO, stdout: TextIO, suggest: bool = True) -> int:
    """Label unlabelled readings one by one from ``stdin``; save after each. Returns labels added."""
    from teachbot.agents.hitl.annotate import Annotations, action_index, rule_label
    from teachbot.envs.arena import ACTIONS, SENSORS

    assert isinstance(ann, Annotations)
    history: list[int] = []
    added = 0
    print(f"{ann.done} of {len(ann.labels)} readings labelled. {HELP}", file=stdout)
    while (i := ann.next_unlabelled()) is not None:
        r = ann.readings[i]
        hint = ACTIONS[rule_label(r)] if suggest else ""
        shown = "  ".join(f"{s} {v:6.1f}" for s, v in zip(SENSORS, r))
        stdout.write(
            f"[{i + 1}/{len(ann.labels)}] {shown} cm" + (f"  (rule: {hint})" if hint else "") + " > "
        )
        stdout.flush()
        line = stdin.readline()
        if not line:  # end of input: stop, the file is saved
            print("\nstopped; run the same command to resume", file=stdout)
            break
        ans = line.strip().lower()
        if ans == "q":
            print("stopped; run the same command to resume", file=stdout)
            break
        if ans == "u":
            if history:
                ann.labels[history.pop()] = -1
                added -= 1
                ann.save(path)
            else:
                print("nothing to undo since annotate started", file=stdout)
            continue
        try:
            label = action_index(hint if (ans == "" and hint) else ans)
        except ValueError as e:
            print(f"  {e}", file=stdout)
            continue
        ann.labels[i] = label
        history.append(i)
        added += 1
        ann.save(path)
    return added


def cmd_label(args: argparse.Namespace) -> int:
    from teachbot.agents.hitl.annotate import Annotations, expression_rule, label_all, rule_label

    ann = Annotations.load(args.file)
    if args.rule or args.expr:
        rule = expression_rule(args.expr) if args.expr else rule_label
        ann.labels = label_all(ann.readings, rule)
        ann.annotator = f"expr: {args.expr}" if args.expr else "Algorithm 2"
        ann.save(args.file)
        print(
            f"labelled {len(ann.labels)} readings with {ann.annotator}: counts "
            f"{np.bincount(ann.labels, minlength=4).tolist()} -> {args.file}"
        )
        return 0
    if args.annotator:
        ann.annotator = args.annotator
    elif not ann.annotator:
        ann.annotator = "human"
    try:
        added = interactive(ann, args.file, sys.stdin, sys.stdout, suggest=not args.no_suggest)
    except KeyboardInterrupt:
        print("\ninterrupted; labels so far are saved", file=sys.stderr)
        return 130
    print(f"added {added} labels; {ann.done} of {len(ann.labels)} done -> {args.file}")
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    from teachbot.agents.hitl.annotate import Annotations
    from teachbot.envs.arena import ACTIONS

    ann = Annotations.load(args.file)
    done = ann.labels[ann.labels >= 0]
    counts = np.bincount(done, minlength=4)
    print(
        f"{args.file}: {len(ann.labels)} readings, {len(done)} labelled by {ann.annotator or '(nobody yet)'}"
    )
    print("  " + ", ".join(f"{a}: {c}" for a, c in zip(ACTIONS, counts)))
    return 0


def _usage_errors(func: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    """Bad files / rules are user errors: message and exit code 2, no traceback."""

    def run(args: argparse.Namespace) -> int:
        from teachbot.errors import UsageError

        try:
            return func(args)
        except ValueError as e:
            raise UsageError(str(e)) from None

    return run


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    group = subparsers.add_parser(
        "annotate",
        help="record a random walk and label its sensor readings (human in the loop)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = group.add_subparsers(dest="annotate_command", required=True, metavar="ACTION")
    walk = sub.add_parser("walk", help="random walk from the arena centre, readings saved for labelling")
    walk.add_argument("--out", required=True, help="annotation file to write (JSON; an existing one is kept)")
    walk.add_argument("--steps", type=int, default=100, help="random actions (default 100, §2.1)")
    walk.add_argument("--seed", type=int, default=0, help="seed of the random walk")
    walk.add_argument("--robot", help="robot: sim (default) or serial:/dev/ttyUSB0[@115200]")
    walk.add_argument("--set", action="append", metavar="KEY=VALUE", help="arena env kwarg (env.key=value)")
    walk.set_defaults(func=_usage_errors(cmd_walk))
    lab = sub.add_parser(
        "label", help="label readings: interactively (default), by Algorithm 2 or an expression"
    )
    lab.add_argument("file", help="annotation file written by annotate walk")
    lab.add_argument("--rule", action="store_true", help="label everything with Algorithm 2")
    lab.add_argument("--expr", help="label everything with this expression over front/rear/right/left")
    lab.add_argument("--annotator", help="name stored with the labels")
    lab.add_argument("--no-suggest", action="store_true", help="do not show Algorithm 2's suggestion")
    lab.set_defaults(func=_usage_errors(cmd_label))
    show = sub.add_parser("show", help="summarise an annotation file")
    show.add_argument("file", help="annotation file to print")
    show.set_defaults(func=_usage_errors(cmd_show))
