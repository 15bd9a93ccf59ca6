"""Statistics for reports with few seeds (scipy.stats).

What a report says about n seeds, and why:

- **Intervals** are percentile-bootstrap intervals of the mean (:func:`interval`,
  ``scipy.stats.bootstrap(method="percentile")``), as rliable does for RL results (Agarwal et al.
  2021, "Deep RL at the edge of the statistical precipice", §4). A percentile interval never
  leaves the range of the observed values, so a success rate's interval stays in [0, 1] — the
  Student-t interval it replaces gave −6…+7 for a fraction at n = 2. With n = 1 there is no
  interval (shown as "n=1"), never "± 0". Bootstrap intervals are too narrow for very small n
  (at n = 2 the 95 % interval is the range of the two values); the report states n beside each.
- **IQM** (interquartile mean, rliable §4): the mean of the middle 50 % of seeds
  (``scipy.stats.trim_mean(x, 0.25)``), robust to one outlying seed.
- **Comparisons** (:func:`compare`): the probability of improvement P(A > B) (rliable §4; the
  Mann–Whitney U statistic over n_a·n_b), the difference of means with a bootstrap interval, and
  Welch's t-test only when both groups have n ≥ 3 and some spread. Below that the report says
  "n too small" instead of a t or p; equal constant groups (0 vs 0.2 with no spread) give
  "no spread" instead of the ``t = -inf, p = 0`` the t-test formula returns.

:func:`mean_ci` (Student t) and :func:`welch` stay for callers that want exactly those.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy import stats

MIN_N_TEST = 3  # fewer seeds per group than this: no t-test, no p-value


def mean_ci(x: np.ndarray, axis: int = 0, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    """(mean, half-width of the two-sided ``level`` Student-t CI) along ``axis``; half-width NaN for n < 2."""
    x = np.asarray(x, dtype=float)
    n = np.sum(np.isfinite(x), axis=axis)
    m = np.nanmean(x, axis=axis)
    sd = np.nanstd(x, axis=axis, ddof=1) if x.shape[axis] > 1 else np.zeros_like(m)
    with np.errstate(invalid="ignore", divide="ignore"):
        h = np.where(n > 1, stats.t.ppf(0.5 + level / 2, np.maximum(n - 1, 1)) * sd / np.sqrt(n), np.nan)
    return m, h


def iqm(x: np.ndarray, axis: int = 0) -> np.ndarray:
    """Interquartile mean along ``axis`` (rliable): the mean after trimming 25 % at each end."""
    return np.asarray(stats.trim_mean(np.asarray(x, float), 0.25, axis=axis))


@dataclass(frozen=True)
class Interval:
    """A point estimate with a bootstrap interval over ``n`` values (``low``/``high`` NaN if n < 2)."""

    estimate: float
    low: float
    high: float
    n: int
    level: float = 0.95

    def fmt(self, digits: int = 3) -> str:
        if self.n == 0:
            return "–"
        e = f"{self.estimate:.{digits}g}"
        if self.n < 2 or not np.isfinite(self.low):
            return f"{e} (n={self.n})"
        return f"{e} [{self.low:.{digits}g}, {self.high:.{digits}g}] (n={self.n})"


def _bootstrap(
    data: tuple[np.ndarray, ...], statistic, level: float, n_resamples: int, seed: int
) -> tuple[float, float]:
    res = stats.bootstrap(
        data,
        statistic,
        confidence_level=level,
        n_resamples=n_resamples,
        method="percentile",
        vectorized=True,
        axis=-1,
        rng=np.random.default_rng(seed),
    )
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def _mean(x: np.ndarray, axis: int = -1) -> np.ndarray:
    return np.mean(x, axis=axis)


def _iqm(x: np.ndarray, axis: int = -1) -> np.ndarray:
    return stats.trim_mean(x, 0.25, axis=axis)


def interval(
    values: np.ndarray,
    level: float = 0.95,
    statistic: str = "mean",
    n_resamples: int = 10_000,
    seed: int = 0,
) -> Interval:
    """``statistic`` ("mean" or "iqm") of the finite ``values`` with a percentile-bootstrap interval."""
    x = np.asarray(values, float).ravel()
    x = x[np.isfinite(x)]
    fn = {"mean": _mean, "iqm": _iqm}[statistic]
    if len(x) == 0:
        return Interval(float("nan"), float("nan"), float("nan"), 0, level)
    est = float(fn(x))
    if len(x) < 2:
        return Interval(est, float("nan"), float("nan"), len(x), level)
    if np.ptp(x) == 0:  # every value equal: every resample gives the same statistic
        return Interval(est, est, est, len(x), level)
    lo, hi = _bootstrap((x,), fn, level, n_resamples, seed)
    return Interval(est, lo, hi, len(x), level)


def band(ys: np.ndarray, level: float = 0.95, n_resamples: int = 2000, seed: int = 0):
    """Per-point (mean, low, high) of ``ys`` (seeds × points) with percentile-bootstrap bounds.

    ``low``/``high`` are NaN where fewer than 2 seeds have a value; points with NaN seeds use the
    finite ones.
    """
    ys = np.atleast_2d(np.asarray(ys, float))
    m = np.full(ys.shape[1], np.nan)
    lo, hi = m.copy(), m.copy()
    rng = np.random.default_rng(seed)
    for j in range(ys.shape[1]):
        col = ys[:, j][np.isfinite(ys[:, j])]
        if len(col) == 0:
            continue
        m[j] = col.mean()
        if len(col) < 2:
            continue
        # resample seeds with replacement; the percentile interval of the resampled means
        means = col[rng.integers(0, len(col), (n_resamples, len(col)))].mean(axis=1)
        lo[j], hi[j] = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return m, lo, hi


@dataclass(frozen=True)
class Comparison:
    """A vs B over seeds: P(A > B), mean difference with interval, Welch's t only when n allows."""

    n_a: int
    n_b: int
    mean_a: float
    mean_b: float
    p_improve: float  # P(A > B) + P(A = B)/2 over all pairs of seeds
    diff: Interval  # mean A - mean B
    t: float
    df: float
    p: float
    note: str  # "" when t/df/p are defined; otherwise why not

    def fmt_test(self) -> str:
        if self.note:
            return self.note
        return f"t = {self.t:.3f}, df = {self.df:.1f}, p = {self.p:.3g}"


