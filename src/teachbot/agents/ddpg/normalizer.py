"""Running mean/std observation normaliser with clipping (as OpenAI baselines' HER ``Normalizer``).

``normalise(x) = clip((clip(x, -clip_obs, clip_obs) - mean) / std, -clip, clip)`` with
``std = sqrt(max(eps^2, E[x^2] - mean^2))``. Statistics are kept as float64 sums so that adding
data in any chunking gives the same mean/std; they are stored as tensors (weights-only safe).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch


class Normalizer:
    def __init__(self, size: int, clip: float = 5.0, eps: float = 0.01, clip_obs: float = 200.0):
        self.size, self.clip, self.eps, self.clip_obs = int(size), float(clip), float(eps), float(clip_obs)
        self.sum = np.zeros(self.size, np.float64)
        self.sumsq = np.zeros(self.size, np.float64)
        self.count = 0
        self.mean = torch.zeros(self.size)
        self.std = torch.ones(self.size)
        self._np_mean = np.zeros(self.size, np.float32)
        self._np_std = np.ones(self.size, np.float32)

    def update(self, x: np.ndarray) -> None:
        """Add rows of ``x`` (N, size) to the statistics and refresh mean/std."""
        x = np.clip(np.asarray(x, np.float64).reshape(-1, self.size), -self.clip_obs, self.clip_obs)
        if len(x) == 0:
            return
        self.sum += x.sum(0)
        self.sumsq += np.square(x).sum(0)
        self.count += len(x)
        self._refresh()

    def _refresh(self) -> None:
        n = max(self.count, 1)
        mean = self.sum / n
        var = np.maximum(self.eps**2, self.sumsq / n - np.square(mean))
        self._np_mean = mean.astype(np.float32)
        self._np_std = np.sqrt(var).astype(np.float32)
        self.mean = torch.from_numpy(self._np_mean.copy())
        self.std = torch.from_numpy(self._np_std.copy())

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        x = x.clamp(-self.clip_obs, self.clip_obs)
        return ((x - self.mean) / self.std).clamp(-self.clip, self.clip)

    def numpy(self, x: np.ndarray) -> np.ndarray:
        """The same map in numpy (float32 in, float32 out: bit for bit what ``__call__`` gives)."""
        return normalize_(np.array(x, np.float32), self._np_mean, self._np_std, self.clip_obs, self.clip)

    def state_dict(self) -> dict[str, Any]:
        return {
            "sum": torch.from_numpy(self.sum.copy()),
            "sumsq": torch.from_numpy(self.sumsq.copy()),
            "count": int(self.count),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.sum = state["sum"].numpy().astype(np.float64).copy()
        self.sumsq = state["sumsq"].numpy().astype(np.float64).copy()
        self.count = int(state["count"])
        self._refresh()


def normalize_(x: np.ndarray, mean: np.ndarray, std: np.ndarray, clip_obs: float, clip: float) -> np.ndarray:
    """``Normalizer``'s map on a float32 array, in place: ``clip((clip(x, +-clip_obs) - mean) / std,
    +-clip)`` (ufuncs with ``out=``: np.clip's wrapper costs more than the arithmetic on a batch)."""
    np.maximum(x, -clip_obs, out=x)
    np.minimum(x, clip_obs, out=x)
    np.subtract(x, mean, out=x)
    np.divide(x, std, out=x)
    np.maximum(x, -clip, out=x)
    return np.minimum(x, clip, out=x)
