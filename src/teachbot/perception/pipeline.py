"""``teachbot perception train``: a folder of videos -> a trained embedding model + a run report.

The run directory holds ``model.pt`` (weights only), ``metrics.json`` (Spearman rho of reward vs
frame index on held-out videos, untrained vs trained; training time; load average), the
figures ``plots/before.png``, ``plots/after.png`` (Teaching Real Robots Figs 5-6), ``plots/loss.png``,
``goal.png`` (the last frame of the first video: a ready goal image) and ``report.md``.
"""

from __future__ import annotations

import os
import platform
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from teachbot.io import atomic_write_json, atomic_write_text
from teachbot.perception.model import EmbeddingConfig, build_model, save_model
from teachbot.perception.report import latent_and_reward_figure, loss_figure
from teachbot.perception.tcn import TCNConfig, spearman_to_time, train_tcn
from teachbot.perception.video import read_folder, write_image


def split_holdout(n: int, holdout: int) -> tuple[list[int], list[int]]:
    """Train/held-out indices: the last ``holdout`` videos (sorted by name) are held out; at least
    one video is always kept for training."""
    h = max(0, min(holdout, n - 1))
    return list(range(n - h)), list(range(n - h, n))


def train_from_videos(
    videos_dir: str | Path,
    out_dir: str | Path,
    emb: EmbeddingConfig,
    tcn: TCNConfig,
    holdout: int = 2,
    model_path: str | Path | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    import torch

    out = Path(out_dir)
    (out / "plots").mkdir(parents=True, exist_ok=True)
    videos, names = read_folder(videos_dir, emb.image_size, min_frames=3)
    tr, ho = split_holdout(len(videos), holdout)
    train_v, train_n = [videos[i] for i in tr], [names[i] for i in tr]
    held_v, held_n = [videos[i] for i in ho], [names[i] for i in ho]
    eval_v, eval_n, eval_kind = (
        (held_v, held_n, "held-out") if held_v else (train_v, train_n, "training (no held-out video)")
    )
    torch.set_num_threads(tcn.threads)
    model = build_model(emb, seed=tcn.seed)
    rho_before = spearman_to_time(model, eval_v)
    latent_and_reward_figure(model, eval_v, eval_n, "before training", out / "plots" / "before.png")
    anchor, anchor_cpu = None, 0.0
    if emb.head == "pose_ft" and tcn.anchor_weight > 0:  # rendered random poses keep the pose metric
        import time

        from teachbot.perception.pretrain import PretrainConfig, render_dataset

        c0 = time.process_time()
        anchor = render_dataset(PretrainConfig(poses=tcn.anchor_poses), progress=progress)
        anchor_cpu = time.process_time() - c0
    hist = train_tcn(model, train_v, tcn, progress=progress, anchor=anchor)
    rho_after = spearman_to_time(model, eval_v)
    rho_train = spearman_to_time(model, train_v)
    latent_and_reward_figure(model, eval_v, eval_n, "after training", out / "plots" / "after.png")
    trained = len(hist["loss"]) > 0  # head=pose: the pre-trained embedding, nothing trained here
    if trained:
        loss_figure(hist, out / "plots" / "loss.png")
    mpath = Path(model_path) if model_path else out / "model.pt"
    metrics = {
        "videos_dir": str(videos_dir),
        "train_videos": train_n,
        "eval_videos": eval_n,
        "eval_kind": eval_kind,
        "frames_per_video": [len(v) for v in videos],
        "spearman_before": rho_before,
        "spearman_after": rho_after,
        "spearman_train_after": rho_train,
        "spearman_before_mean": float(np.mean(rho_before)),
        "spearman_after_mean": float(np.mean(rho_after)),
        "spearman_after_min": float(np.min(rho_after)),
        "train_seconds": hist["train_seconds"],
        "train_cpu_seconds": hist["train_cpu_seconds"],
        "anchor_render_cpu_seconds": anchor_cpu,
        "final_loss": float(np.mean(hist["loss"][-20:])) if trained else float("nan"),
        # a collapsed embedding (every frame alike) keeps the hinge at alpha; its Spearman values
        # would rank float noise, so they must not be read as a result
        "collapsed": trained and bool(np.mean(hist["loss"][-20:]) >= 0.95 * tcn.alpha),
        "plateau_steps": int(np.argmax(np.asarray(hist["loss"]) < 0.9 * tcn.alpha))
        if np.any(np.asarray(hist["loss"]) < 0.9 * tcn.alpha)
        else len(hist["loss"]),
        "loadavg": list(os.getloadavg()),
        "cpu": platform.processor() or platform.machine(),
        "torch_threads": tcn.threads,
        "model": str(mpath),
        "embedding_config": asdict(emb),
        "tcn_config": asdict(tcn),
    }
    save_model(
        mpath, model, meta={k: metrics[k] for k in ("spearman_after_mean", "train_seconds", "videos_dir")}
    )
    write_image(out / "goal.png", videos[0][-1])
    atomic_write_json(out / "metrics.json", metrics)
    atomic_write_json(out / "history.json", {k: v for k, v in hist.items() if k != "config"})
    write_report(out, metrics)
    return metrics


def write_report(out: Path, m: dict[str, Any]) -> Path:
    fmt = ", ".join
    lines = [
        "# Perception run: time-contrastive embedding",
        "",
        f"Videos: `{m['videos_dir']}` — {len(m['train_videos'])} for training, {len(m['eval_videos'])} "
        f"{m['eval_kind']} for evaluation; frames per video {m['frames_per_video']}.",
        "",
        "| metric | untrained | trained |",
        "|---|---|---|",
        f"| Spearman rho(reward, frame index), mean over {m['eval_kind']} videos | {m['spearman_before_mean']:.3f} "
        f"| {m['spearman_after_mean']:.3f} |",
        f"| per video | {fmt(f'{r:.3f}' for r in m['spearman_before'])} | {fmt(f'{r:.3f}' for r in m['spearman_after'])} |",
        "",
        f"Training: {m['tcn_config']['steps']} steps x {m['tcn_config']['batch_size']} triplets in "
        f"{m['train_seconds']:.1f} s wall, {m.get('train_cpu_seconds', float('nan')):.1f} s process CPU "
        f"({m['torch_threads']} thread(s), load average "
        f"{m['loadavg'][0]:.2f}); final hinge loss {m['final_loss']:.4f}. Model: `{m['model']}`.",
        "",
        "Reward r(x_t) = -||y(x_t) - y(x_goal)||^2 with the goal = each video's last frame; it should rise "
        "monotonically to 0 (Teaching Real Robots §2.4).",
        "",
        (
            "**WARNING: training collapsed (the loss stayed at alpha: every frame embeds alike); the Spearman "
            "values above rank float noise. Retrain with another seed or more steps.**"
            if m["collapsed"]
            else ""
        ),
        "",
        "## Before training (Teaching Real Robots, Fig. 5)",
        "",
        "![before](plots/before.png)",
        "",
        "## After training (Teaching Real Robots, Fig. 6)",
        "",
        "![after](plots/after.png)",
        "",
        "## Loss and margin schedule",
        "",
        "![loss](plots/loss.png)",
        "",
    ]
    return atomic_write_text(out / "report.md", "\n".join(lines))
