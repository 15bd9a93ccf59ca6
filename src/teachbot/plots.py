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


def condition_colors(conditions: list[str] | tuple[str, ...]) -> dict[str, str]:
    """One distinct colour per condition (tab10, then tab20 beyond 10), in the order given."""
    cmap = plt.get_cmap("tab10" if len(conditions) <= 10 else "tab20")
    return {c: matplotlib.colors.to_hex(cmap(i % cmap.N)) for i, c in enumerate(conditions)}


def mean_band(ax: plt.Axes, x: np.ndarray, ys: np.ndarray, label: str, color: str | None = None) -> None:
    """Draw the mean of ``ys`` (seeds x points) and its 95 % percentile-bootstrap band.

    With one seed there is no band and the legend says so (never a zero-width "± 0").
    """
    from teachbot.stats import band

    m, lo, hi = band(ys)
    n = int(np.max(np.sum(np.isfinite(ys), axis=0))) if ys.size else 0
    line = ax.plot(x, m, label=f"{label} (n={n}{', no band' if n < 2 else ''})", color=color, lw=1.8)[0]
    if n >= 2:
        ax.fill_between(x, lo, hi, alpha=0.2, color=line.get_color(), lw=0)


def mean_ci_band(ax: plt.Axes, x: np.ndarray, ys: np.ndarray, label: str, color: str | None = None) -> None:
    """Former name of :func:`mean_band` (the band is now a bootstrap interval, not Student t)."""
    mean_band(ax, x, ys, label, color)
