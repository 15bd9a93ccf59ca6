"""``teachbot perception``: demos from the sim arm, and training the embedding on a video folder.

    teachbot perception make-demos --out runs/demos --n 12 --frames 100
    teachbot perception train --videos runs/demos --out runs/perception/model.pt
    teachbot perception score --model runs/perception/model.pt --videos DIR   # poses + videos scores

then train the arm on images (the env loads the model and the goal image)::

    teachbot train --env arm-reach-image --agent pets \
        --set env.model=runs/perception/model.pt --set env.goal_image=runs/demos/goal.png
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

from teachbot.interrupt import interrupt_now


def split_sets(pairs: list[str] | None, *classes: type) -> list[dict[str, str]]:
    """Route ``--set key=value`` to the config class that has the field; unknown keys are an error."""
    from teachbot.config import ConfigError, split_overrides

    out: list[dict[str, str]] = [{} for _ in classes]
    for k, v in split_overrides(pairs or []).items():
        for i, c in enumerate(classes):
            if k in {f.name for f in dataclasses.fields(c)}:
                out[i][k] = v
                break
        else:
            known = sorted(f.name for c in classes for f in dataclasses.fields(c))
            raise ConfigError(f"unknown perception setting {k!r}; known: {', '.join(known)}")
    return out


def _usage(fn: Any) -> Any:
    """Turn a VideoError (missing/unreadable file, named in the message) into the CLI's exit code 2."""

    def wrapped(args: argparse.Namespace) -> int:
        from teachbot.errors import UsageError
        from teachbot.perception.video import VideoError

        try:
            return int(fn(args))
        except VideoError as e:
            raise UsageError(str(e)) from None

    return wrapped


@_usage
def cmd_train(args: argparse.Namespace) -> int:
    from teachbot.config import override
    from teachbot.perception.model import EmbeddingConfig
    from teachbot.perception.pipeline import train_from_videos
    from teachbot.perception.tcn import TCNConfig
    from teachbot.perception.video import list_videos

    list_videos(args.videos)  # no video there: refused before the run folder is made
    e_ov, t_ov = split_sets(args.set, EmbeddingConfig, TCNConfig)
    if args.base_weights:
        e_ov.update(base="resnet18", base_weights=args.base_weights)
    emb = override(EmbeddingConfig(), e_ov)
    tcn = override(TCNConfig(), t_ov)
    model = Path(args.out)
    run = Path(args.run) if args.run else model.parent
    before = model.stat().st_mtime_ns if model.is_file() else None
    try:
        with interrupt_now():
            m = train_from_videos(
                args.videos,
                run,
                emb,
                tcn,
                holdout=args.holdout,
                model_path=model,
                progress=not args.no_progress,
            )
    except KeyboardInterrupt:  # the first Ctrl-C/SIGTERM stops at once; the model is written last, atomically
        now = model.stat().st_mtime_ns if model.is_file() else None
        what = (
            f"model written to {model}, report not"
            if now != before
            else f"no model written ({model} is unchanged)"
        )
        print(f"\ninterrupted: {what}", file=sys.stderr)
        return 130
    print(
        json.dumps(
            {
                k: m[k]
                for k in (
                    "spearman_before_mean",
                    "spearman_after_mean",
                    "spearman_after_min",
                    "train_seconds",
                    "model",
                )
            },
            indent=2,
        )
    )
    print(f"report: {run / 'report.md'}   goal image (last frame of the first video): {run / 'goal.png'}")
    return 0


@_usage
def cmd_make_demos(args: argparse.Namespace) -> int:
    """The first Ctrl-C/SIGTERM finishes the present video, then writes the goal image and
    ``demos.json`` for the finished ones (exit 130); a second Ctrl-C stops at once and says which
    videos are complete (an incomplete last one is removed; no ``demos.json`` is written then)."""
    import time

    from teachbot.errors import UsageError
    from teachbot.interrupt import StopOnSignal
    from teachbot.perception.demos import Randomization, make_demos

    if args.n < 1 or args.frames < 3:  # one clear line, not make_demos' ValueError traceback
        raise UsageError(f"--n {args.n} / --frames {args.frames}: need n >= 1 and frames >= 3")
    goals = demo_goals(args.goal, args.goals, args.seed)
    out, t0 = Path(args.out), time.time()
    stop = StopOnSignal()
    try:
        with stop:
            info = make_demos(
                args.out,
                n=args.n,
                frames=args.frames,
                size=args.size,
                seed=args.seed,
                suffix=args.format,
                goal=goals,
                progress=not args.no_progress,
                randomize=Randomization() if args.randomize else None,
                randomize_seed=args.randomize_seed,
                stop=stop.should_stop,
            )
    except KeyboardInterrupt:  # the second Ctrl-C, inside a video
        done = _complete_demos(out, args.format, args.frames, t0, args.n)
        names = f"{done[0]} .. {done[-1]}" if done else "no videos"
        print(
            f"\ninterrupted: {len(done)} of {args.n} demos complete in {out} ({names}); "
            "no demos.json or goal image written for them (run make-demos again to finish)",
            file=sys.stderr,
        )
        return 130
    if info.get("interrupted"):
        v = info["videos"]
        print(
            f"\ninterrupted ({stop.signal}) after {len(v)} of {args.n} demos: wrote {v[0]} .. {v[-1]}, "
            f"goal.png, goal.json and demos.json (for those {len(v)}) to {out}",
            file=sys.stderr,
        )
        return 130
    where = ", ".join(f"({', '.join(f'{c:.3f}' for c in g)})" for g in info["goals_xyz"])
    print(
        f"wrote {len(info['videos'])} demos to {args.out} ending at goal {where} m; goal image"
        f"{'s' if len(info['goal_images']) > 1 else ''} {', '.join(info['goal_images'])}"
    )
    return 0