def probability_of_improvement(a: np.ndarray, b: np.ndarray) -> float:
    """P(X > Y) + ½ P(X = Y) for X from ``a``, Y from ``b`` (Mann–Whitney U / (n_a n_b))."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if len(a) == 0 or len(b) == 0:
        return float("nan")
    d = a[:, None] - b[None, :]
    return float(np.mean(d > 0) + 0.5 * np.mean(d == 0))


def compare(a: np.ndarray, b: np.ndarray, level: float = 0.95, seed: int = 0) -> Comparison:
    a = np.asarray(a, float)[np.isfinite(a)]
    b = np.asarray(b, float)[np.isfinite(b)]
    na, nb = len(a), len(b)
    ma = float(a.mean()) if na else float("nan")
    mb = float(b.mean()) if nb else float("nan")
    nan = float("nan")
    if na >= 2 and nb >= 2 and (np.ptp(a) > 0 or np.ptp(b) > 0):
        lo, hi = _bootstrap((a, b), lambda x, y, axis=-1: x.mean(axis) - y.mean(axis), level, 10_000, seed)
        diff = Interval(ma - mb, lo, hi, min(na, nb), level)
    elif na and nb:
        same = na >= 2 and nb >= 2
        diff = Interval(ma - mb, ma - mb if same else nan, ma - mb if same else nan, min(na, nb), level)
    else:
        diff = Interval(nan, nan, nan, 0, level)
    w = welch(a, b)
    return Comparison(na, nb, ma, mb, probability_of_improvement(a, b), diff, w.t, w.df, w.p, w.note)


@dataclass(frozen=True)
class Welch:
    """Welch's unequal-variance t-test of a vs b; t/p/df NaN with a ``note`` when undefined."""

    t: float
    p: float
    df: float
    mean_a: float
    mean_b: float
    n_a: int
    n_b: int
    note: str = ""


def welch(a: np.ndarray, b: np.ndarray) -> Welch:
    a = np.asarray(a, float)[np.isfinite(a)]
    b = np.asarray(b, float)[np.isfinite(b)]
    ma = float(np.mean(a)) if len(a) else float("nan")
    mb = float(np.mean(b)) if len(b) else float("nan")
    nan = float("nan")
    if len(a) < MIN_N_TEST or len(b) < MIN_N_TEST:
        note = f"n too small for a t-test (n = {len(a)} vs {len(b)}; needs ≥ {MIN_N_TEST} each)"
        return Welch(nan, nan, nan, ma, mb, len(a), len(b), note)
    va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    if va + vb == 0:
        # the t formula divides by zero (t = ±inf, p = 0): no spread means no test, not certainty
        note = "no spread in either group: no t-test" + (
            " (equal)" if ma == mb else f" ({ma:.4g} vs {mb:.4g})"
        )
        return Welch(nan, nan, nan, ma, mb, len(a), len(b), note)
    with warnings.catch_warnings():  # "precision loss" for nearly equal values: the t is still defined
        warnings.simplefilter("ignore", RuntimeWarning)
        r = stats.ttest_ind(a, b, equal_var=False)
    df = (va + vb) ** 2 / (va**2 / (len(a) - 1) + vb**2 / (len(b) - 1))
    return Welch(float(r.statistic), float(r.pvalue), float(df), ma, mb, len(a), len(b))


def holm(p: list[float]) -> list[float]:
    """Holm-Bonferroni adjusted p-values (step-down, made monotone, capped at 1), in the input order."""
    order = np.argsort(p, kind="stable")
    adj = np.empty(len(p))
    running = 0.0
    for i, k in enumerate(order):
        running = max(running, min(1.0, (len(p) - i) * float(p[k])))
        adj[k] = running
    return adj.tolist()


def paired_test(a: np.ndarray, b: np.ndarray) -> dict[str, float | int | list[float]]:
    """Seed-paired comparison of ``a`` and ``b`` (same seeds, same order): the mean difference
    a - b with its bootstrap interval and the two-sided Wilcoxon signed-rank p (zero differences
    dropped, ``zero_method="wilcox"``; 1.0 when every difference is zero)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"paired_test needs two 1-D arrays of one length (got {a.shape} and {b.shape})")
    d = a - b
    p = 1.0 if np.all(d == 0) else float(stats.wilcoxon(a, b, zero_method="wilcox").pvalue)
    iv = interval(d)
    return {"mean_diff": float(d.mean()), "ci": [float(iv.low), float(iv.high)], "p": p, "n": int(len(d))}


def logrank_censored(t_a: np.ndarray, event_a: np.ndarray, t_b: np.ndarray, event_b: np.ndarray) -> float:
    """Two-sided log-rank p for times to an event, right-censored where ``event`` is false (e.g.
    episodes to learn, cut at the training budget when the robot never learned)."""

    def data(t: np.ndarray, e: np.ndarray) -> stats.CensoredData:
        t, e = np.asarray(t, float), np.asarray(e, bool)
        return stats.CensoredData(uncensored=t[e], right=t[~e])

    return float(stats.logrank(data(t_a, event_a), data(t_b, event_b)).pvalue)
