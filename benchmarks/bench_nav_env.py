"""Steps per second of the nav-marker world: the single gymnasium env vs the vectorised NavBatch.

    python benchmarks/bench_nav_env.py            # writes benchmarks/results/nav_env.json
    python benchmarks/bench_nav_env.py --smoke    # a second of work, prints only

Random actions, finished robots reset in place (as the experiments' exploration does). The
machine is shared, so the JSON records os.getloadavg() before and after; compare rows of one run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from teachbot.envs.nav.marker import NavMarkerEnv
from teachbot.envs.nav.world import NavBatch


def bench_single(seconds: float, obstacles: int) -> float:
    env = NavMarkerEnv(obstacles=obstacles)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        _, _, term, trunc, _ = env.step(int(rng.integers(7)))
        n += 1
        if term or trunc:
            env.reset()
    return n / (time.perf_counter() - t0)


def bench_batch(n_robots: int, seconds: float, obstacles: int) -> float:
    b = NavBatch(n_robots, obstacles=obstacles, marker="moving")
    rng = np.random.default_rng(0)
    b.reset(seeds=list(range(n_robots)))
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        _, _, term, trunc, _ = b.step(rng.integers(0, 7, n_robots))
        n += n_robots
        done = term | trunc
        if done.any():
            b.reset(mask=done)
    return n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--smoke", action="store_true")
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "nav_env.json"))
    args = ap.parse_args()
    secs = 0.2 if args.smoke else args.seconds
    load0 = os.getloadavg()
    rows = []
    for obstacles in (0, 1):
        rows.append(
            {
                "kind": "single gymnasium env",
                "robots": 1,
                "obstacles": obstacles,
                "steps_per_s": bench_single(secs, obstacles),
            }
        )
        for n in (1, 16, 64, 256, 1024) if not args.smoke else (64,):
            rows.append(
                {
                    "kind": "NavBatch",
                    "robots": n,
                    "obstacles": obstacles,
                    "steps_per_s": bench_batch(n, secs, obstacles),
                }
            )
    for r in rows:
        print(
            f"{r['kind']:>22}  robots={r['robots']:5d}  obstacles={r['obstacles']}  {r['steps_per_s']:10.0f} steps/s"
        )
    if args.smoke:
        return
    out = {
        "rows": rows,
        "seconds_per_row": secs,
        "loadavg_before": load0,
        "loadavg_after": os.getloadavg(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "note": "robot-steps per second (one step = one 3-s action with 3 avoidance substeps and a 46-d percept)",
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
