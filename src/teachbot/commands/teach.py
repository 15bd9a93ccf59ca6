"""``teachbot teach``: videos + one goal image -> perception training -> the arm learns (Teaching Real
Robots §2.3-2.5).

    teachbot perception make-demos --out runs/demos --n 15          # or your own folder of videos
    teachbot teach --videos runs/demos --goal runs/demos/goal.png --learner ddpg --out runs/teach

writes ``runs/teach/report.md`` (reward curve as the paper's Fig. 11, true final error over env steps,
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
    from teachbot.commands.argtypes import check_learner_set
    from teachbot.commands.perception import split_sets
    from teachbot.config import override
    from teachbot.errors import UsageError
    from teachbot.perception.model import EmbeddingConfig
    from teachbot.perception.tcn import TCNConfig
    from teachbot.perception.video import VideoError
    from teachbot.pipelines.teach import DEFAULT_GOAL_SPACE, default_embedding, teach

    check_learner_set(args.learner, args.learner_set)  # before minutes of perception training
    e_ov, t_ov = split_sets(args.set, EmbeddingConfig, TCNConfig)
    emb = override(default_embedding() if args.embedding == "keypoints" else EmbeddingConfig(), e_ov)
    tcn = override(TCNConfig(), t_ov)
    goal_space = args.reward or (DEFAULT_GOAL_SPACE if emb.base == "arm" else "embedding")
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
            perception=args.perception,
            goal_space=goal_space,
        )
    except VideoError as e:
        raise UsageError(str(e)) from None
    keys = ("final_success_rate", "final_distance_m", "cpu_seconds", "wall_seconds")
    print(json.dumps({k: s[k] for k in keys}, indent=2))
    print(f"report: {args.out}/report.md")
    return 0


def add_parser(subparsers: Any) -> None:
    from teachbot.pipelines.teach import DEFAULT_LEARNER, DEFAULT_STEPS, GOAL_SPACES

    s = subparsers.add_parser(
        "teach",
        help="videos + a goal image -> perception training -> the arm learns (one report)",
        description="Teach the simulated arm the pose shown in a goal image: train the perception on "
        "demonstration videos (or reuse a trained one with --perception), then learn a goal that "
        "comes from the goal image alone. Example: teachbot perception make-demos --out runs/demos "
        "--goal random --seed 3 && teachbot teach --videos runs/demos --goal runs/demos/goal.png",
    )
    s.add_argument(
        "--videos",
        help="folder of demonstration videos (any format OpenCV reads); not needed with --perception",
    )
    s.add_argument(
        "--goal", required=True, help="goal image (png/jpg/..., any size: centre-cropped, resized)"
    )
    s.add_argument(
        "--perception",
        metavar="MODEL|RUN",
        help="a trained perception model (model.pt, a `perception train` folder or an earlier `teach` run): "
        "skip perception training and learn the new goal image with it",
    )
    s.add_argument(
        "--learner",
        choices=("ddpg", "pets", "pets-head"),
        default=DEFAULT_LEARNER,
        help=f"default {DEFAULT_LEARNER}. pets-head: PETS in the joint state, cost through a learned "
        "joints -> goal-space head; pets: PETS on the goal space; ddpg: DDPG + HER",
    )
    s.add_argument("--out", default="runs/teach", help="run directory (default runs/teach)")
    s.add_argument(
        "--steps",
        type=int,
        help="learner env steps (default: " + ", ".join(f"{k} {v}" for k, v in DEFAULT_STEPS.items()) + ")",
    )
    s.add_argument("--seed", type=int, default=0, help="seed of perception training and learner (default 0)")
    s.add_argument(
        "--embedding",
        choices=("keypoints", "tcn"),
        default="keypoints",
        help="keypoints (default): the shipped arm base pre-trained over the whole workspace, with a layer "
        "trained time-contrastively on the videos; tcn: the paper's small CNN trained from scratch on the videos",
    )
    s.add_argument(
        "--reward",
        choices=GOAL_SPACES,
        help="pose (default with the keypoints embedding): minus the distance from the tool (joint readings) "
        "to the tool in the pose the perception reads in the goal image, refined on the arm's own camera "
        "frames; the goals carry the whole pose (joints 3, 4 and the tool) and pets-head plans on all of it; "
        "tool: goals of the tool point alone; embedding "
        "(default with tcn): the paper's distance between the frame's and the goal image's embeddings",
    )
    s.add_argument(
        "--holdout", type=int, default=2, help="videos held out for the perception check (default 2)"
    )
    s.add_argument("--eval-episodes", type=int, default=10, help="episodes per evaluation (default 10)")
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
        help="learner/trainer override, e.g. agent.horizon=20 or eval_every=250 (pets-head on the pose or tool "
        "reward runs with agent.yaw_cost=1.0, its base-facing planner term, unless set here)",
    )
    s.add_argument("--no-progress", action="store_true", help="no progress bars")
    s.set_defaults(func=cmd_teach)
