"""Benchmark (issue 5): CPU time-contrastive training on 10 sim-arm demo videos x 100 frames, and the
Spearman correlation of the latent reward with the frame index on 5 held-out demos, untrained vs trained.

    python benchmarks/bench_perception.py            # full: 15 demos (10 train + 5 held out), 64x64
    python benchmarks/bench_perception.py --smoke    # CI smoke: 3 short demos, 20 steps (JSON under --out)

Writes benchmarks/results/perception.json (or perception_smoke.json), with the load average:
the machine is shared, so wall times are upper bounds of what an idle core gives.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from teachbot.io import atomic_write_json
from teachbot.perception.demos import make_demos
from teachbot.perception.model import EmbeddingConfig
from teachbot.perception.pipeline import train_from_videos
from teachbot.perception.tcn import TCNConfig


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--smoke", action="store_true")
    p.add_argument("--out", default="runs/bench_perception")
    p.add_argument("--steps", type=int, default=None, help="TCN steps (default: TCNConfig's)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    n, frames, holdout = (3, 12, 1) if args.smoke else (15, 100, 5)
    out = Path(args.out)
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    make_demos(out / "demos", n=n, frames=frames, size=64, seed=args.seed, progress=False)
    t_demos = time.perf_counter() - t0
    steps = args.steps or (20 if args.smoke else TCNConfig().steps)
    tcn = TCNConfig(steps=steps, seed=args.seed)
    m = train_from_videos(out / "demos", out / "run", EmbeddingConfig(), tcn, holdout=holdout, progress=False)
    res = {
        "what": "TCN training on sim-arm demos (CPU, 1 torch thread); Spearman of reward vs frame on held-out demos",
        "videos_train": len(m["train_videos"]),
        "videos_heldout": len(m["eval_videos"]),
        "frames_per_video": frames,
        "image_size": 64,
        "tcn_steps": steps,
        "batch_size": tcn.batch_size,
        "train_seconds": m["train_seconds"],
        "train_cpu_seconds": m["train_cpu_seconds"],
        "collapsed": m["collapsed"],
        "plateau_steps": m["plateau_steps"],
        "demo_render_seconds": t_demos,
        "spearman_untrained": m["spearman_before"],
        "spearman_trained": m["spearman_after"],
        "spearman_train_videos_trained": m["spearman_train_after"],
        "spearman_untrained_mean": m["spearman_before_mean"],
        "spearman_trained_mean": m["spearman_after_mean"],
        "spearman_trained_min": m["spearman_after_min"],
        "targets": {
            "spearman_trained_min>=0.9": m["spearman_after_min"] >= 0.9,
            "train_seconds<=600": m["train_seconds"] <= 600,
            "train_cpu_seconds<=600": m["train_cpu_seconds"] <= 600,
        },
        "loadavg_start": list(load0),
        "loadavg_end": list(os.getloadavg()),
        "cpu_count": os.cpu_count(),
        "python": sys.version.split()[0],
        "report": str(out / "run" / "report.md"),
    }
    name = "perception_smoke.json" if args.smoke else "perception.json"
    # a smoke run goes beside its run directory, never over the committed results
    atomic_write_json((out if args.smoke else Path(__file__).parent / "results") / name, res)
    print(
        {
            k: res[k]
            for k in (
                "train_seconds",
                "train_cpu_seconds",
                "spearman_untrained_mean",
                "spearman_trained_mean",
                "targets",
            )
        }
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
