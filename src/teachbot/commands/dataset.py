"""``teachbot dataset``: LeRobotDataset v3.0 interop (see teachbot.lerobot_format).

teachbot dataset to-lerobot runs/recorded runs/recorded-lerobot --task "reach the cube"
teachbot dataset show-lerobot runs/recorded-lerobot
"""

from __future__ import annotations

import argparse
from typing import Any


def _one_line(fn: Any) -> Any:
    """A LeRobotFormatError (it names the file or value) as the CLI's one-line usage error."""

    def wrapped(args: argparse.Namespace) -> int:
        from teachbot.datasets import DatasetError
        from teachbot.errors import UsageError
        from teachbot.lerobot_format import LeRobotFormatError

        try:
            return int(fn(args))
        except (LeRobotFormatError, DatasetError) as e:
            raise UsageError(str(e)) from None

    return wrapped


@_one_line
def cmd_to_lerobot(args: argparse.Namespace) -> int:
    from teachbot.lerobot_format import from_teachbot_dataset

    out = from_teachbot_dataset(args.src, args.out, task=args.task, camera=args.camera)
    print(f"wrote LeRobotDataset v3.0: {out}")
    return 0


@_one_line
def cmd_show_lerobot(args: argparse.Namespace) -> int:
    from teachbot.lerobot_format import read_lerobot_dataset

    eps = read_lerobot_dataset(args.root, video=not args.no_video)
    for e in eps:
        shapes = {k: tuple(v.shape) for k, v in e.items() if hasattr(v, "shape")}
        print(f"episode {e['episode_index']}: tasks {e['tasks']}, {shapes}")
    return 0


def add_parser(sub: Any) -> None:
    group = sub.add_parser("dataset", help="convert datasets to/from LeRobotDataset v3.0 ([lerobot] extra)")
    dsub = group.add_subparsers(dest="dataset_command", required=True)
    parser = dsub.add_parser("to-lerobot", help="a record/deploy dataset as a LeRobotDataset v3.0")
    parser.add_argument("src", help="teachbot-episodes folder (dataset.json)")
    parser.add_argument("out", help="new LeRobot dataset folder")
    parser.add_argument("--task", default="", help="task text stored in meta/tasks.parquet")
    parser.add_argument("--camera", default="camera", help="camera name: observation.images.<camera>")
    parser.set_defaults(func=cmd_to_lerobot)
    parser = dsub.add_parser("show-lerobot", help="read a LeRobotDataset v3.0 folder and print its episodes")
    parser.add_argument("root", help="LeRobotDataset folder")
    parser.add_argument("--no-video", action="store_true", help="do not decode the videos")
    parser.set_defaults(func=cmd_show_lerobot)
