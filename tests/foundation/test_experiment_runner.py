"""`teachbot experiment` on Ray: 4 seeds, 2 workers, one report with bootstrap intervals and comparisons."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np


def test_trivial_experiment_on_local_ray(tmp_path):
    out = tmp_path / "exp"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "teachbot.cli",
            "experiment",
            "trivial",
            "--seeds",
            "4",
            "--workers",
            "2",
            "--quick",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    seeds = sorted(p.parent.name for p in out.glob("seeds/*/result.json"))
    assert seeds == ["0", "1", "2", "3"]
    # issue 21: the runner's own Ray, on loopback only, 2 CPUs, usage statistics off
    cluster = json.loads((out / "cluster.json").read_text())
    assert [(n["node_ip"], n["cpus"]) for n in cluster["nodes"]] == [("127.0.0.1", 2.0)]
    assert cluster["gcs_address"].startswith("127.0.0.1:") and cluster["usage_stats_enabled"] is False
    summary = json.loads((out / "summary.json").read_text())
    greedy = summary["scalars"]["greedy"]["success_rate"]
    rand = summary["scalars"]["random"]["success_rate"]
    # the aggregate is the mean of the per-seed values
    per_seed = [
        json.loads((out / f"seeds/{s}/result.json").read_text())["scalars"]["greedy"]["success_rate"]
        for s in range(4)
    ]
    assert greedy["mean"] == np.mean(per_seed)
    # stepping straight at the goal reaches it (20 steps of up to 0.2 cross the 1.8-wide box);
    # a random walk rarely ends within 0.1 of it
    assert greedy["mean"] > 0.9 and rand["mean"] < 0.3
    (w,) = summary["comparisons"]
    # 4 seeds each: Welch's t is defined; greedy beats random on every seed pair
    assert w["p"] < 0.01 and w["n_a"] == 4 and w["note"] == ""
    assert w["p_improve"] == (1.0 if w["a"] == "greedy" else 0.0)
    # the bootstrap interval of a success rate stays inside the observed values, so inside [0, 1]
    assert 0.0 <= rand["low"] <= rand["mean"] <= rand["high"] <= 1.0
    report = (out / "report.md").read_text()
    assert "Welch" in report and "bootstrap" in report and (out / "plots" / "curve_success.png").exists()
    # report re-draws from the saved seeds alone
    (out / "report.md").unlink()
    r = subprocess.run(
        [sys.executable, "-m", "teachbot.cli", "report", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0 and (out / "report.md").read_text() == report
