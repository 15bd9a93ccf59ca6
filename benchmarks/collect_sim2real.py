"""Collect a ``sim2real`` experiment folder into one results JSON (issue 18 item 4).

Per seed: the runner's scalars, CPU and wall time, the training-time evaluations; over all goals of
all seeds: per-goal final-error quantiles and the share of goals ending > 5 cm off (round 1's
failure mode: goals behind the arm), split by goal azimuth (|phi| > 120 deg = behind); over seeds:
the runner's summary (mean, t-95 % interval) and, with ``--compare OTHER.json`` (an earlier
collected run), a Welch test of the plain policy's real-arm error between the two (different
seeds: descriptive, not paired).

    python benchmarks/collect_sim2real.py runs/i18/sim2real_r2 --json benchmarks/results/X.json \
        [--compare benchmarks/results/sim2real_full_10seeds.json] [--http H.json] [--note TEXT]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from scipy import stats

from teachbot.experiments.summary import load_seed_results
from teachbot.stats import mean_ci


def t95(x: np.ndarray) -> list[float]:
    """Student-t 95 % interval of the mean (``teachbot.stats.mean_ci``; no spread: the value)."""
    m, h = mean_ci(np.asarray(x, float))
    return [float(m - h), float(m + h)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("experiment", type=Path)
    ap.add_argument("--json", type=Path, required=True)
    ap.add_argument("--compare", type=Path, help="an earlier collected sim2real JSON (per_seed scalars)")
    ap.add_argument(
        "--http",
        type=Path,
        action="append",
        default=[],
        help="benchmarks/sim2real_http.py output(s) to include",
    )
    ap.add_argument("--note", action="append", default=[])
    a = ap.parse_args(argv)
    try:
        meta, res = load_seed_results(a.experiment)
    except FileNotFoundError as e:
        ap.error(str(e))
    conds = list(res[0]["scalars"])
    per_seed = {
        str(r["seed"]): {
            "scalars": r["scalars"],
            "training_evaluations": r["extra"].get("training_evaluations"),
            "wall_s": r.get("seconds"),
            "cpu_s": r.get("cpu_seconds"),
        }
        for r in res
    }
    summary = {}
    for c in conds:
        for m in res[0]["scalars"][c]:
            v = np.array([r["scalars"][c][m] for r in res])
            summary[f"{c}/{m}"] = {"mean": float(v.mean()), "t95": t95(v), "values": v.tolist()}
    goals_stats = {}
    for c in conds:
        for where in ("real", "sim"):
            e, behind = [], []
            for r in res:
                t = r["extra"]["table"]
                g, ach = np.array(t["goals"]), np.array(t[f"{c}/{where}/achieved"])
                e.append(100 * np.linalg.norm(g - ach, axis=1))
                behind.append(np.abs(np.degrees(np.arctan2(g[:, 1], g[:, 0]))) > 120)
            err, b = np.concatenate(e), np.concatenate(behind)
            goals_stats[f"{c}/{where}"] = {
                "n_goals": int(len(err)),
                "quantiles_cm": dict(
                    zip(
                        ("10", "25", "50", "75", "90", "95"),
                        np.percentile(err, [10, 25, 50, 75, 90, 95]).tolist(),
                    )
                ),
                "share_over_5cm": float((err > 5).mean()),
                "share_of_mean_from_over_5cm": float(err[err > 5].sum() / err.sum()),
                "mean_cm_behind": float(err[b].mean()) if b.any() else None,
                "mean_cm_front": float(err[~b].mean()) if (~b).any() else None,
                "n_behind": int(b.sum()),
            }
    cpu = [r.get("cpu_seconds") for r in res]
    out = {
        "issue": 18,
        "item": 4,
        "experiment": meta,
        "seeds_finished": [r["seed"] for r in res],
        "per_seed": per_seed,
        "summary": summary,
        "per_goal": goals_stats,
        "cpu_minutes_total": float(sum(cpu)) / 60 if all(c is not None for c in cpu) else None,
        "wall_s_per_seed_mean": float(np.mean([r["seconds"] for r in res])),
        "notes": a.note,
    }
    if a.compare:
        other = json.loads(a.compare.read_text())
        o = np.array([v["scalars"]["plain"]["real_error_cm"] for v in other["per_seed"].values()])
        x = np.array(summary["plain/real_error_cm"]["values"])
        w = stats.ttest_ind(x, o, equal_var=False)
        out["vs_compare"] = {
            "file": str(a.compare),
            "this_mean": float(x.mean()),
            "other_mean": float(o.mean()),
            "welch_t": float(w.statistic),
            "welch_p": float(w.pvalue),
            "note": "different seeds: descriptive, not a paired test",
        }
    if a.http:  # by file name: the pre-registered deploy and any diagnostic ones
        out["http"] = {h.stem: json.loads(h.read_text()) for h in a.http}
    a.json.parent.mkdir(parents=True, exist_ok=True)
    a.json.write_text(json.dumps(out, indent=1))
    for k in ("plain/real_error_cm", "plain/sim_error_cm", "plain/real_success_2cm", "ik/real_error_cm"):
        if k in summary:
            print(k, round(summary[k]["mean"], 3), [round(v, 3) for v in summary[k]["t95"]])
    print(json.dumps(goals_stats, indent=1)[:1500])
    print("cpu min", out["cpu_minutes_total"], "vs", out.get("vs_compare"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
