"""Time-contrastive triplets (Teaching Real Robots §2.4, "The Dataset Formulation") and their augmentation.

An anchor frame a is drawn from a video; the positive p from the frames within the positive
margin of it (0 < |p - a| <= pos_margin), the negative n from the frames beyond the negative margin
(|n - a| >= neg_margin), in the same video. Margins are fractions of each video's length, so
videos of different lengths (a user's own) are treated alike.

"The margins are updated every while" — the seed gives no schedule; ours is a curriculum
(:class:`MarginSchedule`): every ``every`` training steps the negative margin shrinks by
``decay`` towards ``neg_final`` (and the positive margin towards ``pos_final``), so negatives start
easy (far in time) and become harder (closer in time) as the embedding improves.

Multi-scale triplets (a departure from the seed, off by default: ``TCNConfig.multiscale``): a fraction ``multiscale`` of each batch draws its positive margin uniformly in
[pos_final, 0.3] with the negative margin twice as wide (:func:`multiscale_margins`). The
narrow margins alone only order frames locally; on arm demos the latent path then curls on the
unit sphere and the distance to the last frame dips mid-video. Wide pairs keep the coarse order
on the training videos, but did not generalise better to held-out demos in our measurements
(docs/guides/perception.md), so the seed's plain triplets stay the default.

Augmentation (torch ops, no torchvision): colour jitter (brightness, contrast, saturation, per
image) and a random rotation (affine grid + bilinear sampling, border padding).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch
import torch.nn.functional as F


class TripletIndex(NamedTuple):
    """B triplets as indices: video (B,), anchor (B,), positive (B,), negative (B,) frame numbers."""

    video: np.ndarray
    anchor: np.ndarray
    positive: np.ndarray
    negative: np.ndarray


@dataclass(frozen=True)
class MarginSchedule:
    """Margins (fractions of a video's length) as a function of the training step.

    pos(k) = max(pos_final, pos_start * decay**k), neg(k) = max(neg_final, neg_start * decay**k),
    k = step // every ("updated every while"). neg stays > pos in frames (enforced per video).
    """

    pos_start: float = 0.05
    pos_final: float = 0.03
    neg_start: float = 0.4
    neg_final: float = 0.1
    every: int = 100
    decay: float = 0.8

    def at(self, step: int) -> tuple[float, float]:
        k = step // max(self.every, 1)
        f = self.decay**k
        return max(self.pos_final, self.pos_start * f), max(self.neg_final, self.neg_start * f)


def margins_in_frames(length: int, pos: float, neg: float) -> tuple[int, int]:
    """(pos, neg) margins in frames for a video of ``length`` frames: 1 <= pos < neg <= length - 1."""
    if length < 3:
        raise ValueError(f"a video of {length} frame(s) has no triplet (needs >= 3)")
    p = min(max(1, int(round(pos * length))), length - 2)
    n = max(p + 1, int(round(neg * length)))
    return p, min(n, length - 1)


class TripletSampler:
    """Draws index triplets from videos of the given lengths with an injectable ``rng``."""

    def __init__(self, lengths: Sequence[int], rng: np.random.Generator):
        self.lengths = np.asarray(lengths, int)
        if len(self.lengths) == 0 or np.any(self.lengths < 3):
            raise ValueError(f"every video needs >= 3 frames for a triplet; lengths {self.lengths.tolist()}")
        self.rng = rng

    def sample(
        self, batch: int, pos_margin: float | np.ndarray, neg_margin: float | np.ndarray
    ) -> TripletIndex:
        """``batch`` triplets; videos are drawn in proportion to their length (every frame alike).

        Margins are scalars or (batch,) arrays (one pair per triplet)."""
        p_video = self.lengths / self.lengths.sum()
        vids = self.rng.choice(len(self.lengths), size=batch, p=p_video)
        pos_m = np.broadcast_to(np.asarray(pos_margin, float), (batch,))
        neg_m = np.broadcast_to(np.asarray(neg_margin, float), (batch,))
        a_out, p_out, n_out = (np.empty(batch, int) for _ in range(3))
        for i, v in enumerate(vids):
            T = int(self.lengths[v])
            pm, nm = margins_in_frames(T, float(pos_m[i]), float(neg_m[i]))
            # anchors with at least one negative: a <= T-1-nm or a >= nm
            valid = np.concatenate([np.arange(0, T - nm), np.arange(nm, T)])
            a = int(self.rng.choice(np.unique(valid)))
            pos = np.arange(max(0, a - pm), min(T, a + pm + 1))
            pos = pos[pos != a]
            neg = np.concatenate([np.arange(0, a - nm + 1), np.arange(a + nm, T)])
            a_out[i], p_out[i], n_out[i] = a, self.rng.choice(pos), self.rng.choice(neg)
        return TripletIndex(vids, a_out, p_out, n_out)


def multiscale_margins(
    n: int, pos_min: float, rng: np.random.Generator, pos_max: float = 0.3
) -> tuple[np.ndarray, np.ndarray]:
    """n (pos, neg) margin pairs: pos ~ U(pos_min, pos_max), neg = min(2 pos, 0.95)."""
    pos = rng.uniform(pos_min, max(pos_min, pos_max), n)
    return pos, np.minimum(2.0 * pos, 0.95)


def to_tensor(frames: np.ndarray) -> torch.Tensor:
    """(B, H, W, 3) uint8 -> (B, 3, H, W) float32 in [0, 1]."""
    return torch.from_numpy(np.ascontiguousarray(frames)).permute(0, 3, 1, 2).float().div_(255.0)


def augment(
    x: torch.Tensor, gen: torch.Generator, jitter: float = 0.3, max_degrees: float = 10.0
) -> torch.Tensor:
    """Colour jitter and random rotation of a batch (B, 3, H, W) in [0, 1]; batched, per-image draws.

    brightness b, contrast c, saturation s ~ U(1 - jitter, 1 + jitter); angle ~ U(-max_deg, max_deg).
    """
    b = x.shape[0]

    def u(lo: float, hi: float) -> torch.Tensor:
        return (lo + (hi - lo) * torch.rand(b, 1, 1, 1, generator=gen)).to(x.dtype)

    if jitter > 0:
        x = x * u(1 - jitter, 1 + jitter)
        grey = 0.299 * x[:, 0:1] + 0.587 * x[:, 1:2] + 0.114 * x[:, 2:3]
        x = (x - grey.mean(dim=(2, 3), keepdim=True)) * u(1 - jitter, 1 + jitter) + grey.mean(
            dim=(2, 3), keepdim=True
        )
        grey = 0.299 * x[:, 0:1] + 0.587 * x[:, 1:2] + 0.114 * x[:, 2:3]
        x = (x - grey) * u(1 - jitter, 1 + jitter) + grey
        x = x.clamp(0.0, 1.0)
    if max_degrees > 0:
        ang = (torch.rand(b, generator=gen) * 2 - 1) * math.radians(max_degrees)
        cos, sin = torch.cos(ang), torch.sin(ang)
        theta = torch.zeros(b, 2, 3, dtype=x.dtype)
        theta[:, 0, 0], theta[:, 0, 1], theta[:, 1, 0], theta[:, 1, 1] = cos, -sin, sin, cos
        grid = F.affine_grid(theta, list(x.shape), align_corners=False)
        x = F.grid_sample(x, grid, mode="bilinear", padding_mode="border", align_corners=False)
    return x
