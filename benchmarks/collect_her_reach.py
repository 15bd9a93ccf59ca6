"""Collect a ``her-reach`` experiment folder into one results JSON (issue 18 item 3, Figs 4.6-4.8).

Per task (fixed / front / sphere): success rate and average reward per epoch, mean over the
finished seeds with a 95 % percentile-bootstrap band (``teachbot.stats.band``, as the runner's
plots); the pre-registered checks of ``docs/prereg/issue18_her_reach_thesis.md`` (H1: fixed-goal
mean success >= 0.9 at every epoch 11-30; H2: front mean success at epoch 30 >= 0.9); the runner's
scalars and Welch comparisons (``summary.json``); CPU and wall time per seed.

    python benchmarks/collect_her_reach.py runs/i18/her_reach_thesis \
        --json benchmarks/results/her_reach_thesis.json [--snapshot benchmarks/results/her_reach_thesis]

``--snapshot DIR`` also copies what ``teachbot experiment … --resume`` needs to continue the run
elsewhere (experiment.json, seeds/N/result.json) plus report.md, summary.json and plots/ into DIR.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import numpy as np

from teachbot.experiments.summary import load_seed_results
from teachbot.stats import band

TASKS = ("fixed", "front", "sphere")


def plot(curves: dict, n: int, path: Path) -> None:
    """Two rows (average reward, success rate) x three tasks, mean with the 95 % bootstrap band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(12, 6), sharex=True)
    for j, t in enumerate(TASKS):
        for i, (m, label) in enumerate(
            (("average_reward", "average reward"), ("success_rate", "success rate"))
        ):
            c, ax = curves[t][m], axes[i, j]
            x = np.asarray(c["epoch"])
            ax.plot(x, c["mean"], color="C0", lw=2, label=f"mean of {n} seeds")
            ax.fill_between(x, c["low"], c["high"], color="C0", alpha=0.25, label="95 % bootstrap band")
            ax.set_ylim((-1.05, 0.05) if m == "average_reward" else (-0.02, 1.02))
            ax.grid(alpha=0.3)
            if j == 0:
                ax.set_ylabel(label)
            if i == 0:
                ax.set_title(
                    {
                        "fixed": "fixed goal (Fig. 4.6)",
                        "front": "front goals (Fig. 4.7)",
                        "sphere": "sphere goals (Fig. 4.8)",
                    }[t]
                )
            else:
                ax.set_xlabel("epoch")
    axes[1, 0].legend(loc="lower right", fontsize=8)
    fig.suptitle(f"her-reach at the thesis budget (30 epochs; 30 episodes/epoch, sphere 60), {n} seeds")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


TABLE_EPOCHS = (1, 2, 3, 5, 10, 15, 20, 30)


def markdown_table(curves: dict, epochs: tuple[int, ...]) -> str:
    """Success rate per task at ``epochs``: mean [95 % bootstrap band] (the docs' table)."""
    lines = [
        "| task | " + " | ".join(f"epoch {e}" for e in epochs) + " |",
        "|---|" + "---|" * len(epochs),
    ]
    for t in TASKS:
        c = curves[t]["success_rate"]
        at = {int(e): i for i, e in enumerate(c["epoch"])}
        cells = [
            f"{c['mean'][at[e]]:.2f} [{c['low'][at[e]]:.2f}, {c['high'][at[e]]:.2f}]" if e in at else "–"
            for e in epochs
        ]
        lines.append(f"| {t} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("experiment", type=Path)
    ap.add_argument("--json", type=Path, required=True)
    ap.add_argument("--snapshot", type=Path)
    ap.add_argument("--note", action="append", default=[])
    ap.add_argument(
        "--plot", type=Path, help="PNG: success and average reward vs epoch per task (Figs 4.6-4.8)"
    )
    a = ap.parse_args(argv)
    try:
        meta, res = load_seed_results(a.experiment)
    except FileNotFoundError as e:
        ap.error(str(e))
    curves: dict[str, dict[str, dict[str, list[float]]]] = {}
    for t in TASKS:
        curves[t] = {}
        for m in ("success_rate", "average_reward"):
            ys = np.array([r["curves"][t][m]["y"] for r in res])
            mean, lo, hi = band(ys)
            curves[t][m] = {
                "epoch": res[0]["curves"][t][m]["x"],
                "mean": mean.tolist(),
                "low": lo.tolist(),
                "high": hi.tolist(),
                "per_seed": ys.tolist(),
            }
    fixed = np.array(curves["fixed"]["success_rate"]["mean"])
    front = np.array(curves["front"]["success_rate"]["mean"])
    checks = {
        "H1_fixed_mean_success_ge_0.9_every_epoch_11_to_30": bool(np.all(fixed[10:] >= 0.9)),
        "H1_min_mean_success_epochs_11_30": float(fixed[10:].min()),
        "H1_epochs_below_0.9": [i + 1 for i in range(10, len(fixed)) if fixed[i] < 0.9],
        "H2_front_mean_success_epoch_30_ge_0.9": bool(front[-1] >= 0.9),
        "H2_front_mean_success_epoch_30": float(front[-1]),
        "H2_front_band_epoch_30": [
            curves["front"]["success_rate"]["low"][-1],
            curves["front"]["success_rate"]["high"][-1],
        ],
    }
    summary = (
        json.loads((a.experiment / "summary.json").read_text())
        if (a.experiment / "summary.json").is_file()
        else None
    )
    cpu = [r.get("cpu_seconds") for r in res]
    out = {
        "issue": 18,
        "item": 3,
        "experiment": meta,
        "seeds_finished": [r["seed"] for r in res],
        "n_seeds": len(res),
        "curves": curves,
        "checks": checks,
        "scalars_per_seed": {str(r["seed"]): r["scalars"] for r in res},
        "runner_summary": summary,
        "cpu_s_per_seed": {str(r["seed"]): r.get("cpu_seconds") for r in res},
        "wall_s_per_seed": {str(r["seed"]): r.get("seconds") for r in res},
        "cpu_minutes_total": float(sum(cpu)) / 60 if all(c is not None for c in cpu) else None,
        "notes": a.note,
    }
    a.json.parent.mkdir(parents=True, exist_ok=True)
    a.json.write_text(json.dumps(out, indent=1))
    if a.snapshot:
        d = a.snapshot
        (d / "plots").mkdir(parents=True, exist_ok=True)
        for n in ("experiment.json", "report.md", "summary.json"):
            if (a.experiment / n).is_file():
                shutil.copy2(a.experiment / n, d / n)
        for r in res:
            s = d / "seeds" / str(r["seed"])
            s.mkdir(parents=True, exist_ok=True)
            shutil.copy2(a.experiment / "seeds" / str(r["seed"]) / "result.json", s / "result.json")
        for p in (a.experiment / "plots").glob("*.png"):
            shutil.copy2(p, d / "plots" / p.name)
    if a.plot:
        plot(curves, len(res), a.plot)
    print(json.dumps({k: out[k] for k in ("seeds_finished", "checks", "cpu_minutes_total")}, indent=1))
    print(markdown_table(curves, TABLE_EPOCHS))
    for t in TASKS:
        c = curves[t]["success_rate"]
        print(
            t,
            " ".join(
                f"{e:.0f}:{m:.2f}"
                for e, m in zip(c["epoch"], c["mean"])
                if int(e) in (1, 5, 10, 11, 15, 20, 25, 30)
            ),
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
