"""Embedded inference of the grasper Q-network (Robotic Grasper using Raspberry Pi): per-step latency of the numpy-only policy and its model-file size.

Targets: inference <= 50 us per step on this machine, model file <= 20 KB.

    python benchmarks/bench_idk_inference.py [--smoke]   -> benchmarks/results/idk_inference.json

Measured: ``QPolicy.act`` (forward + argmax + IDK resolution) on one 10x10 / 20x20 image; for
comparison the same network in PyTorch (``QNet``, no_grad, 1 thread) and the per-frame
preprocessing of a 640x480 RGB webcam frame (grayscale + 10x10 area downsampling). The policy is
an IDK agent trained briefly on grasp-grid (weights' values do not change the latency). Timings are
medians of repeated timeit blocks, wall clock and process CPU time; the machine is shared, so
os.getloadavg() is recorded (the wall clock includes waiting for a core).

The uncertainty-triggered "I don't know" (``idk_rule="heads"``, K bootstrapped heads stacked in the
last layer) is measured the same way, as ``grid10_heads5`` / ``grid20_heads5`` (the default K = 5)
and ``grid10_heads10``: K heads multiply the last layer's parameters (40 x 8 + 8 per head) and add
the heads' vote to each step.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np


def train(grid: int, steps: int, heads: int = 1):
    from teachbot.agents.idk_dqn.agent import IdkDQN, IdkDQNConfig
    from teachbot.envs.grasp_grid import GraspGridEnv

    env = GraspGridEnv(grid)
    cfg = IdkDQNConfig(idk_rule="heads", heads=heads) if heads > 1 else IdkDQNConfig()
    ag = IdkDQN(env.observation_space, env.action_space, cfg, seed=0)
    obs, _ = env.reset(seed=0)
    for _ in range(steps):
        a = int(ag.act(obs, True))
        nobs, r, term, trunc, _ = env.step(a)
        ag.remember(obs, a, r, nobs, term)
        ag.train_step()
        obs = nobs if not (term or trunc) else env.reset()[0]
    return env, ag


def per_call_us(fn, number: int, repeat: int) -> dict[str, float]:
    """Wall-clock and CPU (process) time per call. On a shared machine the wall clock includes the
    time the process waited for a core; the CPU time is what the call itself costs."""
    wall = np.array(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6
    cpu = (
        np.array(timeit.Timer(fn, timer=time.process_time).repeat(number=number, repeat=repeat))
        / number
        * 1e6
    )
    return {
        "median_us": float(np.median(wall)),
        "min_us": float(wall.min()),
        "max_us": float(wall.max()),
        "cpu_median_us": float(np.median(cpu)),
        "cpu_min_us": float(cpu.min()),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--smoke", action="store_true", help="few repetitions (CI)")
    ap.add_argument(
        "--out",
        default=None,
        help="JSON path (default: benchmarks/results/idk_inference.json; "
        "--smoke: runs/bench_idk_inference_smoke.json, never the committed result)",
    )
    args = ap.parse_args()
    if args.out is None:
        root = Path(__file__).resolve().parents[1]
        args.out = str(
            root
            / (
                "runs/bench_idk_inference_smoke.json"
                if args.smoke
                else "benchmarks/results/idk_inference.json"
            )
        )
    import torch

    from teachbot.embedded.export import export_agent
    from teachbot.embedded.qpolicy import QPolicy
    from teachbot.envs.grasp_grid import render_image
    from teachbot.robots.pi_arm.grasper import preprocess

    torch.set_num_threads(1)
    number, repeat = (200, 3) if args.smoke else (5000, 7)
    res: dict = {
        "loadavg_before": list(os.getloadavg()),
        "cpu_count": os.cpu_count(),
        "machine": platform.machine(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "torch": torch.__version__,
        "smoke": args.smoke,
        "targets": {"inference_us": 50, "file_kb": 20},
    }
    tmp = Path(tempfile.mkdtemp(prefix="idk_bench_"))
    for grid, heads in ((10, 1), (20, 1), (10, 5), (20, 5), (10, 10)):
        env, ag = train(grid, 300 if args.smoke else 3000, heads)
        obs = env.reset(seed=1)[0]
        row: dict = {"parameters": int(sum(w.size + b.size for w, b in zip(ag.q.W, ag.q.b)))}
        for dtype in ("float16", "float32"):
            p = export_agent(ag, tmp / f"g{grid}_{dtype}.npz", dtype=dtype)
            pol = QPolicy.load(str(p), seed=0)
            row[dtype] = {
                "file_bytes": p.stat().st_size,
                "act": per_call_us(lambda pol=pol, obs=obs: pol.act(obs), number, repeat),
            }
            imgs = np.stack(
                [
                    render_image(grid, r, c, z).reshape(-1)
                    for r in range(grid)
                    for c in range(grid)
                    for z in (0, 1)
                ]
            )
            if heads == 1:
                ref = ag.q.forward(imgs).argmax(1)
            else:  # the heads' rule: the ensemble's action, or IDK where the heads disagree
                ref = np.where(ag.idk_images(imgs), 7, ag.q_batch(imgs)[:, :7].argmax(1))
            row[dtype]["greedy_agreement_with_training_net"] = float(
                np.mean([pol.greedy(x) == a for x, a in zip(imgs, ref)])
            )
        net = ag.q.to_torch()
        xt = torch.from_numpy(obs[None])

        def torch_act(net=net, xt=xt) -> int:
            with torch.no_grad():
                return int(net(xt).argmax())

        row["torch_forward_argmax"] = per_call_us(torch_act, max(number // 5, 50), repeat)
        row["heads"] = heads
        res[f"grid{grid}" + (f"_heads{heads}" if heads > 1 else "")] = row
    frame = np.random.default_rng(0).integers(0, 256, (480, 640, 3), dtype=np.uint8)
    res["preprocess_640x480_to_10x10"] = per_call_us(
        lambda: preprocess(frame, 10), max(number // 50, 20), repeat
    )
    res["loadavg_after"] = list(os.getloadavg())
    for key in ("grid10", "grid10_heads5"):
        g10 = res[key]["float16"]
        res[f"meets_targets_{key}_float16"] = {
            "inference_wall_median": g10["act"]["median_us"] <= 50,
            "inference_cpu_median": g10["act"]["cpu_median_us"] <= 50,
            "file": g10["file_bytes"] <= 20 * 1024,
        }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=2) + "\n")
    print(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
