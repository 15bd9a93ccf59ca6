"""Time-contrastive training of the embedding (Teaching Real Robots §2.4, "Time Contrastive Training").

The embedding should satisfy ||y(a) - y(p)||^2 + alpha <= ||y(a) - y(n)||^2 for each triplet, so
the loss is the hinge

    L = mean_i max(0, alpha + ||y(x_i^a) - y(x_i^p)||^2 - ||y(x_i^a) - y(x_i^n)||^2).

The seed prints ``min(0, ...)``, which is a typo: minimising min(0, .) would push every triplet to
be *violated* without bound. The hinge ``max(0, ...)`` (Schroff et al.'s FaceNet loss, which the
seed cites as [17]) is what is implemented here.

The reward of §2.4 is r(x) = -||y(x) - y(x_target)||^2 (:func:`latent_reward`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch

from teachbot.config import check, field
from teachbot.interrupt import raise_if_signalled
from teachbot.perception.model import EmbeddingNet
from teachbot.perception.triplets import (
    MarginSchedule,
    TripletSampler,
    augment,
    multiscale_margins,
    to_tensor,
)


@dataclass(frozen=True)
class TCNConfig:
    steps: int = field(800, "gradient steps (one batch of triplets each)")
    batch_size: int = field(32, "triplets per step")
    lr: float = field(1e-3, "Adam learning rate")
    alpha: float = field(0.2, "hinge margin alpha in the embedding space")
    pos_margin: float = field(0.05, "initial positive margin, fraction of the video length")
    pos_margin_final: float = field(0.03, "final positive margin")
    neg_margin: float = field(0.4, "initial negative margin, fraction of the video length")
    neg_margin_final: float = field(0.1, "final negative margin")
    margin_every: int = field(100, "steps between margin updates ('updated every while')")
    margin_decay: float = field(0.8, "factor applied to both margins at each update (down to the finals)")
    multiscale: float = field(
        0.0, "fraction of each batch with random wide margins (pos U(pos_final, .3), neg 2 pos)"
    )
    jitter: float = field(0.3, "colour jitter strength (brightness/contrast/saturation in 1 +- jitter)")
    rotation: float = field(10.0, "random rotation range in degrees (+-)")
    anchor_weight: float = field(
        10.0,
        "head=pose_ft: weight w of the pose-regression anchor, w * MSE of the pose layer on rendered "
        "random poses (keeps the metric structure while TCN orders the demos)",
    )
    anchor_poses: int = field(2000, "head=pose_ft: randomized renders of random poses for the anchor")
    anchor_batch: int = field(64, "head=pose_ft: anchor images per step")
    seed: int = field(0, "seed of the model init, triplet sampling and augmentation")
    threads: int = field(1, "torch CPU threads")
    device: str = field("auto", "auto (CUDA if present) | cpu | cuda; the trained model returns on the CPU")

    def __post_init__(self) -> None:
        check(self.steps > 0, "steps", self.steps, "must be > 0")
        check(self.batch_size > 0, "batch_size", self.batch_size, "must be > 0")
        check(self.lr > 0, "lr", self.lr, "must be > 0")
        check(self.alpha >= 0, "alpha", self.alpha, "must be >= 0")
        check(
            0 < self.pos_margin < self.neg_margin <= 1,
            "neg_margin",
            (self.pos_margin, self.neg_margin),
            "need 0 < pos_margin < neg_margin <= 1",
        )
        check(
            0 < self.pos_margin_final < self.neg_margin_final,
            "neg_margin_final",
            (self.pos_margin_final, self.neg_margin_final),
            "need 0 < pos_margin_final < neg_margin_final",
        )
        check(0 <= self.multiscale <= 1, "multiscale", self.multiscale, "must be in [0, 1]")
        check(0 < self.margin_decay <= 1, "margin_decay", self.margin_decay, "must be in (0, 1]")
        check(self.anchor_weight >= 0, "anchor_weight", self.anchor_weight, "must be >= 0")
        check(
            self.anchor_poses >= 10 and self.anchor_batch > 0,
            "anchor_poses",
            (self.anchor_poses, self.anchor_batch),
            "need anchor_poses >= 10 and anchor_batch > 0",
        )

    def schedule(self) -> MarginSchedule:
        return MarginSchedule(
            self.pos_margin,
            self.pos_margin_final,
            self.neg_margin,
            self.neg_margin_final,
            self.margin_every,
            self.margin_decay,
        )


def triplet_loss(ya: torch.Tensor, yp: torch.Tensor, yn: torch.Tensor, alpha: float) -> torch.Tensor:
    """mean max(0, alpha + ||ya - yp||^2 - ||ya - yn||^2); ya, yp, yn are (B, E).

    The seed writes min(0, ...): a typo for this hinge (see the module docstring).
    """
    d_pos = (ya - yp).pow(2).sum(-1)
    d_neg = (ya - yn).pow(2).sum(-1)
    return torch.clamp(alpha + d_pos - d_neg, min=0.0).mean()


@torch.no_grad()
def embed(model: EmbeddingNet, frames: np.ndarray, batch: int = 256) -> np.ndarray:
    """(T, H, W, 3) uint8 -> (T, E) float32 embeddings (eval mode, no augmentation)."""
    was = model.training
    model.eval()
    dev = next(model.parameters()).device
    out = [
        model(to_tensor(frames[i : i + batch]).to(dev)).cpu().numpy() for i in range(0, len(frames), batch)
    ]
    model.train(was)
    return np.concatenate(out).astype(np.float32)


def latent_reward(y: np.ndarray, y_goal: np.ndarray) -> np.ndarray:
    """r = -||y - y_goal||^2 over the last axis (Teaching Real Robots §2.4)."""
    return -np.sum((np.asarray(y) - np.asarray(y_goal)) ** 2, axis=-1)


def video_rewards(model: EmbeddingNet, video: np.ndarray, goal: np.ndarray | None = None) -> np.ndarray:
    """Reward of every frame of ``video`` w.r.t. ``goal`` (default: the video's last frame)."""
    y = embed(model, video)
    yg = embed(model, goal[None])[0] if goal is not None else y[-1]
    return latent_reward(y, yg)


def spearman_to_time(model: EmbeddingNet, videos: Sequence[np.ndarray]) -> list[float]:
    """Per video: Spearman rho between the reward (goal = its last frame) and the frame index."""
    from scipy.stats import spearmanr

    out = []
    for v in videos:
        r = video_rewards(model, v)
        out.append(float(spearmanr(np.arange(len(r)), r).statistic))
    return out


def train_tcn(
    model: EmbeddingNet,
    videos: Sequence[np.ndarray],
    cfg: TCNConfig,
    progress: bool = False,
    callback: Callable[[int, dict[str, float]], None] | None = None,
    anchor: tuple[np.ndarray, np.ndarray] | None = None,
) -> dict[str, Any]:
    """Train ``model`` in place on ``videos`` ((T_i, H, W, 3) uint8 each, already at model size).

    ``anchor``: (frames (N, S, S, 3) uint8, pose targets (N, 9)) of rendered random poses
    (:func:`teachbot.perception.pretrain.render_dataset`); with it the loss adds
    ``cfg.anchor_weight`` x the MSE of the base's pose layer on a batch of them (colour jitter, no
    rotation: a rotated image would not show its target pose). Used by ``head=pose_ft``.

    Returns a history dict: per-step loss, fraction of active (violated) triplets, margins, and
    the wall-clock and process-CPU training times.
    """
    from tqdm import tqdm

    torch.set_num_threads(cfg.threads)
    size = model.cfg.image_size
    for i, v in enumerate(videos):
        if v.shape[1:] != (size, size, 3):
            raise ValueError(f"video {i} has frames {v.shape[1:]}, the model expects ({size}, {size}, 3)")
    rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, 11]))
    gen = torch.Generator().manual_seed(cfg.seed + 1)
    sampler = TripletSampler([len(v) for v in videos], rng)
    sched = cfg.schedule()
    hist: dict[str, list[float]] = {"loss": [], "active": [], "pos_margin": [], "neg_margin": []}
    if anchor is not None:
        if len(anchor[0]) != len(anchor[1]) or anchor[0].shape[1:] != (size, size, 3):
            raise ValueError(
                f"anchor: frames {anchor[0].shape} and targets {np.shape(anchor[1])} do not match a "
                f"({size}, {size}, 3) model"
            )
        hist["anchor_mse"] = []
    t0, c0 = time.perf_counter(), time.process_time()
    params = model.trainable_parameters()
    if not params:  # e.g. head=pose: the pre-trained embedding is used as it is
        model.eval()
        return {**hist, "train_seconds": 0.0, "train_cpu_seconds": 0.0, "config": asdict(cfg)}
    from teachbot.devices import resolve_device

    dev = resolve_device(cfg.device)
    model.to(dev)
    opt = torch.optim.Adam(params, lr=cfg.lr)
    model.train()
    bar = tqdm(
        range(cfg.steps),
        disable=not progress,
        unit="step",
        dynamic_ncols=True,
        mininterval=0.5,
        desc="time-contrastive training",
    )
    for step in bar:
        raise_if_signalled()  # a Ctrl-C whose first raise a finalizer swallowed
        pm, nm = sched.at(step)
        n_wide = int(round(cfg.multiscale * cfg.batch_size))
        pos_m, neg_m = np.full(cfg.batch_size, pm), np.full(cfg.batch_size, nm)
        if n_wide:
            pos_m[:n_wide], neg_m[:n_wide] = multiscale_margins(n_wide, cfg.pos_margin_final, rng)
        idx = sampler.sample(cfg.batch_size, pos_m, neg_m)
        frames = np.concatenate(
            [
                np.stack([videos[v][t] for v, t in zip(idx.video, ts)])
                for ts in (idx.anchor, idx.positive, idx.negative)
            ]
        )
        x = augment(to_tensor(frames), gen, cfg.jitter, cfg.rotation).to(dev)
        y = model.tcn_forward(x)
        ya, yp, yn = y.split(cfg.batch_size)
        with torch.no_grad():
            active = float(((ya - yp).pow(2).sum(-1) + cfg.alpha > (ya - yn).pow(2).sum(-1)).float().mean())
        loss = triplet_loss(ya, yp, yn, cfg.alpha)
        row = {"loss": loss.item(), "active": active, "pos_margin": pm, "neg_margin": nm}
        if anchor is not None:
            j = torch.randint(len(anchor[0]), (cfg.anchor_batch,), generator=gen).numpy()
            xa = augment(to_tensor(anchor[0][j]), gen, cfg.jitter, 0.0).to(dev)
            mse = torch.nn.functional.mse_loss(model.base(xa), torch.as_tensor(anchor[1][j]).to(dev))
            loss = loss + cfg.anchor_weight * mse
            row["anchor_mse"] = mse.item()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        for k, val in row.items():
            hist[k].append(val)
        if progress and step % 20 == 0:
            bar.set_postfix(loss=f"{np.mean(hist['loss'][-20:]):.3f}", neg=f"{nm:.2f}")
        if callback is not None:
            callback(step, row)
    model.eval()
    model.to("cpu")
    # wall time depends on what else the machine runs; process CPU time does not (1 thread)
    return {
        **hist,
        "train_seconds": time.perf_counter() - t0,
        "train_cpu_seconds": time.process_time() - c0,
        "config": asdict(cfg),
    }
