"""``teachbot teach``: a folder of videos and one goal image -> a trained arm (Teaching Real Robots §2.3-2.5, Figs 10-11).

One command runs the whole system of Teaching Real Robots: (1) check the inputs (every video readable and
long enough for the time-contrastive margins; the goal image readable, large enough, not too
elongated), (2) perception training on the videos (:func:`teachbot.perception.pipeline.train_from_videos`),
(3) the learner (DDPG+HER, PETS, or ``pets-head``: PETS in the joint state with a learned joints ->
embedding head) on ``arm-reach-image``, rewarded by the distance to the goal pose seen in the goal
image (``goal_space="pose"``, the default; see :func:`teach`) or by the paper's latent reward
r = -||y(x) - y(x_goal)|| (``goal_space="embedding"``; the squared one with ``env.reward=squared``), (4) one report: the reward over
training time (Fig. 11), the true final tool error of the evaluations over env steps (when the
goal's true position is known: ``goal.json`` beside the goal image, as ``make-demos`` writes), the
goal image, and an evaluation filmstrip of the arm.

Real cameras: videos and the goal photo may have any size and aspect: every frame is centre-
cropped to a square and resized to the model's input (:func:`teachbot.perception.video.resize_frame`).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from teachbot.io import atomic_write_json, atomic_write_text
from teachbot.perception.video import VideoError, list_videos, read_video, write_image

MIN_GOAL_SIDE = 32  # [px] a smaller goal image cannot show the arm's pose
MAX_ASPECT = 3.0  # a wider/taller goal image would lose > 2/3 of itself to the centre crop


def min_frames_for(pos_margin_final: float) -> int:
    """Frames a video needs so that the final positive margin is at least one frame."""
    return max(3, math.ceil(1.0 / pos_margin_final))


def check_videos(folder: str | Path, min_frames: int) -> list[Path]:
    """The video files of ``folder``; a VideoError naming the file if one is unreadable or too short."""
    files = list_videos(folder)
    for f in files:
        n = len(read_video(f, 16))
        if n < min_frames:
            raise VideoError(
                f"video file {str(f)!r} has {n} frames; time-contrastive training with the final positive "
                f"margin needs >= {min_frames} (record a longer demo, or --set pos_margin_final=...)"
            )
    return files


def read_goal_image(path: str | Path, size: int) -> np.ndarray:
    """The goal photo as (size, size, 3) RGB uint8 (centre-crop + resize); VideoError naming the file
    if it cannot be read, is smaller than MIN_GOAL_SIDE, or more elongated than MAX_ASPECT."""
    import cv2

    from teachbot.perception.video import VIDEO_SUFFIXES, resize_frame

    p = Path(path)
    if not p.is_file():
        raise VideoError(f"goal image {str(p)!r} does not exist")
    if p.suffix.lower() in VIDEO_SUFFIXES:
        img = read_video(p, None)[-1]
    else:
        raw = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        if raw is None or raw.size == 0:
            raise VideoError(f"goal image {str(p)!r} cannot be read by OpenCV (not an image, or corrupt)")
        if raw.ndim == 3 and raw.shape[2] not in (1, 3, 4):
            raise VideoError(f"goal image {str(p)!r} has {raw.shape[2]} channels; need grey, RGB or RGBA")
        if np.issubdtype(raw.dtype, np.integer) and raw.dtype != np.uint8:  # 16-bit PNG/TIFF: to 8 bits
            top = max(float(np.iinfo(raw.dtype.name).max), 1.0)
            raw = (raw.astype(np.float64) * 255.0 / top).astype(np.uint8)
        elif raw.dtype != np.uint8:  # a float image (32-bit TIFF, EXR): values in [0, 1]
            raw = (np.clip(np.nan_to_num(raw.astype(np.float64)), 0.0, 1.0) * 255.0).round().astype(np.uint8)
        if raw.ndim == 2 or raw.shape[2] == 1:
            img = cv2.cvtColor(raw.reshape(raw.shape[:2]), cv2.COLOR_GRAY2RGB)
        elif raw.shape[2] == 4:
            img = cv2.cvtColor(raw, cv2.COLOR_BGRA2RGB)
        else:
            img = cv2.cvtColor(raw, cv2.COLOR_BGR2RGB)
    h, w = img.shape[:2]
    if min(h, w) < MIN_GOAL_SIDE:
        raise VideoError(
            f"goal image {str(p)!r} is {w}x{h} px: too small (need >= {MIN_GOAL_SIDE} px a side)"
        )
    if max(h, w) / min(h, w) > MAX_ASPECT:
        raise VideoError(
            f"goal image {str(p)!r} is {w}x{h} px: aspect {max(h, w) / min(h, w):.1f} > {MAX_ASPECT} "
            "(the centre crop would drop most of it)"
        )
    return resize_frame(img, size)


def filmstrip(
    env: Any, agent: Any, path: Path, seed: int, frames: int = 8, size: int = 128
) -> dict[str, Any]:
    """One noise-free evaluation episode, ``frames`` snapshots of the arm (a larger render) in a PNG."""
    import matplotlib.pyplot as plt

    from teachbot.perception.demos import ArmCamera
    from teachbot.plots import savefig

    base = env.unwrapped
    cam = ArmCamera(base.robot, size)
    obs, info = env.reset(seed=seed)
    agent.reset()
    T = int(base.max_episode_steps)
    keep = set(np.linspace(0, T, frames).round().astype(int).tolist())
    shots, dist = [], []
    for t in range(T + 1):
        if t in keep:
            shots.append((t, cam(), float(info.get("distance", np.nan))))
        if t == T:
            break
        obs, _, term, trunc, info = env.step(agent.act(obs, explore=False))
        dist.append(float(info.get("distance", np.nan)))
        if term or trunc:
            shots.append((t + 1, cam(), dist[-1]))
            break
    fig, ax = plt.subplots(1, len(shots), figsize=(1.6 * len(shots), 2.0))
    for a, (t, img, d) in zip(np.atleast_1d(ax), shots):
        a.imshow(img)
        a.set_title(f"step {t}\n{d * 100:.1f} cm" if np.isfinite(d) else f"step {t}", fontsize=7)
        a.axis("off")
    fig.suptitle("evaluation episode (true tool-goal distance)", fontsize=8)
    savefig(fig, path)
    return {"final_distance_m": dist[-1] if dist else float("nan"), "steps": len(dist)}


def curves_figure(eps: list[dict[str, str]], evs: list[dict[str, str]], path: Path, title: str) -> None:
    import matplotlib.pyplot as plt

    from teachbot.pipelines.perception_run import column
    from teachbot.plots import savefig

    fig, ax = plt.subplots(1, 3, figsize=(13, 3.6))
    x, y = np.asarray(column(eps, "step")), np.asarray(column(eps, "return"))
    ax[0].plot(x, y, color="tab:blue", alpha=0.35, label="training episode")
    k = min(5, len(y))
    if k:
        ax[0].plot(x[k - 1 :], np.convolve(y, np.ones(k) / k, "valid"), color="navy", label=f"mean of {k}")
    ax[0].set(xlabel="env steps", ylabel="episode return (sum of latent reward)", title="reward (Fig. 11)")
    vs = column(evs, "step")
    ax[1].plot(
        vs, np.asarray(column(evs, "final_distance_mean")) * 100, "o-", color="tab:orange", label="eval mean"
    )
    ax[1].axhline(4, ls="--", color="0.5", lw=0.8, label="4 cm")
    ax[1].set(xlabel="env steps", ylabel="true final tool-goal error [cm]", title="true error (evaluation)")
    ax[2].plot(vs, column(evs, "success_rate"), "s-", color="tab:green", label="within 4 cm")
    ax[2].set(xlabel="env steps", ylabel="fraction of eval episodes", ylim=(-0.05, 1.05), title="success")
    for a in ax:
        a.legend(fontsize=7)
    fig.suptitle(title, fontsize=9)
    savefig(fig, path)


#: ``pets-head``: PETS planning in the joint state with a learned joints -> embedding head
LEARNERS = ("ddpg", "pets", "pets-head")
#: what ``teach`` runs with no ``--learner``: pets-head, the learner whose success held at the end
#: of training in the registered teach runs (median 0.9 at 1,500 env steps; DDPG + HER 0.0 at 3,000,
#: docs/reproduction/teaching-real-robots.md)
DEFAULT_LEARNER = "pets-head"
#: learner env steps with no ``--steps``
DEFAULT_STEPS = {"ddpg": 3000, "pets": 1500, "pets-head": 1500}
#: what the reward compares: the arm's pose (default), the tool point, or embeddings (the paper's)
GOAL_SPACES = ("pose", "tool", "embedding")
DEFAULT_GOAL_SPACE = "pose"
#: [m] half the training episodes aim this close to the goal estimate, so the arm looks around it
EXPLORE = 0.05
#: pets-head on the tool or pose goals: the planner's base-facing term (``yaw_cost``, the arm preset's
#: weight, configs/arm-reach-demo.toml): from a start turned far the other way about joint 1, folding
#: the arm in towards the base is otherwise a local minimum of the planner's summed distance
HEAD_OVERRIDES = {"agent.yaw_cost": 1.0}


def resolve_perception(path: str | Path) -> Path:
    """The perception model of ``--perception``: a model file, or a folder holding one (a ``teach``
    run: ``RUN/perception/model.pt``; a ``perception train`` run: ``RUN/model.pt``)."""
    p = Path(path)
    for cand in (p, p / "perception" / "model.pt", p / "model.pt"):
        if cand.is_file():
            return cand
    raise VideoError(
        f"perception {str(p)!r}: no model file there (give a model.pt, a `perception train` folder or a "
        "`teach` run folder)"
    )


def teach(
    videos: str | Path | None,
    goal: str | Path,
    out: str | Path,
    learner: str = DEFAULT_LEARNER,
    steps: int | None = None,
    seed: int = 0,
    emb: Any = None,
    tcn: Any = None,
    holdout: int = 2,
    eval_every: int | None = None,
    eval_episodes: int = 10,
    learner_overrides: dict[str, Any] | None = None,
    progress: bool = True,
    perception: str | Path | None = None,
    goal_space: str = DEFAULT_GOAL_SPACE,
) -> dict[str, Any]:
    """The whole pipeline; returns (and writes to ``out/report.json``) the summary.

    ``perception``: a trained perception model (file or run folder, :func:`resolve_perception`) to
    use instead of training one on ``videos`` (then ``videos`` may be None): the paper's workflow of
    training the perception once and giving a new goal image each time.

    ``goal_space``: ``pose`` (default): the goals are the arm's pose (joint 3, joint 4 and the tool,
    from the joint readings through the kinematics) and the pose seen in the goal image, read by the
    perception model's arm base and refined on the robot's own frames
    (:mod:`teachbot.perception.calibrate`; the frames are kept in ``out/calibration.npz``); the
    reward is minus the distance of the tool alone, and ``pets-head`` plans on the distance over the
    whole pose (the posture the photo shows: the arm is redundant); ``tool`` the goals are the tool
    position alone; ``embedding`` is the paper's latent distance to the goal
    image. Every way, the goal comes from the goal image alone."""
    from teachbot.perception.pipeline import train_from_videos
    from teachbot.perception.tcn import TCNConfig
    from teachbot.pipelines.perception_run import REWARD, train_one

    if learner not in LEARNERS:
        raise ValueError(f"learner={learner!r}: must be one of {', '.join(LEARNERS)}")
    if goal_space not in GOAL_SPACES:
        raise ValueError(f"goal_space={goal_space!r}: must be one of {', '.join(GOAL_SPACES)}")
    from teachbot.perception.model import EmbeddingConfig

    emb = emb or default_embedding()
    tcn = tcn or TCNConfig()
    steps = int(steps or DEFAULT_STEPS[learner])
    out = Path(out)
    c0, t0 = time.process_time(), time.perf_counter()
    assert isinstance(emb, EmbeddingConfig)
    model_file = None
    if perception is not None:
        from teachbot.perception.model import load_model

        model_file = resolve_perception(perception)
        try:
            emb = load_model(model_file).cfg
        except Exception as e:  # a corrupt or foreign file: named, not a traceback
            raise VideoError(f"perception model {str(model_file)!r} cannot be loaded: {e}") from None
    elif videos is None:
        raise VideoError("give --videos (to train the perception) or --perception (a trained one)")
    else:
        check_videos(videos, min_frames_for(tcn.pos_margin_final))
    if goal_space != "embedding" and emb.base != "arm":
        raise VideoError(
            f"the tool-space reward needs a perception model on the pre-trained arm base (base=arm); this "
            f"one has base={emb.base!r}: use the keypoints embedding, or the embedding reward"
        )
    goal_img = read_goal_image(goal, emb.image_size)
    out.mkdir(parents=True, exist_ok=True)
    calibration = out / "calibration.npz"
    calibration.unlink(missing_ok=True)  # an earlier run's frames may come from another base
    write_image(out / "goal.png", goal_img)
    beside = Path(goal).with_suffix(".json")
    goal_xyz = None
    if beside.is_file():  # the true goal position, for reporting only (make-demos writes it)
        shutil.copyfile(beside, out / "goal.json")
        goal_xyz = json.loads(beside.read_text()).get("goal_xyz")
    if model_file is not None:
        m = {"model": str(model_file), "embedding_config": asdict(emb), "reused": True}
        if progress:
            print(f"perception: using the trained model {model_file} (no perception training)", flush=True)
    else:
        if progress:
            print(f"perception: training on the videos in {videos}", flush=True)
        assert videos is not None  # checked above
        m = train_from_videos(videos, out / "perception", emb, tcn, holdout=holdout, progress=progress)
    c1 = time.process_time()
    # the reward comes from the images only (goal.json is for the report's true error, never the learner);
    # --learner-set env.reward=squared gives Teaching Real Robots' -||.||^2
    env_kwargs = {
        "model": m["model"],
        "goal_image": str(out / "goal.png"),
        "start_mode": "random",
        "reward": REWARD,
        "goal_space": goal_space,
    }
    if goal_space != "embedding":
        env_kwargs["calibration"] = str(calibration)
        env_kwargs["explore"] = EXPLORE
    ev = eval_every or max(steps // 6, 50)
    starts = min(250, steps // 4)
    if progress:
        print(
            f"learner: {learner}, {steps} env steps on arm-reach-image (evaluation every {ev} steps, "
            f"{eval_episodes} episodes)",
            flush=True,
        )
    r = train_one(
        learner,
        out / learner,
        seed,
        env_kwargs,
        steps,
        ev,
        eval_episodes,
        starts,
        {
            **(HEAD_OVERRIDES if learner == "pets-head" and goal_space != "embedding" else {}),
            **(learner_overrides or {}),
        },
        progress=progress,
    )
    c2 = time.process_time()
    if progress:
        print("evaluation filmstrip and report", flush=True)
    film = filmstrip(r["eval_env"], r["agent"], out / "filmstrip.png", seed=10_000 + seed)
    estimate = None
    calib = getattr(r["env"].unwrapped.task, "calibration", None)
    if calib is not None:
        calib.sync()
        calib.refine()
        estimate = {"tool_m": calib.tool.tolist(), "pose_m": calib.estimate.tolist(), "frames": len(calib),
                    "match": calib.match}  # fmt: skip
        if goal_xyz is not None:  # reporting only: how far the image's estimate is from the truth
            estimate["error_m"] = float(np.linalg.norm(np.asarray(estimate["tool_m"]) - np.asarray(goal_xyz)))
    r["env"].close()
    r["eval_env"].close()
    from teachbot.pipelines.perception_run import column

    evs = r["evals"]
    curves_figure(r["episodes"], evs, out / "curves.png", f"teach: {learner}, seed {seed}, {steps} env steps")
    summary = {
        "videos": str(videos),
        "goal": str(goal),
        "goal_xyz": goal_xyz,
        "learner": learner,
        "seed": seed,
        "env_steps": steps,
        "goal_space": goal_space,
        "goal_estimate": estimate,
        "perception": {
            k: m.get(k)
            for k in (
                "spearman_after_mean",
                "spearman_after_min",
                "train_cpu_seconds",
                "model",
                "eval_videos",
                "reused",
            )
        },
        "eval_step": column(evs, "step"),
        "eval_final_distance_m": column(evs, "final_distance_mean"),
        "eval_success_rate": column(evs, "success_rate"),
        "eval_latent_return": column(evs, "return_mean"),
        "selected_by_latent_return": _selected_eval(evs),
        "final_success_rate": column(evs, "success_rate")[-1] if evs else float("nan"),
        "final_distance_m": column(evs, "final_distance_mean")[-1] if evs else float("nan"),
        "final_distance_worst_m": column(evs, "final_distance_max")[-1] if evs else float("nan"),
        "eval_episodes": eval_episodes,
        "filmstrip": film,
        "cpu_seconds": {"perception": c1 - c0, "learner": c2 - c1, "total": time.process_time() - c0},
        "wall_seconds": time.perf_counter() - t0,
        "loadavg": list(os.getloadavg()),
        "embedding_config": m["embedding_config"],
    }
    atomic_write_json(out / "report.json", summary)
    write_report(out, summary)
    return summary


def default_embedding() -> Any:
    """The perception default of ``teach`` (the registered winner of docs/reproduction/teaching-real-robots.md)."""
    from teachbot.perception.model import EmbeddingConfig

    # The base is the one pre-trained over the whole front workspace: its coarse reading of the
    # goal image is what the search for the goal pose starts from (5.1 vs 6.0 cm off at a goal 69
    # degrees to the right; 0.8-3.5 vs 2.1-7.7 cm over six development goals for its probe twin).
    # Above it, the pose layer beside 0.1 x a TCN-trained linear layer: the registered perception
    # test's winner (docs/reproduction/teaching-real-robots.md), which --reward embedding uses.
    return EmbeddingConfig(
        base="arm",
        base_weights="workspace",
        head="pose_linear",
        embedding_dim=25,
        linear_weight=0.1,
        normalize=False,
    )


def _estimate_line(s: dict[str, Any]) -> str:
    e = s.get("goal_estimate")
    if not e:
        return ""
    where = ", ".join(f"{c:.3f}" for c in e["tool_m"])
    off = f", {e['error_m'] * 100:.1f} cm from the true goal" if "error_m" in e else ""
    return (
        f"- **Goal seen in the image**: tool at ({where}) m{off} (the arm's own frame that best matches "
        f"the goal image, of {e['frames']})."
    )


def _reward_words(s: dict[str, Any]) -> str:
    space = s.get("goal_space", "embedding")
    if space == "pose":
        return (
            "reward = minus the distance from the tool (joint readings) to the tool in the pose read in the "
            "goal image; the goals carry the whole pose (joints 3, 4 and the tool), and pets-head plans on "
            "the distance over all of it (the posture the photo shows); the true goal position is never used."
        )
    if space == "tool":
        return (
            "reward = minus the distance from the tool (joint readings) to the goal's tool position "
            "read in the goal image; the true goal position is never used."
        )
    return "the reward comes from the images only (latent distance to the goal image)."


def _selected_eval(evs: list[dict[str, str]]) -> dict[str, float] | None:
    """The evaluation with the highest mean *latent* return (a choice that needs no true state)."""
    from teachbot.pipelines.perception_run import column

    ret = np.asarray(column(evs, "return_mean"), float)
    if not len(ret) or np.all(np.isnan(ret)):
        return None
    i = int(np.nanargmax(ret))
    return {
        k: column(evs, c)[i]
        for k, c in (
            ("step", "step"),
            ("success_rate", "success_rate"),
            ("final_distance_m", "final_distance_mean"),
        )
    }


def write_report(out: Path, s: dict[str, Any]) -> Path:
    """``report.md``: its first lines say the goal, the success and the final distance."""
    d = s["eval_final_distance_m"]
    known = s["goal_xyz"] is not None and bool(d)
    sel = s.get("selected_by_latent_return")
    goal = (
        f"tool at ({', '.join(f'{c:.3f}' for c in s['goal_xyz'])}) m in the arm's base frame"
        if s["goal_xyz"] is not None
        else "true position unknown (no goal.json beside the goal image)"
    )
    p = s["perception"]
    if p.get("reused"):
        perception = f"Perception: the trained model `{p['model']}` (no perception training in this run)."
    else:
        perception = (
            f"Perception: trained on `{s['videos']}`; held-out Spearman(reward, frame index) mean "
            f"{p['spearman_after_mean']:.3f}, min {p['spearman_after_min']:.3f} (`perception/report.md`)."
        )
    lines = [
        f"# teach: {s['learner']} learned the goal image (seed {s['seed']})",
        "",
        f"- **Goal**: `{s['goal']}` — {goal}.",
        (
            f"- **Success**: {s['final_success_rate'] * 100:.0f} % of {s.get('eval_episodes', '')} evaluation "
            f"episodes end within 4 cm of the goal (final evaluation, step {s['eval_step'][-1]:.0f})."
            if known
            else "- **Success**: not measurable without the goal's true position (the learner never needs it)."
        ),
        (
            f"- **Final distance**: mean {d[-1] * 100:.1f} cm, worst {s.get('final_distance_worst_m', float('nan')) * 100:.1f} cm "
            "(true tool-to-goal distance at the end of each evaluation episode)."
            if known
            else ""
        ),
        (
            f"- Evaluation with the highest latent return (chosen without the true position): step "
            f"{sel['step']:.0f}, {sel['success_rate'] * 100:.0f} % within 4 cm, mean {sel['final_distance_m'] * 100:.1f} cm."
            if known and sel
            else ""
        ),
        _estimate_line(s),
        "",
        "![goal](goal.png) ![filmstrip](filmstrip.png)",
        "",
        "![curves](curves.png)",
        "",
        perception,
        "",
        f"Learner: {s['learner']}, {s['env_steps']} env steps; {_reward_words(s)}",
        "",
        f"CPU: perception {s['cpu_seconds']['perception']:.0f} s, learner {s['cpu_seconds']['learner']:.0f} s, "
        f"total {s['cpu_seconds']['total']:.0f} s (this process); wall {s['wall_seconds']:.0f} s at load average "
        f"{s['loadavg'][0]:.1f}.",
        "",
    ]
    return atomic_write_text(out / "report.md", "\n".join(line for line in lines if line is not None))
