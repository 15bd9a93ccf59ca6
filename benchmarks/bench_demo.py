"""The demo end to end: ``teachbot train --config configs/arm-reach-demo.toml`` at 10 seeds.

What ``bash scripts/demo.sh`` runs (after set-up), timed as a user sees it: one ``teachbot train``
process per seed, from start-up to the written report (imports, training, the final evaluation,
the filmed episode, plots). Per run: wall time, CPU time (user + sys of the process), the load
average before and after, and the final evaluation's figures from the run's ``eval.csv``.

Pre-registered (before the confirmation run; tuning used seeds 100, 101 and 102 only):

* seeds 0-9 (0 is the demo's seed), each its own process, in this order;
* metric per seed: the final evaluation of the run itself (20 noise-free episodes, reset seeds
  ``episode_seed(seed, i, stream=1)``, goals from Eq. 4.1's whole sphere): success rate (tool within
  ``distance_threshold`` = 2 cm at the last step), mean and worst final distance [cm];
* reported: seed 0's figures, and the median and range (min, max) over the 10 seeds of success,
  mean final distance and worst final distance; wall and CPU seconds per run with the load;
* targets: success >= 0.95 at seed 0 and as the median over the 10 seeds; mean final distance
  <= 2.5 cm at seed 0 and as the median; wall <= 120 s per run on a quiet 2-core machine (on a
  shared machine the wall time is inflated by the load; the CPU time is what a quiet run's wall
  time approaches, the planner being single-threaded).

    python benchmarks/bench_demo.py                 # 10 seeds -> benchmarks/results/demo.json
    python benchmarks/bench_demo.py --seeds 0 --out /tmp/demo.json
    python benchmarks/bench_demo.py --jobs 2        # two runs at once (wall times then overlap)
    python benchmarks/bench_demo.py --merge a.json b.json   # one results file from partial runs
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import csv
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "arm-reach-demo.toml"
SEEDS = list(range(10))


def _cpu_of(pid_rusage: Any) -> float:
    return float(pid_rusage.ru_utime + pid_rusage.ru_stime)


def run_seed(seed: int, out: Path, extra: list[str]) -> dict[str, Any]:
    """One ``teachbot train`` process; its wall and CPU seconds and its final evaluation."""
    exe = Path(sys.executable).with_name("teachbot")  # the console script a user runs
    cmd = [
        *([str(exe)] if exe.is_file() else [sys.executable, "-m", "teachbot.cli"]),
        "train",
        "--config",
        str(CONFIG),
        "--out",
        str(out),
        "--force",
        "--set",
        f"seed={seed}",
        "--set",
        "progress=false",
        *extra,
    ]
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "osmesa")}
    env.setdefault("PYOPENGL_PLATFORM", "osmesa")
    load0 = list(os.getloadavg())
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    _, status, ru = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    log = proc.stdout.read() if proc.stdout else ""
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"seed {seed}: teachbot train failed:\n{log[-3000:]}")
    rows = list(csv.DictReader((out / "eval.csv").open()))
    last = rows[-1]
    return {
        "seed": seed,
        "success": float(last["success_rate"]),
        "final_cm_mean": 100 * float(last["final_distance_mean"]),
        "final_cm_max": 100 * float(last["final_distance_max"]),
        "eval_step": int(last["step"]),
        "wall_s": wall,
        "cpu_s": _cpu_of(ru),
        "load_before": load0,
        "load_after": list(os.getloadavg()),
        "run_dir": str(out),
    }


def summarise(per_seed: list[dict[str, Any]]) -> dict[str, Any]:
    def stat(key: str) -> dict[str, float]:
        v = [r[key] for r in per_seed]
        return {"median": statistics.median(v), "min": min(v), "max": max(v)}

    out = {k: stat(k) for k in ("success", "final_cm_mean", "final_cm_max", "wall_s", "cpu_s")}
    out["seeds"] = [r["seed"] for r in per_seed]
    return out


def git_commit() -> str:
    try:
        return subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default=",".join(map(str, SEEDS)), help="comma-separated seeds")
    ap.add_argument("--jobs", type=int, default=1, help="runs at once (1: wall times do not overlap)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "demo.json"))
    ap.add_argument("--runs", default=None, help="where the run directories go (default: a temp dir)")
    ap.add_argument("--set", action="append", default=[], help="extra teachbot --set (not the demo then)")
    ap.add_argument("--merge", nargs="+", default=None, help="combine these results files' seeds")
    ap.add_argument(
        "--smoke",
        action="store_true",
        help="one seed, 60 env steps, 2 evaluation episodes: checks that it runs",
    )
    a = ap.parse_args()
    if a.smoke:
        a.seeds = a.seeds.split(",")[0]
        a.set = [*a.set, "steps=60", "eval_episodes=2", "learning_starts=30"]
    if a.merge:
        return merge([Path(p) for p in a.merge], Path(a.out))
    seeds = [int(s) for s in a.seeds.split(",")]
    runs = Path(a.runs or tempfile.mkdtemp(prefix="bench_demo_"))
    extra = [x for s in a.set for x in ("--set", s)]
    t0 = time.time()
    load0 = list(os.getloadavg())
    with cf.ThreadPoolExecutor(max_workers=a.jobs) as ex:
        futs = {s: ex.submit(run_seed, s, runs / f"s{s}", extra) for s in seeds}
        per_seed = []
        for s in seeds:
            r = futs[s].result()
            per_seed.append(r)
            print(
                json.dumps({k: (round(v, 3) if isinstance(v, float) else v) for k, v in r.items()}),
                flush=True,
            )
    res = results(per_seed, a.set, a.jobs, load0, time.time() - t0)
    write(res, Path(a.out))
    return 0


def results(
    per_seed: list[dict[str, Any]], extra_set: list[str], jobs: int, load0: list[float], wall: float
) -> dict[str, Any]:
    summ = summarise(per_seed)
    first = per_seed[0]
    targets = {
        f"seed {first['seed']}: success >= 0.95": first["success"] >= 0.95,
        f"seed {first['seed']}: mean final distance <= 2.5 cm": first["final_cm_mean"] <= 2.5,
        "median success >= 0.95": summ["success"]["median"] >= 0.95,
        "median mean final distance <= 2.5 cm": summ["final_cm_mean"]["median"] <= 2.5,
        "median wall <= 120 s (meaningful on a quiet machine only)": summ["wall_s"]["median"] <= 120,
        "median CPU <= 120 s": summ["cpu_s"]["median"] <= 120,
    }
    return {
        "benchmark": "the demo end to end: teachbot train --config configs/arm-reach-demo.toml, one process per seed",
        "method": "PETS (Chua et al. 2018): probabilistic ensemble + CEM model-predictive control",
        "config": str(CONFIG.relative_to(ROOT)),
        "extra_set": extra_set,
        "metric": "final evaluation of each run: 20 episodes, success = within distance_threshold (2 cm) at the last step",
        "commit": git_commit(),
        "jobs": jobs,
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "python": platform.python_version(),
            "load_at_start": load0,
            "load_at_end": list(os.getloadavg()),
        },
        "total_wall_s": wall,
        "summary": summ,
        "targets": targets,
        "per_seed": per_seed,
    }


def write(res: dict[str, Any], out: Path) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=2) + "\n")
    print(json.dumps({"summary": res["summary"], "targets": res["targets"]}, indent=2))
    print(f"wrote {out}")


def merge(files: list[Path], out: Path) -> int:
    """One results file from several partial ones (each seed once, in seed order)."""
    parts = [json.loads(f.read_text()) for f in files]
    by_seed = {r["seed"]: r for p in parts for r in p["per_seed"]}
    per_seed = [by_seed[s] for s in sorted(by_seed)]
    load0 = parts[0]["machine"]["load_at_start"]
    res = results(per_seed, parts[0]["extra_set"], max(p["jobs"] for p in parts), load0, 0.0)
    res["total_wall_s"] = None
    res["merged_from"] = [
        {"file": str(f), "commit": p["commit"], "jobs": p["jobs"]} for f, p in zip(files, parts)
    ]
    write(res, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