def demo_goals(specs: list[str] | None, count: int | None, seed: int) -> Any:
    """The goals of ``make-demos``: each ``--goal`` (X,Y,Z | random | fixed; the k-th random one
    drawn from seed + k), or ``--goals K`` random goals; None (the fixed goal) when neither."""
    from teachbot.errors import UsageError
    from teachbot.perception.demos import parse_goal

    if specs and count:
        raise UsageError("give either --goal (once per goal) or --goals K, not both")
    if count is not None and count < 1:
        raise UsageError(f"--goals {count}: need >= 1")
    specs = list(specs or []) or (["random"] * count if count else [])
    if not specs:
        return None
    out, k = [], 0
    for spec in specs:
        try:
            out.append(parse_goal(spec, seed=seed + k))
        except ValueError as e:
            raise UsageError(f"--goal {spec}: {e}") from None
        k += spec == "random"
    return out


def _complete_demos(out: Path, suffix: str, frames: int, since: float, n: int) -> list[str]:
    """Demo videos this run wrote (make_demos' names ``demo_000<suffix>`` .. for ``n`` demos, written
    since ``since``) that hold all ``frames`` frames; an incomplete one (the video being written when
    the second Ctrl-C came) is removed, as nothing else refers to it. No other file is touched."""
    import cv2

    done = []
    for p in (out / f"demo_{i:03d}{suffix}" for i in range(n)):
        if not p.is_file() or p.stat().st_mtime < since:
            continue
        cap = cv2.VideoCapture(str(p))
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if cap.isOpened() else 0
        cap.release()
        if n == frames:
            done.append(p.name)
        else:
            p.unlink()
            print(f"removed the incomplete {p} ({n} of {frames} frames)", file=sys.stderr)
    return done


@_usage
def cmd_score(args: argparse.Namespace) -> int:
    from teachbot.perception.demos import Randomization
    from teachbot.perception.score import evaluate_model

    goal = None
    if args.goal is not None:
        from teachbot.errors import UsageError
        from teachbot.perception.demos import parse_goal

        try:
            goal = parse_goal(args.goal, seed=args.pose_seed)
        except ValueError as e:
            raise UsageError(f"--goal {args.goal}: {e}") from None
    res = evaluate_model(
        args.model,
        goal=goal,
        videos=args.videos,
        n_poses=args.poses,
        pose_seed=args.pose_seed,
        randomize=Randomization() if args.randomize else None,
        cache=args.pose_cache,
        untrained=not args.no_untrained,
    )
    if args.out:
        from teachbot.io import atomic_write_json

        atomic_write_json(args.out, res)
    print(json.dumps(res, indent=2))
    if args.out:  # stdout stays pure JSON
        print(f"wrote: {args.out}", file=sys.stderr)
    return 0


def cmd_pretrain(args: argparse.Namespace) -> int:
    """Writes ``--out`` atomically at the end (the shipped weights are never left half-trained);
    the first Ctrl-C or SIGTERM stops at once (exit 130) and says what is on disk: ``--out``
    unchanged, and whether the pose cache was completed (kept, re-used next time) or not (removed)."""
    import os

    from teachbot.config import override
    from teachbot.perception.pretrain import PretrainConfig, pretrain

    cfg = override(PretrainConfig(), split_sets(args.set, PretrainConfig)[0])
    out = Path(args.out)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    cache = Path(args.cache) if args.cache else None
    cache_before = cache.stat().st_mtime_ns if cache is not None and cache.is_file() else None

    try:
        with interrupt_now():
            m = pretrain(cfg, tmp, progress=not args.no_progress, cache=args.cache)
            os.replace(tmp, out)
    except KeyboardInterrupt:
        tmp.unlink(missing_ok=True)
        print(f"\ninterrupted: no weights written ({out} is unchanged)", file=sys.stderr)
        if cache is not None:
            print(_cache_truth(cache, cache_before), file=sys.stderr)
        return 130
    finally:
        tmp.unlink(missing_ok=True)
    print(json.dumps(m, indent=2))
    print(f"wrote {args.out}")
    return 0


