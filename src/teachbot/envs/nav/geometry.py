"""Batched 2-D geometry and counter-based noise for the navigation world (numpy only)."""

from __future__ import annotations

import numpy as np


def box_segments(b: np.ndarray) -> np.ndarray:
    """(..., 4) boxes x0,y0,x1,y1 -> (..., 4, 4) segments ax, ay, bx, by (the 4 sides)."""
    x0, y0, x1, y1 = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            np.stack([x0, y0, x1, y0], -1),
            np.stack([x1, y0, x1, y1], -1),
            np.stack([x1, y1, x0, y1], -1),
            np.stack([x0, y1, x0, y0], -1),
        ],
        -2,
    )


def raycast(origin: np.ndarray, angles: np.ndarray, segs: np.ndarray, max_range: float) -> np.ndarray:
    """Distance along each ray to the nearest segment.

    origin (N, 2), or (N, R, 2) for one origin per ray; angles (N, R) world-frame ray angles; segs
    (N, S, 4). Returns (N, R), ``max_range`` where nothing is hit. Solves p + t d = a + u e for all
    N x R x S at once.
    """
    d = np.stack([np.cos(angles), np.sin(angles)], -1)[:, :, None, :]  # N R 1 2
    a = segs[:, None, :, 0:2]
    e = segs[:, None, :, 2:4] - a  # N 1 S 2
    o = origin[:, None, None, :] if origin.ndim == 2 else origin[:, :, None, :]
    ap = a - o
    denom = d[..., 0] * e[..., 1] - d[..., 1] * e[..., 0]  # N R S
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ap[..., 0] * e[..., 1] - ap[..., 1] * e[..., 0]) / denom
        u = (ap[..., 0] * d[..., 1] - ap[..., 1] * d[..., 0]) / denom
    hit = (np.abs(denom) > 1e-12) & (t > 1e-9) & (u >= 0.0) & (u <= 1.0)
    return np.minimum(np.where(hit, t, np.inf).min(-1), max_range)


def wall_distance(xy: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """Distance from points xy (N, K, 2) to the nearest of each robot's segments (N, S, 4): (N, K)."""
    a = segs[:, None, :, :2]
    e = segs[:, None, :, 2:] - a
    q = xy[:, :, None, :] - a
    u = np.clip((q * e).sum(-1) / np.maximum((e * e).sum(-1), 1e-12), 0.0, 1.0)
    return np.linalg.norm(q - u[..., None] * e, axis=-1).min(-1)


def _mix(z: np.ndarray) -> np.ndarray:
    """splitmix64 finaliser (uint64 arrays wrap on overflow, which is what we want)."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def hash_normal(key: np.ndarray, counter: np.ndarray, k: int) -> np.ndarray:
    """(N, k) standard normals, a pure function of (key[i], counter[i], column): Box-Muller."""
    col = np.arange(k, dtype=np.uint64)[None, :]
    base = _mix(
        key.astype(np.uint64)[:, None]
        ^ _mix(counter.astype(np.uint64)[:, None] + np.uint64(0x9E3779B97F4A7C15))
    )
    z1 = _mix(base + col * np.uint64(2) + np.uint64(1))
    z2 = _mix(base + col * np.uint64(2) + np.uint64(2))
    u1 = ((z1 >> np.uint64(11)).astype(np.float64) + 0.5) * 2.0**-53
    u2 = (z2 >> np.uint64(11)).astype(np.float64) * 2.0**-53
    return np.sqrt(-2.0 * np.log(u1)) * np.cos(2.0 * np.pi * u2)


def wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi
