"""Compare one condition of a sim2real experiment with one of another run on the same seeds.

Issue 18 round 2, addendum 2: dynamics randomization (``sim2real_r2_dynrand``, ``dynrand``) vs the
plain policy (``sim2real_r2``, ``plain``), both 40,000 steps on seeds 20-29. Per metric: Welch's
two-sided t-test over seeds and, since the seeds (and so the goals) are the same, a paired t-test
on the per-seed differences with its 95 % interval. IK is in both runs on the same goals: its
per-seed values must agree (checked and reported).

    python benchmarks/compare_sim2real.py runs/i18/sim2real_r2_dynrand:dynrand runs/i18/sim2real_r2:plain \
        --json benchmarks/results/sim2real_r2_dynrand_vs_plain.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from scipy import stats

from teachbot.stats import mean_ci

METRICS = ("real_error_cm", "gap_cm", "sim_error_cm", "real_success", "real_success_2cm")


def load(spec: str) -> tuple[Path, str, dict[int, dict]]:
    d, cond = spec.rsplit(":", 1)
    res = {}
    for p in Path(d).glob("seeds/*/result.json"):
        r = json.loads(p.read_text())
        res[int(r["seed"])] = r
    if not res:
        raise SystemExit(f"{d}: no finished seeds")
    return Path(d), cond, res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("a", help="DIR:condition")
    ap.add_argument("b", help="DIR:condition")
    ap.add_argument("--json", type=Path, required=True)
    a = ap.parse_args(argv)
    da, ca, ra = load(a.a)
    db, cb, rb = load(a.b)
    seeds = sorted(set(ra) & set(rb))
    out: dict = {"a": f"{da}:{ca}", "b": f"{db}:{cb}", "seeds": seeds, "metrics": {}}
    for m in METRICS:
        x = np.array([ra[s]["scalars"][ca][m] for s in seeds])
        y = np.array([rb[s]["scalars"][cb][m] for s in seeds])
        w = stats.ttest_ind(x, y, equal_var=False)
        d = x - y
        pt = stats.ttest_rel(x, y)
        m_d, h_d = mean_ci(d)  # Student-t 95 % interval; no spread: the value itself
        ci = (m_d - h_d, m_d + h_d)
        out["metrics"][m] = {
            "a_mean": float(x.mean()),
            "b_mean": float(y.mean()),
            "a_values": x.tolist(),
            "b_values": y.tolist(),
            "welch_t": float(w.statistic),
            "welch_p": float(w.pvalue),
            "paired_diff_mean": float(d.mean()),
            "paired_diff_t95": [float(ci[0]), float(ci[1])],
            "paired_p": float(pt.pvalue),
        }
        print(
            f"{m}: {ca} {x.mean():.3f} vs {cb} {y.mean():.3f}; Welch p = {w.pvalue:.3g}; paired diff {d.mean():+.3f} [{ci[0]:+.3f}, {ci[1]:+.3f}], p = {pt.pvalue:.3g}"
        )
    ik_a = np.array([ra[s]["scalars"]["ik"]["real_error_cm"] for s in seeds if "ik" in ra[s]["scalars"]])
    ik_b = np.array([rb[s]["scalars"]["ik"]["real_error_cm"] for s in seeds if "ik" in rb[s]["scalars"]])
    if len(ik_a) == len(ik_b) == len(seeds):
        out["ik_max_abs_diff_cm"] = float(np.abs(ik_a - ik_b).max())
        print("IK per-seed max |difference| between the runs [cm]:", out["ik_max_abs_diff_cm"])
    out["cpu_s"] = {k: [r[s].get("cpu_seconds") for s in seeds] for k, r in (("a", ra), ("b", rb))}
    a.json.parent.mkdir(parents=True, exist_ok=True)
    a.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
