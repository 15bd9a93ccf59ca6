"""The report of the Human-in-the-loop Transfer Learning experiments (:mod:`teachbot.experiments.hitl`), beside them: tables laid out like Tables 2-3 and the paper's figures.

Two Welch tests per comparison (t > 0: the pre-trained robot kept further from obstacles):

* per step, one robot (the paper's test): the per-step minimum readings of the first seed's run
  with pre-training vs the run without (n = steps each; the steps of one run are not independent,
  so this p-value overstates the evidence);
* per seed: the mean minimum reading of each of N independent runs (seeds), with vs without.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from teachbot.stats import welch


def moving_average(x: np.ndarray, window: int = 10) -> np.ndarray:
    """Trailing mean over the last ``window`` values (fewer at the start)."""
    c = np.cumsum(np.insert(np.asarray(x, float), 0, 0.0))
    idx = np.arange(1, len(x) + 1)
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)


ALPHA = 0.01
ACTION_NAMES = ("forward", "backward", "right", "left")


def _fmt_p(p: float) -> str:
    return "–" if not np.isfinite(p) else (f"{p:.3g}" if p >= 1e-3 else f"{p:.3e}".replace("e", "×10^"))


def comparison_rows(pairs: list[tuple[str, str]], results: list[Any]) -> list[dict[str, Any]]:
    """Per pair: the per-step test of the first seed, the per-seed test, per-step verdicts of every seed."""
    rows = []
    for pre, scr in pairs:
        runs = [(r.extra["runs"][pre]["mins"], r.extra["runs"][scr]["mins"]) for r in results]
        first = welch(np.array(runs[0][0]), np.array(runs[0][1]))
        each = [welch(np.array(a), np.array(b)) for a, b in runs]
        seeds = welch(
            np.array([r.scalars[pre]["mean_min_sensor"] for r in results]),
            np.array([r.scalars[scr]["mean_min_sensor"] for r in results]),
        )
        coll = [(r.scalars[pre]["collisions"], r.scalars[scr]["collisions"]) for r in results]
        cw = welch(np.array([c[0] for c in coll]), np.array([c[1] for c in coll]))
        rows.append(
            {
                "pair": (pre, scr),
                "step": first,
                "seed": seeds,
                "collisions": cw,
                "step_sig": sum(w.p < ALPHA and w.t > 0 for w in each),
                "step_sig_neg": sum(w.p < ALPHA and w.t < 0 for w in each),
                "n": len(results),
                "coll_pre": float(np.mean([c[0] for c in coll])),
                "coll_scr": float(np.mean([c[1] for c in coll])),
                "coll_fewer": sum(c[0] < c[1] for c in coll),
                "coll_more": sum(c[0] > c[1] for c in coll),
            }
        )
    return rows


def verdict(w: Any) -> str:
    if not np.isfinite(w.p):
        return "n/a"
    return (
        ("pre-training better" if w.t > 0 else "pre-training worse")
        if w.p < ALPHA
        else "no significant difference"
    )


def tables(rows: list[dict[str, Any]]) -> list[str]:
    names = [
        a.removesuffix("/pretrain") if a.endswith("/pretrain") else f"{a} vs {b}"
        for a, b in (r["pair"] for r in rows)
    ]
    head = "| statistic | " + " | ".join(names) + " |"
    sep = "|---|" + "---|" * len(names)
    out = [
        "### Welch's t-test, pre-training vs none, like Tables 2-3",
        "",
        "Per step, one robot (first seed; the paper's test):",
        "",
        head,
        sep,
        "| t-value | " + " | ".join(f"{r['step'].t:.3g}" for r in rows) + " |",
        "| p-value | " + " | ".join(_fmt_p(r["step"].p) for r in rows) + " |",
        "",
        f"Per seed (mean minimum reading of each run, n = {rows[0]['n']} seeds per arm):",
        "",
        head,
        sep,
        "| t-value | " + " | ".join(f"{r['seed'].t:.3g}" for r in rows) + " |",
        "| p-value | " + " | ".join(_fmt_p(r["seed"].p) for r in rows) + " |",
        "| mean min reading, pre / scratch [cm] | "
        + " | ".join(f"{r['seed'].mean_a:.1f} / {r['seed'].mean_b:.1f}" for r in rows)
        + " |",
        "| collisions per run, pre / scratch | "
        + " | ".join(f"{r['coll_pre']:.2f} / {r['coll_scr']:.2f}" for r in rows)
        + " |",
        "| seeds with fewer / more collisions when pre-trained | "
        + " | ".join(f"{r['coll_fewer']} / {r['coll_more']}" for r in rows)
        + " |",
        "| collisions Welch p (per seed) | " + " | ".join(_fmt_p(r["collisions"].p) for r in rows) + " |",
        f"| seeds whose own per-step test says better / worse (p < {ALPHA}) | "
        + " | ".join(f"{r['step_sig']} / {r['step_sig_neg']} of {r['n']}" for r in rows)
        + " |",
        "",
        "Where the two tests disagree (α = 0.01):",
        "",
    ]
    for name, r in zip(names, rows):
        a, b = verdict(r["step"]), verdict(r["seed"])
        agree = "agree" if a == b else "**disagree**"
        out.append(
            f"- {name}: per step (first seed's robot): {a}; per seed: {b} — {agree}. "
            f"{r['step_sig']} of {r['n']} single-robot tests would call pre-training better, "
            f"{r['step_sig_neg']} worse."
        )
    return out


def _arena(ax: Any, width: float = 150.0, height: float = 150.0) -> None:
    ax.plot([0, width, width, 0, 0], [0, 0, height, height, 0], "k-", lw=2)
    ax.set_xlim(-5, width + 5)
    ax.set_ylim(-5, height + 5)
    ax.set_aspect("equal")
    ax.set_xticks([0, width])
    ax.set_yticks([0, height])
    ax.set_xlabel("x [cm]", fontsize=7, labelpad=-6)
    ax.set_ylabel("y [cm]", fontsize=7, labelpad=-10)
    ax.tick_params(labelsize=6)


def trajectory_figure(exp: Any, results: list[Any], path: Path) -> None:
    import matplotlib.pyplot as plt

    from teachbot.plots import savefig

    conds = list(exp.conditions)
    cols = 2 if any("/pretrain" in c for c in conds) else len(conds)
    rows = int(np.ceil(len(conds) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 3.2 * rows), squeeze=False)
    order = sorted(conds, key=lambda c: (c.split("/")[0], "pretrain" in c)) if cols == 2 else conds
    for ax, cond in zip(axes.flat, order):
        _arena(ax)
        seed0 = results[0].extra.get("seed", "first")
        for i, r in enumerate(results):
            run = r.extra["runs"][cond]
            p = np.array(run["poses"])
            first = i == 0
            ax.plot(
                p[:, 0],
                p[:, 1],
                "-",
                lw=1.4 if first else 0.4,
                alpha=1.0 if first else 0.3,
                color="C0" if first else "C7",
                label=f"seed {seed0}" if first else ("other seeds" if i == 1 else None),
            )
            if first:
                ax.plot(p[0, 0], p[0, 1], "g+", ms=10, mew=2, label="start")
                hits = np.flatnonzero(np.array(run["hits"])) + 1
                ax.plot(p[hits, 0], p[hits, 1], "rx", ms=5, label="collision")
                if run["obstacle"]:
                    o = np.array(run["obstacle"])
                    ax.plot(o[:, 0], o[:, 1], "k:", lw=1, label="moving obstacle")
        ax.set_title(cond, fontsize=8)
        ax.legend(fontsize=5, loc="upper right", framealpha=0.6)
    for ax in list(axes.flat)[len(order) :]:
        ax.axis("off")
    savefig(fig, path)


def one_robot_figure(exp: Any, results: list[Any], path: Path) -> None:
    import matplotlib.pyplot as plt

    from teachbot.plots import savefig

    has_loss = any(results[0].extra["runs"][c]["losses"] for c in exp.conditions)
    fig, axes = plt.subplots(1, 2 if has_loss else 1, figsize=(11 if has_loss else 6, 3.8), squeeze=False)
    for c in exp.conditions:
        run = results[0].extra["runs"][c]
        x = np.arange(1, len(run["mins"]) + 1)
        ls = "-" if "scratch" not in c else "--"
        axes[0, 0].plot(x, moving_average(np.array(run["mins"])), ls, label=c)
        if has_loss and run["losses"]:
            axes[0, 1].plot(x, run["losses"], ls, label=c)
    axes[0, 0].set(
        xlabel="time step",
        ylabel="average minimum sensor [cm] (10-step window)",
        title="one robot (first seed), as Figs 4/6/8/10/12/16",
    )
    if has_loss:
        axes[0, 1].set(xlabel="time step", ylabel="MSE loss", title="online learning loss (first seed)")
    for ax in axes.flat:
        ax.legend(fontsize=6)
    savefig(fig, path)


def outputs_figure(exp: Any, results: list[Any], path: Path) -> None:
    """Experiment G: the four output activations over time and the speed level used (Figs 14-15)."""
    import matplotlib.pyplot as plt

    from teachbot.envs.arena import LEVEL_EDGES
    from teachbot.plots import savefig

    conds = list(exp.conditions)
    fig, axes = plt.subplots(1, len(conds), figsize=(5.5 * len(conds), 3.5), squeeze=False)
    for ax, c in zip(axes.flat, conds):
        out = np.array(results[0].extra["runs"][c]["outputs"])
        for k in range(4):
            ax.plot(np.arange(1, len(out) + 1), out[:, k], label=ACTION_NAMES[k])
        for e in LEVEL_EDGES:
            ax.axhline(e, color="k", lw=0.5, ls=":")
        ax.set(xlabel="time step", ylabel="output value sigmoid(0.5 z)", title=c, ylim=(0, 1))
        ax.legend(fontsize=7)
    savefig(fig, path)


def pretrain_figure(results: list[Any], path: Path) -> None:
    import matplotlib.pyplot as plt

    from teachbot.plots import mean_ci_band, savefig

    ys = np.array([r.extra["pretrain_loss"] for r in results])
    fig, ax = plt.subplots(figsize=(6, 3.6))
    for y in ys:
        ax.plot(np.arange(1, ys.shape[1] + 1), y, lw=0.4, alpha=0.3)
    mean_ci_band(ax, np.arange(1, ys.shape[1] + 1), ys, "pre-training MSE")
    ax.set(xlabel="epoch", ylabel="MSE", yscale="log", title="pre-training loss (Fig. 3c), all seeds")
    ax.legend()
    savefig(fig, path)


def hitl_report(exp: Any, results: list[Any], out_dir: Path) -> str:
    plots = Path(out_dir) / "plots"
    plots.mkdir(parents=True, exist_ok=True)
    acc = np.array([r.extra["pretrain_accuracy"] for r in results])
    labels = np.array([r.extra["label_counts"] for r in results]).sum(0)
    lines = [
        "## The figures of the paper (Oriyama et al. 2025)",
        "",
        f"Pre-training: {len(results)} random walks of 100 actions, Algorithm-2 labels "
        f"(forward/backward/right/left: {labels.tolist()}); network agrees with its labels on "
        f"{100 * acc.mean():.1f} % of readings (min {100 * acc.min():.0f} %).",
        "",
        "![pre-training loss](plots/hitl_pretrain_loss.png)",
        "",
    ]
    pretrain_figure(results, plots / "hitl_pretrain_loss.png")
    trajectory_figure(exp, results, plots / "hitl_trajectories.png")
    one_robot_figure(exp, results, plots / "hitl_one_robot.png")
    lines += [
        "![trajectories](plots/hitl_trajectories.png)",
        "",
        "![one robot](plots/hitl_one_robot.png)",
        "",
    ]
    if any(
        results[0].extra["runs"][c]["outputs"] and np.ndim(results[0].extra["runs"][c]["actions"][0]) == 1
        for c in exp.conditions
    ):
        outputs_figure(exp, results, plots / "hitl_outputs.png")
        lines += ["![output values](plots/hitl_outputs.png)", ""]
    pairs = list(exp.comparisons)
    if pairs:
        lines += tables(comparison_rows(pairs, results))
    if any("out_row_norm" in results[0].extra["runs"][c] for c in exp.conditions):
        lines += [
            "",
            "Norm of each action's hidden->output weight row after the run (mean over seeds; §4.5 "
            "reports the rows of actions towards a faulty sensor shrinking):",
            "",
            "| condition | " + " | ".join(ACTION_NAMES) + " |",
            "|---|" + "---|" * 4,
        ]
        for c in exp.conditions:
            if "out_row_norm" in results[0].extra["runs"][c]:
                m = np.mean([r.extra["runs"][c]["out_row_norm"] for r in results], axis=0)
                lines.append(f"| {c} | " + " | ".join(f"{v:.2f}" for v in m) + " |")
    coll = {c: np.array([r.scalars[c]["collisions"] for r in results]) for c in exp.conditions}
    lines += [
        "",
        "Collisions per run (steps ending in contact), mean [min, max] over seeds: "
        + "; ".join(f"{c}: {v.mean():.2f} [{v.min():.0f}, {v.max():.0f}]" for c, v in coll.items()),
    ]
    return "\n".join(lines)
