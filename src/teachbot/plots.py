"""Matplotlib helpers (Agg backend: no screen needed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from teachbot.io import atomic_write  # noqa: E402


def savefig(fig: plt.Figure, path: str | Path, dpi: int = 110) -> Path:
    path = Path(path)
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=dpi, bbox_inches="tight"))
    plt.close(fig)
    return path


def mean_ci_band(ax: plt.Axes, x: np.ndarray, ys: np.ndarray, label: str) -> None:
    """Draw the mean of ``ys`` (seeds x points) with a 95 % CI band."""
    from teachbot.stats import mean_ci

    m, h = mean_ci(ys, axis=0)
    line = ax.plot(x, m, label=f"{label} (n={ys.shape[0]})")[0]
    ax.fill_between(x, m - h, m + h, alpha=0.2, color=line.get_color())
