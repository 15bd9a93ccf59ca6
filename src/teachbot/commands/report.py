"""``teachbot report DIR``: re-draw a run's or an experiment's plots and report.md."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from teachbot.errors import UsageError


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


def add_parser(sub: Any) -> None:
    parser = sub.add_parser("report", help="re-draw a run's or experiment's plots and report.md")
    parser.add_argument("dir", help="a run or experiment directory")
    parser.set_defaults(func=cmd_report)