def _cache_truth(cache: Path, before: int | None) -> str:
    """What an interrupted pre-training left in its pose cache (removed when it is incomplete)."""
    from teachbot.perception.poses import PoseSet

    if not cache.is_file():
        return f"pose cache {cache}: not written (the poses were not all rendered)"
    if cache.stat().st_mtime_ns == before:
        return f"pose cache {cache}: unchanged"
    try:
        n = len(PoseSet.load(cache).tool)
    except Exception:  # a truncated zip: np.load / the arrays' CRC fail
        cache.unlink()
        return f"pose cache {cache}: was being written, incomplete: removed"
    return f"pose cache {cache}: complete ({n} poses), re-used by the next run"


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "perception", help="self-supervised perception from video demos (Teaching Real Robots §2.4)"
    )
    sub = p.add_subparsers(dest="perception_command", required=True)

    s = sub.add_parser("train", help="train the time-contrastive embedding on a folder of videos")
    s.add_argument("--videos", required=True, help="folder of video files (any format OpenCV reads)")
    s.add_argument("--out", default="runs/perception/model.pt", help="model file to write")
    s.add_argument("--run", help="run directory for report/plots/metrics (default: the model's folder)")
    s.add_argument(
        "--holdout", type=int, default=2, help="videos (last by name) held out for the Spearman check"
    )
    s.add_argument(
        "--base-weights", help="use the frozen ResNet-18 base from this .safetensors/.pt state dict"
    )
    s.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="embedding/training setting, e.g. steps=1500, embedding_dim=16, image_size=48",
    )
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    s.set_defaults(func=cmd_train)

    s = sub.add_parser(
        "pretrain",
        help="pre-train the keypoint base on randomized renders of random arm poses (the shipped weights)",
    )
    s.add_argument(
        "--out",
        default="src/teachbot/perception/weights/arm_keypoints.safetensors",
        help="weights file to write (.safetensors)",
    )
    s.add_argument("--cache", help="an .npz to keep the rendered poses in (re-used when it matches)")
    s.add_argument("--set", action="append", metavar="KEY=VALUE", help="e.g. steps=3000, poses=4000")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    s.set_defaults(func=cmd_pretrain)

    s = sub.add_parser("make-demos", help="render scripted reaching demos of the sim arm to video files")
    s.add_argument("--out", required=True, help="folder to write the videos into")
    s.add_argument("--n", type=int, default=10, help="number of demos (default 10)")
    s.add_argument("--frames", type=int, default=100, help="frames per demo (default 100)")
    s.add_argument("--size", type=int, default=64, help="rendered image size, square (default 64)")
    s.add_argument(
        "--seed", type=int, default=0, help="seed of the start poses and of random goals (default 0)"
    )
    s.add_argument(
        "--goal",
        action="append",
        metavar="X,Y,Z|random|fixed",
        help="where the demos end: a tool position in metres in the arm's base frame (e.g. 0.15,0.05,0.2), "
        "'random' (a reachable goal in front of the arm that the camera sees, from --seed) or 'fixed' "
        "(0.17,0,0.17, the default); repeat for several goals (videos take them in turn)",
    )
    s.add_argument(
        "--goals", type=int, metavar="K", help="K random goals (from --seed); videos take them in turn"
    )
    s.add_argument(
        "--format",
        choices=(".mp4", ".avi"),
        default=".mp4",
        help="video container of the demos (default .mp4)",
    )
    s.add_argument(
        "--randomize",
        action="store_true",
        help="domain randomization per video: colours, light, camera jitter (3 cm, 3 deg), 3 distractors",
    )
    s.add_argument("--randomize-seed", type=int, help="seed of the randomization (default: --seed)")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    s.set_defaults(func=cmd_make_demos)

    s = sub.add_parser(
        "score",
        help="how good the latent reward is: 'poses' (rho with the true distance over random arm poses) "
        "and 'videos' (rho with the frame index), trained vs untrained",
    )
    s.add_argument("--model", required=True, help="perception model file (model.pt)")
    s.add_argument("--videos", help="folder of held-out demos for the 'videos' score (optional)")
    s.add_argument("--poses", type=int, default=1000, help="random arm poses for the 'poses' score (0: skip)")
    s.add_argument("--pose-seed", type=int, default=12, help="seed of the poses (and of their randomization)")
    s.add_argument("--randomize", action="store_true", help="render the poses with domain randomization")
    s.add_argument(
        "--goal",
        metavar="X,Y,Z|random|fixed",
        help="the goal the poses are scored against (default: goal.json beside --videos, else the fixed goal)",
    )
    s.add_argument("--pose-cache", help="an .npz to read the rendered poses from / write them to")
    s.add_argument("--no-untrained", action="store_true", help="skip the untrained network's scores")
    s.add_argument("--out", help="also write the scores to this JSON file")
    s.set_defaults(func=cmd_score)
