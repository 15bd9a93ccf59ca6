"""An experiment's ``report.md``, ``summary.json`` and plots, from the saved ``seeds/*/result.json``.

Statistics per :mod:`teachbot.stats` (written for few seeds): curves show each seed as a thin
line and the mean with a 95 % percentile-bootstrap band in the condition's own colour; scalars
give mean [bootstrap interval] (n) and the IQM; every pair of conditions gets the probability of
improvement, the mean difference with its interval, and Welch's t-test only where both have n >= 3
and some spread ("n too small" / "no spread" otherwise).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np

from teachbot.experiments.base import Curve, Experiment, SeedResult, x_label_of
from teachbot.io import atomic_write_json, atomic_write_text
from teachbot.registry import get


def result_from_dict(d: dict[str, Any]) -> SeedResult:
    curves = {c: {m: Curve(**v) for m, v in ms.items()} for c, ms in d.get("curves", {}).items()}
    return SeedResult(curves, d.get("scalars", {}), d.get("extra", {}))


def _stack(curves: list[Curve]) -> tuple[np.ndarray, np.ndarray]:
    """Interpolate each seed's curve onto a common x grid (the longest seed's x)."""
    x = np.asarray(max(curves, key=lambda c: len(c.x)).x, float)
    ys = [
        np.interp(x, np.asarray(c.x, float), np.asarray(c.y, float), right=np.nan)
        if len(c.x)
        else np.full(len(x), np.nan)
        for c in curves
    ]
    return x, np.vstack(ys)


def _curve_plots(meta: dict, exp: Experiment, results: list[SeedResult], conds: list[str], out: Path):
    import matplotlib.pyplot as plt

    from teachbot.plots import condition_colors, mean_band, savefig

    lines: list[str] = []
    colors = condition_colors(conds)
    metrics = sorted({m for r in results for c in r.curves.values() for m in c})
    for m in metrics:
        fig, ax = plt.subplots(figsize=(6.5, 4))
        for c in conds:
            cs = [r.curves[c][m] for r in results if c in r.curves and m in r.curves[c]]
            if not cs:
                continue
            x, ys = _stack(cs)
            for y in ys:
                ax.plot(x, y, lw=0.6, alpha=0.3, color=colors[c])
            mean_band(ax, x, ys, c, color=colors[c])
        ax.set_xlabel(x_label_of(exp))
        ax.set_ylabel(m.replace("_", " "))
        ax.set_title(f"{meta['name']}: {m}", fontsize=10)
        ax.legend(fontsize=8, title="mean, 95% bootstrap band; thin: seeds", title_fontsize=7)
        fname = f"curve_{m.replace('/', '_').replace(' ', '_')}.png"
        savefig(fig, out / "plots" / fname)
        lines += [f"![{m}](plots/{fname})", ""]
    return lines


def _values(results: list[SeedResult], cond: str, metric: str) -> np.ndarray:
    return np.array([r.scalars.get(cond, {}).get(metric, np.nan) for r in results], float)


def _scalar_tables(exp: Experiment, results: list[SeedResult], conds: list[str], summary: dict) -> list[str]:
    from teachbot.stats import compare, interval, iqm

    smetrics = sorted({m for r in results for c in r.scalars.values() for m in c})
    if not smetrics:
        return []
    lines = [
        "## Results",
        "",
        "Mean [95 % percentile-bootstrap interval] (n seeds); IQM = interquartile mean. With n < 2 no",
        "interval is given; at small n the bootstrap interval is narrower than the truth (n = 2: the",
        "range of the two values).",
        "",
        "| condition | " + " | ".join(f"{m} | {m} IQM" for m in smetrics) + " |",
        "|---|" + "---|---|" * len(smetrics),
    ]
    for c in conds:
        cells = []
        for m in smetrics:
            v = _values(results, c, m)
            iv = interval(v)
            if iv.n == 0:
                cells += ["–", "–"]
                continue
            f = v[np.isfinite(v)]
            cells += [iv.fmt(4), f"{float(iqm(f)):.4g}"]
            summary["scalars"].setdefault(c, {})[m] = {
                "mean": iv.estimate,
                "low": iv.low,
                "high": iv.high,
                "n": iv.n,
                "iqm": float(iqm(f)),
                "values": v.tolist(),
            }
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    pairs = list(exp.comparisons) if exp.comparisons is not None else list(itertools.combinations(conds, 2))
    rows = []
    for m in smetrics:
        for a, b in pairs:
            cmp = compare(_values(results, a, m), _values(results, b, m))
            if cmp.n_a == 0 or cmp.n_b == 0:
                continue
            rows.append(
                f"| {m} | {a} | {b} | {cmp.mean_a:.4g} | {cmp.mean_b:.4g} | {cmp.diff.fmt(3)} | "
                f"{cmp.p_improve:.2f} | {cmp.fmt_test()} |"
            )
            d = dataclasses.asdict(cmp)
            summary["comparisons"].append({"metric": m, "a": a, "b": b, **d})
    if rows:
        lines += [
            "",
            "## Comparisons (per seed)",
            "",
            "P(A>B): probability of improvement (share of seed pairs where A beats B, ties half).",
            "Welch's t-test only with n ≥ 3 seeds per condition and some spread.",
            "",
            "| metric | A | B | mean A | mean B | A − B [95 % CI] | P(A>B) | Welch's t-test |",
            "|---|---|---|---|---|---|---|---|",
            *rows,
        ]
    return lines


def load_seed_results(out: str | Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """An experiment folder's ``experiment.json`` and its finished seeds' ``result.json`` dicts,
    in seed order; FileNotFoundError when no seed has finished."""
    out = Path(out)
    meta = json.loads((out / "experiment.json").read_text())
    raw = [
        json.loads(p.read_text())
        for p in sorted((out / "seeds").glob("*/result.json"), key=lambda p: int(p.parent.name))
    ]
    if not raw:
        raise FileNotFoundError(f"{out}: no finished seeds (seeds/*/result.json)")
    return meta, raw


def write_experiment_report(out: str | Path) -> Path:
    out = Path(out)
    meta, raw = load_seed_results(out)
    exp: Experiment = get("experiment", meta["name"]).factory(**meta.get("options", {}))
    results = [result_from_dict(r) for r in raw]
    conds = list(exp.conditions) or sorted(
        {c for r in results for c in r.scalars} | {c for r in results for c in r.curves}
    )
    entry = get("experiment", meta["name"])
    lines = [
        f"# Experiment `{meta['name']}`",
        "",
        entry.description,
        "",
        f"Seeds: {', '.join(str(r['seed']) for r in raw)} ({len(raw)} finished)"
        f"{' — quick mode (small budget)' if meta.get('quick') else ''}. "
        f"Wall time per seed: {np.mean([r['seconds'] for r in raw]):.1f} s"
        + (
            f"; CPU time per seed: {np.mean([r['cpu_seconds'] for r in raw]):.1f} s, "
            f"{sum(r['cpu_seconds'] for r in raw) / 60:.1f} CPU-minutes in all."
            if all("cpu_seconds" in r for r in raw)
            else "."
        ),
        "",
    ]
    (out / "plots").mkdir(exist_ok=True)
    lines += _curve_plots(meta, exp, results, conds, out)
    summary: dict[str, Any] = {"scalars": {}, "comparisons": []}
    lines += _scalar_tables(exp, results, conds, summary)
    extra = exp.report_extra(results, out)
    if extra:
        lines += ["", extra]
    atomic_write_json(out / "summary.json", summary)
    return atomic_write_text(out / "report.md", "\n".join(lines) + "\n")
