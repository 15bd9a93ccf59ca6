"""arm-reach env steps/s vs FetchReach-v4, measured side by side in one run (issue 3 benchmark).

Random actions (pre-drawn, so action sampling is not timed), resets included when episodes end.
Contenders, interleaved round by round so a shared machine's load hits them alike:

* ``fetch_single``: gymnasium-robotics FetchReach-v4 (``gymnasium.make``, TimeLimit 50 steps);
* ``arm_single``: ``make_env("arm-reach")`` (safety layer, dict obs, sparse reward, resets);
* ``arm_vec_<n>``: ``ArmReachVec(n)``, total env steps/s over n envs (next-step autoreset).

Each contender's best round is compared (as ``timeit`` takes the best repeat: on a shared
machine the slow rounds measure other jobs, not the env); medians and every round are recorded
too, and so is the CPU time of this process, which other jobs disturb least. Targets (issue 3,
judged on best-round wall clock): arm single >= 5x Fetch, batched >= 20x.
Writes ``benchmarks/results/arm_env.json`` (``--smoke``: a few seconds, writes under runs/).

    python benchmarks/bench_arm_env.py            # full (~2-4 min on a shared 2-core machine)
    python benchmarks/bench_arm_env.py --smoke
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _fetch():
    import gymnasium as gym
    import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)
    return gym.make("FetchReach-v4")


def time_single(env: Any, actions: np.ndarray, seed: int) -> tuple[float, float]:
    """(wall-clock, CPU-time) env steps per second."""
    env.reset(seed=seed)
    t0, c0 = time.perf_counter(), time.process_time()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return len(actions) / (time.perf_counter() - t0), len(actions) / (time.process_time() - c0)


def time_vec(vec: Any, actions: np.ndarray, seed: int) -> tuple[float, float]:
    vec.reset(seed=seed)
    t0, c0 = time.perf_counter(), time.process_time()
    for a in actions:
        vec.step(a)
    n = actions.shape[0] * actions.shape[1]
    return n / (time.perf_counter() - t0), n / (time.process_time() - c0)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--smoke", action="store_true", help="tiny run (seconds), result under runs/")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--single-steps", type=int, default=2000, help="arm single-env steps per round")
    p.add_argument("--fetch-steps", type=int, default=500, help="FetchReach steps per round")
    p.add_argument("--vec-steps", type=int, default=100, help="batched steps per round (x n envs)")
    p.add_argument("--batch", type=int, nargs="+", default=[64, 256])
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    if args.smoke:
        args.rounds, args.single_steps, args.fetch_steps, args.vec_steps, args.batch = 1, 200, 50, 10, [16]
    out = args.out or (
        ROOT / ("runs/bench_arm_env_smoke.json" if args.smoke else "benchmarks/results/arm_env.json")
    )

    sys.path.insert(0, str(ROOT / "src"))
    from teachbot import make_env
    from teachbot.envs.arm.vec import ArmReachVec

    load_before = os.getloadavg()
    rng = np.random.default_rng(0)
    fetch, arm = _fetch(), make_env("arm-reach")
    vecs = {n: ArmReachVec(n) for n in args.batch}
    fetch_actions = rng.uniform(-1, 1, (args.fetch_steps, 4)).astype(np.float32)
    arm_actions = rng.uniform(-1, 1, (args.single_steps, 4)).astype(np.float32)
    vec_actions = {n: rng.uniform(-1, 1, (args.vec_steps, n, 4)).astype(np.float32) for n in args.batch}
    # warm-up (imports, first-call allocations), not timed
    time_single(fetch, fetch_actions[:20], 0), time_single(arm, arm_actions[:50], 0)
    for n, v in vecs.items():
        time_vec(v, vec_actions[n][:2], 0)

    names = ["fetch_single", "arm_single", *(f"arm_vec_{n}" for n in args.batch)]
    rounds: dict[str, list[float]] = {k: [] for k in names}
    cpu_rounds: dict[str, list[float]] = {k: [] for k in names}
    for r in range(args.rounds):
        timed = [time_single(fetch, fetch_actions, r), time_single(arm, arm_actions, r)]
        timed += [time_vec(v, vec_actions[n], r) for n, v in vecs.items()]
        for k, (wall, cpu) in zip(names, timed):
            rounds[k].append(wall)
            cpu_rounds[k].append(cpu)
        print(
            f"round {r + 1}/{args.rounds}: " + ", ".join(f"{k} {v[-1]:,.0f}/s" for k, v in rounds.items()),
            flush=True,
        )

    best = {k: max(v) for k, v in rounds.items()}
    best_ratios = {k: v / best["fetch_single"] for k, v in best.items() if k != "fetch_single"}
    med = {k: statistics.median(v) for k, v in rounds.items()}
    cpu_med = {k: statistics.median(v) for k, v in cpu_rounds.items()}
    ratios = {k: v / med["fetch_single"] for k, v in med.items() if k != "fetch_single"}
    cpu_ratios = {k: v / cpu_med["fetch_single"] for k, v in cpu_med.items() if k != "fetch_single"}
    best_vec = max((k for k in best_ratios if k.startswith("arm_vec")), key=lambda k: best_ratios[k])
    result = {
        "benchmark": "arm-reach random-action env steps/s vs FetchReach-v4 (side by side, interleaved rounds)",
        "smoke": args.smoke,
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
            "loadavg_before": load_before,
            "loadavg_after": os.getloadavg(),
            "note": "shared machine; load average counts other jobs running at the same time",
        },
        "config": {
            "rounds": args.rounds,
            "fetch_steps": args.fetch_steps,
            "single_steps": args.single_steps,
            "vec_steps": args.vec_steps,
            "batch": args.batch,
            "arm_control_period_s": arm.unwrapped.robot.control_dt,
            "arm_physics": "10 ms x 5 substeps, one mj_step(nstep=5) per env step",
            "fetch_control_period_s": float(fetch.unwrapped.dt),
        },
        "steps_per_s_best_round": best,
        "speedup_vs_fetch_best_round": best_ratios,
        "steps_per_s_median": med,
        "steps_per_s_rounds": rounds,
        "speedup_vs_fetch_median": ratios,
        "cpu_time_steps_per_s_median": cpu_med,
        "cpu_time_steps_per_s_rounds": cpu_rounds,
        "cpu_time_speedup_vs_fetch": cpu_ratios,
        "targets": {
            "single_5x": {"value": best_ratios["arm_single"], "met": best_ratios["arm_single"] >= 5.0},
            "batched_20x": {
                "value": best_ratios[best_vec],
                "env": best_vec,
                "met": best_ratios[best_vec] >= 20.0,
            },
        },
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(result, indent=2) + "\n")
    tmp.replace(out)
    print(
        json.dumps(
            {
                "steps_per_s_best_round": best,
                "speedup_vs_fetch_best_round": best_ratios,
                "steps_per_s_median": med,
                "speedup_vs_fetch_median": ratios,
                "cpu_time_speedup_vs_fetch": cpu_ratios,
                "targets": result["targets"],
            },
            indent=2,
        )
    )
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
