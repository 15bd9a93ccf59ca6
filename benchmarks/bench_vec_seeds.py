"""N seeds of arm-reach DDPG+HER in one process (``--seeds N``) vs one seed trained alone (issue 17).

Pre-registered (before the first run): settings of ``configs/arm-reach-ddpg.toml`` (Table 4.1 nets
3 x 256, batch 256, HER future k = 4, 50 gradient steps after each 50-step episode, one episode of
random warm-up) on a short budget (``--steps``, default 500 = 10 episodes; one 2-episode evaluation
at the end). Repetitions alternate: 1 seed with the ordinary ``Trainer``, then N seeds with
``VecTrainer``, ``--reps`` times, so both see the same load on the shared machine. Metric: the ratio
of median wall times, N seeds / 1 seed (target for N = 8: <= 2.5); CPU-time ratio and the load
average beside it. No statistical test: a timing ratio on a shared machine, reported with its spread.

    python benchmarks/bench_vec_seeds.py            # -> benchmarks/results/vec_seeds.json
    python benchmarks/bench_vec_seeds.py --smoke    # tiny budget, JSON to the temp dir
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from teachbot.train import Trainer
from teachbot.train_vec import VecTrainer

RESULTS = Path(__file__).parent / "results" / "vec_seeds.json"
CONFIG = {
    "her_strategy": "future",
    "her_k": 4,
    "update_schedule": "episode",
    "train_every": 1,
    "gradient_steps": 50,
    "batch_size": 256,
    "learning_starts": 50,
    "eval_episodes": 2,
    "save_buffer": False,
    "progress": False,
    "agent.hidden": "(256, 256, 256)",
    "agent.threads": 1,
    "agent.device": "cpu",
}


def timed(fn: Any) -> tuple[float, float]:
    t0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - t0, time.process_time() - c0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--smoke", action="store_true")
    p.add_argument("--seeds", type=int, default=8)
    p.add_argument("--steps", type=int, default=500)
    p.add_argument("--reps", type=int, default=2)
    p.add_argument("--out", type=Path, default=None)
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    ov = dict(CONFIG)
    if a.smoke:
        a.seeds, a.steps, a.reps = 2, 100, 1
        ov.update({"gradient_steps": 5, "agent.hidden": "(32, 32)"})
    out = a.out or (Path(tempfile.gettempdir()) / "vec_seeds_smoke.json" if a.smoke else RESULTS)
    ov.update({"steps": a.steps, "eval_every": a.steps, "checkpoint_every": a.steps})
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(a.reps):
            load0 = list(os.getloadavg())
            solo = Trainer("arm-reach", "ddpg", Path(tmp) / f"solo{rep}", {**ov, "seed": 0})
            w1, c1 = timed(solo.train)
            vec = VecTrainer("arm-reach", "ddpg", Path(tmp) / f"vec{rep}", list(range(a.seeds)), ov)
            wn, cn = timed(vec.train)
            rows.append(
                {
                    "rep": rep,
                    "wall_1": w1,
                    "cpu_1": c1,
                    f"wall_{a.seeds}": wn,
                    f"cpu_{a.seeds}": cn,
                    "wall_ratio": wn / w1,
                    "cpu_ratio": cn / c1,
                    "loadavg_before": load0,
                    "loadavg_after": list(os.getloadavg()),
                }
            )
            print(
                f"rep {rep}: 1 seed {w1:.1f} s wall ({c1:.1f} s CPU), {a.seeds} seeds {wn:.1f} s wall "
                f"({cn:.1f} s CPU): x{wn / w1:.2f} wall, x{cn / c1:.2f} CPU (load {load0[0]:.1f})",
                flush=True,
            )
    w1s = [r["wall_1"] for r in rows]
    wns = [r[f"wall_{a.seeds}"] for r in rows]
    c1s = [r["cpu_1"] for r in rows]
    cns = [r[f"cpu_{a.seeds}"] for r in rows]
    res = {
        "seeds": a.seeds,
        "env_steps_per_seed": a.steps,
        "settings": ov,
        "smoke": a.smoke,
        "reps": rows,
        "median_wall_ratio": float(np.median(wns) / np.median(w1s)),
        "median_cpu_ratio": float(np.median(cns) / np.median(c1s)),
        "target_wall_ratio": 2.5,
        "gradient_steps_share_note": "every seed runs the same gradient steps; a stacked step still "
        "does N times the matmul FLOPs, so the ratio cannot fall below N x (update share) ",
        "torch": torch.__version__,
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
    }
    res["target_met"] = res["median_wall_ratio"] <= 2.5
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=2) + "\n")
    print(
        f"{a.seeds} seeds / 1 seed: x{res['median_wall_ratio']:.2f} wall, x{res['median_cpu_ratio']:.2f} CPU "
        f"(target <= 2.5: {'met' if res['target_met'] else 'MISSED'}); wrote {out}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
