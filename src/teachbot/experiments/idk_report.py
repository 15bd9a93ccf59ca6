"""Report of the ``idk-*`` experiments (Robotic Grasper using Raspberry Pi Fig. 3): the paper's measures, tests and curves."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from teachbot.experiments.base import Experiment, SeedResult

#: plot colours: the paper's blue (IDK) and red (epsilon-greedy); green / gold are its count lines
COLOURS = {
    "idk": "tab:blue",
    "idk-margin": "tab:cyan",
    "egreedy-1.0": "tab:red",
    "egreedy-0.5": "tab:orange",
    "idk-noclip": "tab:purple",
    "idk-margin-noclip": "tab:pink",
    "egreedy-1.0-noclip": "tab:brown",
    "idk-store": "tab:gray",
    "idk-margin-store": "tab:olive",
    "idk-bias1": "darkviolet",  # not green: green is the IDK-step count line
    "idk-heads": "navy",
}
MAIN = (
    "idk",
    "idk-margin",
    "egreedy-1.0",
    "egreedy-0.5",
    "idk-bias1",
    "idk-heads",
)  # the Fig. 3-style curves


def _smooth(y: np.ndarray, k: int = 10) -> np.ndarray:
    """Trailing-free moving mean over ``k`` epochs along the last axis (a plot aid only)."""
    k = max(1, min(k, y.shape[-1]))
    ker = np.ones(k) / k
    return np.apply_along_axis(lambda v: np.convolve(v, ker, mode="valid"), -1, y)


def idk_report(exp: Experiment, results: list[SeedResult], out_dir: Path) -> str:
    import matplotlib.pyplot as plt

    from teachbot.plots import mean_band, savefig
    from teachbot.stats import compare, interval

    conds = [c for c in exp.conditions if any(c in r.scalars for r in results)]
    vals = {
        c: {m: np.array([r.scalars[c][m] for r in results if c in r.scalars]) for m in results[0].scalars[c]}
        for c in conds
    }
    lines = [
        "## The paper's measures (95 % percentile-bootstrap intervals over seeds)",
        "",
        "success rate = fraction of all epochs of a run that end at the goal (Fig. 3e's 91 % / 58 %);"
        " steps / epoch = the mean of Fig. 3's curve.",
        "",
        "| condition | success rate | steps / epoch | success, last 20 | IDK steps / epoch "
        "| epsilon-random / epoch | no-op steps / epoch | images where IDK wins | diverged runs | max abs Q |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in conds:
        v = vals[c]
        lines.append(
            f"| {c} | {interval(v['success_rate']).fmt()} | {interval(v['steps_mean']).fmt()} "
            f"| {interval(v['success_last20']).fmt()} | {v['idk_per_epoch'].mean():.3g} "
            f"| {v['eps_random_per_epoch'].mean():.3g} | {v['noop_per_epoch'].mean():.3g} "
            f"| {v['idk_state_frac'].mean():.3g} | {int(v['diverged'].sum())} / {len(v['diverged'])} "
            f"| {np.max(v['q_abs_max']):.3g} |"
        )
    lines += [
        "",
        "| metric | A | B | mean A | mean B | A - B [95 % CI] | P(A > B) | Welch |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for m in ("success_rate", "steps_mean"):
        for a, b in exp.comparisons or ():
            if a in vals and b in vals:
                cmp = compare(vals[a][m], vals[b][m])
                lines.append(
                    f"| {m} | {a} | {b} | {cmp.mean_a:.4g} | {cmp.mean_b:.4g} | {cmp.diff.fmt()} "
                    f"| {cmp.p_improve:.2f} | {cmp.fmt_test()} |"
                )
    colors = COLOURS
    name = type(exp).__name__
    figs = []
    # when each run first reached the goal (not pre-registered: a diagnostic of exploration)
    first: dict[str, np.ndarray] = {}
    for c in conds:
        ys = np.asarray([r.curves[c]["success"].y for r in results if c in r.curves], float)
        first[c] = np.array([np.argmax(y > 0) + 1 if y.any() else np.inf for y in ys])
    lines += [
        "",
        "Epoch of the first success: median over seeds, how many seeds never reached the goal, and the"
        " ceiling it puts on the success rate (every attempt before it failed; the mean over seeds of"
        " 1 - (first - 1) / epochs, 0 for a run that never succeeded).",
        "",
        "| condition | median first-success epoch | seeds that never succeeded | success-rate ceiling |",
        "|---|---|---|---|",
    ]
    for c in conds:
        n_ep = len(results[0].curves[c]["success"].y)
        ceil = np.where(np.isinf(first[c]), 0.0, 1.0 - (np.minimum(first[c], n_ep + 1) - 1) / n_ep)
        lines.append(
            f"| {c} | {np.median(first[c]):.4g} | {int(np.isinf(first[c]).sum())} / {len(first[c])} "
            f"| {interval(ceil).fmt()} |"
        )
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    for c in conds:
        n_ep = len(results[0].curves[c]["success"].y)
        e = np.arange(1, n_ep + 1)
        ls = "--" if c.endswith("-noclip") else ":" if c.endswith("-store") else "-"
        ax.step(e, [(first[c] <= k).mean() for k in e], where="post", color=colors[c], ls=ls, label=c)
    ax.set(
        xlabel="epoch",
        ylabel="fraction of seeds that have reached the goal",
        title=f"{name}: first success ({len(results)} seeds)",
        ylim=(0, 1.02),
    )
    ax.legend(fontsize=7)
    savefig(fig, out_dir / "plots" / "first_success.png")
    figs += ["![first success](plots/first_success.png)", ""]
    for key, ylabel, fname in (
        ("steps", "steps to termination (goal or step limit)", "fig3_steps.png"),
        ("success", "success (fraction of seeds reaching the goal)", "fig3_success.png"),
    ):
        fig, ax = plt.subplots(figsize=(7.5, 4.2))
        for c in [c for c in conds if c in MAIN]:
            ys = np.asarray([r.curves[c][key].y for r in results if c in r.curves], float)
            sm = _smooth(ys)
            mean_band(ax, np.arange(sm.shape[1]) + 10, sm, c, colors[c])
        if key == "steps":  # the paper's green (IDK) and yellow (epsilon-random) counts
            for c, k2, col, lab in (
                ("idk", "idk", "tab:green", "idk: 'I don't know' steps"),
                ("egreedy-1.0", "eps_random", "gold", "egreedy-1.0: epsilon-random steps"),
            ):
                if c in conds:
                    ys = _smooth(np.asarray([r.extra[c][k2] for r in results if c in r.extra], float))
                    ax.plot(np.arange(ys.shape[1]) + 10, ys.mean(0), color=col, ls="--", lw=1.2, label=lab)
        ax.set(
            xlabel="epoch (10-epoch moving mean)",
            ylabel=ylabel,
            title=f"{name}: {key} per epoch ({len(results)} seeds)",
        )
        ax.legend(fontsize=7)
        savefig(fig, out_dir / "plots" / fname)
        figs += [f"![{key}](plots/{fname})", ""]
    return "\n".join(lines + [""] + figs)
