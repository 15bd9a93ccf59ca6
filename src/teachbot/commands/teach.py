"""``teachbot teach``: videos + one goal image -> perception training -> the arm learns (seed 000).

    teachbot perception make-demos --out runs/demos --n 15          # or your own folder of videos
    teachbot teach --videos runs/demos --goal runs/demos/goal.png --learner ddpg --out runs/teach

writes ``runs/teach/report.md`` (reward curve as seed 000 Fig. 11, true final error over env steps,
goal image, evaluation filmstrip), ``report.json`` and the perception and learner run directories.
Phone/USB videos and a goal photo of any size or aspect work: frames are centre-cropped to a square
and resized. A bad input (empty folder, unreadable or too-short video, unusable goal image) exits
with code 2 and one line naming the file.
"""

from __future__ import annotations

import argparse
import json
from typing import Any


def cmd_teach(args: argparse.Namespace) -> int:
    from teachbot.commands.perception import split_sets
    from teachbot.config import override
    from teachbot.errors import UsageError
    from teachbot.perception.model import EmbeddingConfig
    from teachbot.perception.tcn import TCNConfig
    from teachbot.perception.video import VideoError
    from teachbot.pipelines.teach import default_embedding, teach

    e_ov, t_ov = split_sets(args.set, EmbeddingConfig, TCNConfig)
    emb = override(default_embedding() if args.perception == "keypoints" else EmbeddingConfig(), e_ov)
    tcn = override(TCNConfig(), t_ov)
    extra = {}
    for kv in args.learner_set or []:
        k, _, v = kv.partition("=")
        extra[k] = v
    try:
        s = teach(
            args.videos,
            args.goal,
            args.out,
            learner=args.learner,
            steps=args.steps,
            seed=args.seed,
            emb=emb,
            tcn=tcn,
            holdout=args.holdout,
            eval_episodes=args.eval_episodes,
            learner_overrides=extra,
            progress=not args.no_progress,
        )
    except VideoError as e:
        raise UsageError(str(e)) from None
    keys = ("final_success_rate", "final_distance_m", "cpu_seconds", "wall_seconds")
    print(json.dumps({k: s[k] for k in keys}, indent=2))
    print(f"report: {args.out}/report.md")
    return 0


def add_parser(subparsers: Any) -> None:
    s = subparsers.add_parser(
        "teach", help="videos + a goal image -> perception training -> the arm learns (one report)"
    )
    s.add_argument("--videos", required=True, help="folder of demonstration videos (any format OpenCV reads)")
    s.add_argument(
        "--goal", required=True, help="goal image (png/jpg/..., any size: centre-cropped, resized)"
    )
    s.add_argument(
        "--learner",
        choices=("ddpg", "pets", "pets-head"),
        default="ddpg",
        help="DDPG+HER, PETS on the latent state, or pets-head (PETS in the joint state, cost through a "
        "learned joints -> embedding head)",
    )
    s.add_argument("--out", default="runs/teach", help="run directory")
    s.add_argument(
        "--steps", type=int, help="learner env steps (default: ddpg 3000, pets and pets-head 1500)"
    )
    s.add_argument("--seed", type=int, default=0)
    s.add_argument(
        "--perception",
        choices=("keypoints", "tcn"),
        default="keypoints",
        help="keypoints: shipped pre-trained keypoint base (codec-augmented): its pose layer + 0.1 x a TCN-trained layer (default); "
        "tcn: seed 000's small CNN trained from scratch on the videos",
    )
    s.add_argument("--holdout", type=int, default=2, help="videos held out for the perception check")
    s.add_argument("--eval-episodes", type=int, default=10)
    s.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="perception setting (embedding/TCN), e.g. steps=400",
    )
    s.add_argument(
        "--learner-set",
        action="append",
        metavar="KEY=VALUE",
        help="learner/trainer override, e.g. agent.horizon=25 or learning_starts=100",
    )
    s.add_argument("--no-progress", action="store_true")
    s.set_defaults(func=cmd_teach)
