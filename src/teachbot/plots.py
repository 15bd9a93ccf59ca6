"""Matplotlib helpers (Agg backend: no screen needed)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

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


def figure_problems(fig: plt.Figure) -> list[str]:
    """What a reader of ``fig`` would miss: axes with data but no axis label, several labelled
    series without a legend, two legend entries in the same colour.

    Image-only axes (filmstrips, goal images) and axes turned off are not charts and are skipped.
    A twin axis may leave the shared axis's label to its sibling. ``tests/conftest.py`` runs this
    on every figure the test suite saves, so a new plot cannot lose its labels unnoticed.
    """
    problems: list[str] = []
    legends_on_fig = bool(fig.legends)
    for i, ax in enumerate(fig.get_axes()):
        if not ax.axison or not ax.get_visible():
            continue
        name = f"axes {i} ({ax.get_title() or 'untitled'})"
        if getattr(ax, "_colorbar", None) is not None:  # a colour bar needs one label: what the colour is
            if not (ax.get_ylabel() or ax.get_xlabel()):
                problems.append(f"{name}: colour bar without a label")
            continue
        series = [*ax.lines, *ax.collections, *ax.patches, *ax.containers]
        if not series or (ax.images and not ax.lines and not ax.collections):
            continue
        for axis, get in (("x", "get_xlabel"), ("y", "get_ylabel")):
            shared = (ax.get_shared_x_axes() if axis == "x" else ax.get_shared_y_axes()).get_siblings(ax)
            twins = [a for a in fig.get_axes() if a is not ax and a.bbox.bounds == ax.bbox.bounds]
            if not any(getattr(a, get)() for a in [ax, *shared, *twins]):
                problems.append(f"{name}: no {axis} label")
        handles, labels = ax.get_legend_handles_labels()
        if len(labels) >= 2 and ax.get_legend() is None and not legends_on_fig:
            problems.append(f"{name}: {len(labels)} labelled series and no legend")
        seen: dict[str, str] = {}
        for h, lab in zip(handles, labels):
            try:
                colour_of: Any = getattr(h, "get_color", None) or getattr(h, "get_facecolor", None)
                if colour_of is None:
                    continue
                c = colour_of()
                key = matplotlib.colors.to_hex(c if isinstance(c, str) else np.asarray(c).reshape(-1, 4)[0])
            except (ValueError, TypeError, IndexError):
                continue
            if key in seen and seen[key] != lab:
                problems.append(f"{name}: {seen[key]!r} and {lab!r} share the colour {key}")
            seen.setdefault(key, lab)
    return problems
