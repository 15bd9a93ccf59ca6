"""Statistics used by every report: mean +- 95 % CI (Student t) and Welch's t-test (scipy.stats)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats


def mean_ci(x: np.ndarray, axis: int = 0, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    """(mean, half-width of the two-sided ``level`` CI) along ``axis``; half-width 0 for n < 2."""
    x = np.asarray(x, dtype=float)
    n = np.sum(np.isfinite(x), axis=axis)
    m = np.nanmean(x, axis=axis)
    sd = np.nanstd(x, axis=axis, ddof=1) if x.shape[axis] > 1 else np.zeros_like(m)
    with np.errstate(invalid="ignore", divide="ignore"):
        h = np.where(n > 1, stats.t.ppf(0.5 + level / 2, np.maximum(n - 1, 1)) * sd / np.sqrt(n), 0.0)
    return m, np.nan_to_num(h)


@dataclass(frozen=True)
class Welch:
    """Welch's unequal-variance t-test of a vs b."""

    t: float
    p: float
    df: float
    mean_a: float
    mean_b: float
    n_a: int
    n_b: int


def welch(a: np.ndarray, b: np.ndarray) -> Welch:
    a = np.asarray(a, float)[np.isfinite(a)]
    b = np.asarray(b, float)[np.isfinite(b)]
    if len(a) < 2 or len(b) < 2:
        return Welch(
            float("nan"),
            float("nan"),
            float("nan"),
            float(np.mean(a)) if len(a) else float("nan"),
            float(np.mean(b)) if len(b) else float("nan"),
            len(a),
            len(b),
        )
    r = stats.ttest_ind(a, b, equal_var=False)
    va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    df = (va + vb) ** 2 / (va**2 / (len(a) - 1) + vb**2 / (len(b) - 1)) if (va + vb) > 0 else float("nan")
    return Welch(
        float(r.statistic), float(r.pvalue), float(df), float(a.mean()), float(b.mean()), len(a), len(b)
    )
