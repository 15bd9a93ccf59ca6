"""Figures 5-6 of Teaching Real Robots: the latent space in 2-D (PCA) coloured by time, and the reward
r(x_t) = -||y(x_t) - y(x_last)||^2 over time for each video, for one model (drawn before and after
training)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from teachbot.perception.model import EmbeddingNet
from teachbot.perception.tcn import embed, latent_reward


def pca_2d(y: np.ndarray) -> np.ndarray:
    """Project (N, E) onto its two leading principal components (SVD of the centred data)."""
    c = y - y.mean(axis=0, keepdims=True)
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    return c @ vt[:2].T


def latent_and_reward_figure(
    model: EmbeddingNet,
    videos: Sequence[np.ndarray],
    names: Sequence[str],
    title: str,
    path: str | Path,
    max_videos: int = 8,
) -> Path:
    """Left: PCA of all frames' embeddings, colour = normalised time. Right: reward vs time."""
    import matplotlib.pyplot as plt

    from teachbot.plots import savefig

    vids = list(videos)[:max_videos]
    ys = [embed(model, v) for v in vids]
    proj = pca_2d(np.concatenate(ys))
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    start = 0
    sc = None
    for y in ys:
        p = proj[start : start + len(y)]
        start += len(y)
        ax[0].plot(p[:, 0], p[:, 1], color="0.8", lw=0.6, zorder=1)
        sc = ax[0].scatter(p[:, 0], p[:, 1], c=np.linspace(0, 1, len(y)), cmap="viridis", s=8, zorder=2)
    if sc is not None:
        cb = fig.colorbar(sc, ax=ax[0], label="time (fraction of the video)")
        # the colour axis's own name (plots.figure_problems asks every axes for one)
        cb.ax.set_xlabel("t / T", fontsize=7)
    ax[0].set(title=f"{title}: latent space (PCA)", xlabel="PC 1", ylabel="PC 2")
    for y, n in zip(ys, names):
        r = latent_reward(y, y[-1])
        ax[1].plot(np.arange(len(r)), r, label=n, lw=1)
    ax[1].set(title=f"{title}: reward to the last frame", xlabel="frame", ylabel="r = -||y - y_goal||^2")
    if len(vids) <= 8:
        ax[1].legend(fontsize=6)
    fig.tight_layout()
    return savefig(fig, path)


def loss_figure(hist: dict[str, list[float]], path: str | Path) -> Path:
    import matplotlib.pyplot as plt

    from teachbot.plots import savefig

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.4))
    loss = np.asarray(hist["loss"])
    k = max(1, min(25, len(loss) // 10))
    ax[0].plot(loss, alpha=0.3, label="loss")
    ax[0].plot(np.arange(k - 1, len(loss)), np.convolve(loss, np.ones(k) / k, "valid"), label=f"mean of {k}")
    ax[0].set(xlabel="step", ylabel="triplet hinge loss", title="time-contrastive training")
    ax[0].legend()
    ax[1].plot(hist["pos_margin"], label="positive margin")
    ax[1].plot(hist["neg_margin"], label="negative margin")
    ax[1].plot(hist["active"], alpha=0.4, label="violated triplets")
    ax[1].set(xlabel="step", ylabel="fraction", title="margin schedule")
    ax[1].legend()
    return savefig(fig, path)
