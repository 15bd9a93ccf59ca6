"""How good is a learned reward for the learner? Scores of r(x) = -||y(x) - y(x_goal)||^2 (Teaching Real Robots §2.4).

Two scores:

``poses``   The reward must fall monotonically with the *true* distance of the tool to the goal
            everywhere the arm can go, not only along the demos.
            :func:`~teachbot.perception.poses.render_poses` renders random reachable poses with the
            perception camera (three groups: ``front``, the IK of a random reachable tool position
            in front of the arm, i.e. the demos' and the env's start distribution; ``joints``,
            angles uniform in the joint ranges with every joint and the tool above the table, i.e.
            anywhere exploration can take the arm; ``near``, the IK of the goal plus a uniform
            offset in a 5 cm ball). :func:`pose_score` reports Spearman's rho of r(x) with
            -||tool(x) - goal|| over all poses (and per group), and the fraction of pose pairs
            within 5 cm of the goal whose rewards are ordered like their true distances (ties in the
            reward count as wrong, so a constant embedding scores 0).
``videos``  The older score: Spearman of the reward (goal = the video's own last frame) with the
            frame index, mean and minimum over held-out demos (:func:`video_score`).

A constant embedding has no Spearman correlation (it is undefined); the score is then NaN and
``message`` says why, never a silent number.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from teachbot.perception.poses import NEAR, PoseSet, render_poses

GROUPS = ("front", "joints", "near")


def _spearman(a: np.ndarray, b: np.ndarray) -> float:
    from scipy.stats import spearmanr

    if np.ptp(a) == 0 or np.ptp(b) == 0:
        return float("nan")
    return float(spearmanr(a, b).statistic)


def pair_order_fraction(latent_d: np.ndarray, true_d: np.ndarray, tie: float = 1e-3) -> float:
    """Fraction of pairs (true distances differing by > ``tie`` m) whose latent distances order the
    same way; latent ties count as wrong (a constant embedding scores 0). NaN with < 1 pair."""
    i, j = np.triu_indices(len(true_d), k=1)
    dt = true_d[i] - true_d[j]
    keep = np.abs(dt) > tie
    if not keep.any():
        return float("nan")
    dl = latent_d[i] - latent_d[j]
    return float(np.mean(np.sign(dl[keep]) == np.sign(dt[keep])))


#: [m] the radius of the second Spearman: the region where the last centimetres are decided
NEAR_RHO = 0.08


def score_embeddings(
    y: np.ndarray,
    y_goal: np.ndarray,
    tool: np.ndarray,
    goal_xyz: np.ndarray,
    group: np.ndarray | None = None,
    near: float = NEAR,
) -> dict[str, Any]:
    """The ``poses`` score of embeddings y (N, E) with goal embedding y_goal (E,), true tools (N, 3).

    spearman = rho(r(x), -||tool - goal||) = rho(||y - y_goal||, ||tool - goal||)."""
    y = np.asarray(y, np.float64)
    latent_d = np.sum((y - np.asarray(y_goal, np.float64)) ** 2, axis=-1)  # -r(x)
    true_d = np.linalg.norm(np.asarray(tool, np.float64) - np.asarray(goal_xyz, np.float64), axis=-1)
    out: dict[str, Any] = {"n": int(len(y)), "spearman": _spearman(latent_d, true_d)}
    if group is not None:
        for gname in GROUPS:
            m = np.asarray(group) == gname
            if m.sum() > 2:
                out[f"spearman_{gname}"] = _spearman(latent_d[m], true_d[m])
    within = true_d <= NEAR_RHO
    out["spearman_within_8cm"] = (
        _spearman(latent_d[within], true_d[within]) if within.sum() > 2 else float("nan")
    )
    out["within_8cm_n"] = int(within.sum())
    close = true_d <= near
    out["near_n"] = int(close.sum())
    out["near_pairs_correct"] = pair_order_fraction(latent_d[close], true_d[close])
    out["message"] = (
        "the embedding is constant over the poses: the reward carries no information (Spearman undefined)"
        if np.ptp(latent_d) == 0
        else ""
    )
    return out


def pose_score(encode: Callable[[np.ndarray], np.ndarray], poses: PoseSet) -> dict[str, Any]:
    """``poses`` score of an encoder (frames (B, S, S, 3) uint8 -> (B, E)) on a :class:`PoseSet`."""
    y = encode(poses.frames)
    yg = encode(poses.goal_frame[None])[0]
    return score_embeddings(y, yg, poses.tool, poses.goal_xyz, poses.group)


def video_score(
    model: Any, videos: Sequence[np.ndarray], names: Sequence[str] | None = None
) -> dict[str, Any]:
    """``videos`` score: Spearman of the reward (goal = last frame) with the frame index."""
    from teachbot.perception.tcn import spearman_to_time

    rho = spearman_to_time(model, videos)
    return {
        "mean": float(np.mean(rho)),
        "min": float(np.min(rho)),
        "per_video": dict(zip(names or [str(i) for i in range(len(rho))], rho)),
    }


def evaluate_model(
    model_path: Any,
    videos: Any = None,
    n_poses: int = 1000,
    pose_seed: int = 12,
    randomize: Any = None,
    cache: Any = None,
    untrained: bool = True,
    progress: bool = True,
    goal: Any = None,
) -> dict[str, Any]:
    """Both scores of a model file, and of the untrained network of the same config side by side.

    ``goal``: the ``poses`` goal (3,) [m]; default: ``goal.json`` beside ``videos``, else the fixed goal.

    ``videos``: a folder of held-out demos; the ``poses`` goal is ``goal.json`` beside them when
    there is one, else arm-reach's FIXED_GOAL. ``cache``: an .npz of rendered poses (re-rendered
    and written when missing or made with other settings)."""
    import json
    from pathlib import Path

    from teachbot.perception.model import load_model, untrained_like
    from teachbot.perception.tcn import embed

    model = load_model(model_path)
    nets = {"trained": model}
    if untrained:
        nets["untrained"] = untrained_like(model, seed=0)
    size = model.cfg.image_size
    if goal is None and videos is not None and (Path(videos) / "goal.json").is_file():
        goal = json.loads((Path(videos) / "goal.json").read_text())["goal_xyz"]
    res: dict[str, Any] = {"model": str(model_path)}
    if n_poses > 0:
        poses = None
        if cache is not None and Path(cache).is_file():
            poses = PoseSet.load(cache)
            if len(poses.tool) != n_poses or poses.frames.shape[1] != size:
                poses = None
            elif goal is not None and not np.allclose(poses.goal_xyz, np.asarray(goal, float)):
                poses = None  # rendered for another goal
        if poses is None:
            poses = render_poses(n_poses, size, pose_seed, goal, randomize, progress)
            if cache is not None:
                poses.save(cache)
        res["poses"] = {k: pose_score(functools.partial(embed, m), poses) for k, m in nets.items()}
        res["poses_settings"] = {"n": n_poses, "seed": pose_seed, "randomized": randomize is not None}
    if videos is not None:
        from teachbot.perception.video import read_folder

        vids, names = read_folder(videos, size, min_frames=3)
        res["videos"] = {k: video_score(m, vids, names) for k, m in nets.items()}
        res["videos_dir"] = str(videos)
    return res
