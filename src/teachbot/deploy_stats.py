"""The statistics of ``teachbot deploy``'s report: the Table 4.2-style error table of Deep RL for Robotic Manipulation,
per-axis mean errors, Wilson intervals of success rates and a Fisher exact test between two."""

from __future__ import annotations

from typing import Any

import numpy as np


def error_table(rows: list[dict[str, Any]], ik_rows: list[dict[str, Any]] | None, n: int) -> str:
    """Table 4.2 of Deep RL for Robotic Manipulation: goal, achieved and per-axis error (goal - achieved) [m]."""
    f = lambda v: " ".join(f"{x:.4f}" for x in v)  # noqa: E731
    head = "| goal point | learned policy achieved goal | learned policy goal error |"
    sep = "|---|---|---|"
    if ik_rows:
        head += " inverse kinematics achieved goal | inverse kinematics goal error |"
        sep += "---|---|"
    lines = [head, sep]
    for i, r in enumerate(rows[:n]):
        line = f"| {f(r['goal'])} | {f(r['achieved'])} | {f(r['error'])} |"
        if ik_rows and i < len(ik_rows):
            line += f" {f(ik_rows[i]['achieved'])} | {f(ik_rows[i]['error'])} |"
        lines.append(line)
    return "\n".join(lines)


def axis_summary(name: str, s: dict[str, Any]) -> str:
    """Mean |goal - achieved| per axis over all finished episodes [cm]."""
    err = np.abs([r["error"] for r in s["episodes"] if "error" in r])
    if err.size == 0:
        return f"- {name}: no finished episode"
    m = 100 * err.mean(axis=0)
    axes = ", ".join(f"{ax} {v:.2f} cm" for ax, v in zip("xyz" if len(m) <= 3 else range(len(m)), m))
    return f"- {name}: mean |error| over {len(err)} episodes: {axes}"


def fisher_p(a: dict[str, Any], b: dict[str, Any]) -> float:
    """Two-sided Fisher exact test of equal success rates."""
    from scipy.stats import fisher_exact

    ka, kb = round(a["success_rate"] * a["n"]), round(b["success_rate"] * b["n"])
    return float(fisher_exact([[ka, a["n"] - ka], [kb, b["n"] - kb]])[1])


def rate_summary(s: dict[str, Any]) -> str:
    """``s``'s success rate with its Wilson 95 % interval and ``n``, for a report line."""
    n, p = s["n"], s["success_rate"]
    lo, hi = wilson(p * n, n)
    return f"{p:.3f} [{lo:.3f}, {hi:.3f}] (n = {n})"


def wilson(k: float, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a success rate k/n."""
    if n == 0:
        return float("nan"), float("nan")
    p = k / n
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return float(c - h), float(c + h)
