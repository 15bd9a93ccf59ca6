"""N seeds of arm-reach DDPG+HER in one process (``--seeds N``) vs one seed trained alone (issue 17).

Pre-registered (before the first run): settings of ``configs/arm-reach-ddpg.toml`` (Table 4.1 nets
3 x 256, batch 256, HER future k = 4, 50 gradient steps after each 50-step episode, one episode of
random warm-up) on a short budget (``--steps``, default 500 = 10 episodes; one 2-episode evaluation
at the end). Repetitions alternate: 1 seed with the ordinary ``Trainer``, then N seeds with
``VecTrainer``, ``--reps`` times, so both see the same load on the shared machine. Metric: the ratio
of median wall times, N seeds / 1 seed (target for N = 8: <= 2.5); CPU-time ratio and the load
average beside it. No statistical test: a timing ratio on a shared machine, reported with its spread.

Also printed: the *matmul floor*, the time the N seeds' update matmuls alone need at this machine's
measured batched-matmul rate (``update_macs`` x gradient steps x N / rate), as a multiple of the
1-seed wall time. Every seed does the same gradient steps, so a stacked update still does N times
the FLOPs: where the floor is above 2.5, the target cannot be met on this machine by any schedule.
``--vec-threads 2`` lets the N-seed run use both cores (seeds are then not bit-identical to single
runs: multi-threaded kernels split the sums differently).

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


def update_macs(obs_dim: int, act_dim: int, hidden: tuple[int, ...], batch: int) -> int:
    """Multiply-accumulates of one DDPG gradient step (fused.py's schedule): the target actor and
    critic on s' (forward), the actor on s (forward), the critic on 2B rows [s, a; s, mu(s)]
    (forward and input-gradient backward), critic weight gradients on B rows, actor backward."""

    def mlp(n_in: int, n_out: int) -> int:
        dims = [n_in, *hidden, n_out]
        return sum(a * b for a, b in zip(dims[:-1], dims[1:]))

    actor, critic = mlp(obs_dim, act_dim), mlp(obs_dim + act_dim, 1)
    fwd = batch * (actor + critic) + batch * actor + 2 * batch * critic  # targets; mu(s); Q on 2B
    bwd = 2 * batch * critic + batch * critic + 2 * batch * actor  # dX on 2B; dW on B; actor dX+dW
    return fwd + bwd


def matmul_rate(hidden: int, batch: int, seeds: int, threads: int, reps: int = 30) -> float:
    """Measured multiply-accumulates per second of this machine's batched matmul at the update's
    shapes ((seeds, batch, hidden) @ (seeds, hidden, hidden)) with ``threads`` torch threads."""
    old = torch.get_num_threads()
    torch.set_num_threads(threads)
    a, b = torch.randn(seeds, batch, hidden), torch.randn(seeds, hidden, hidden)
    out = torch.empty(seeds, batch, hidden)
    for _ in range(3):
        torch.bmm(a, b, out=out)
    t0 = time.perf_counter()
    for _ in range(reps):
        torch.bmm(a, b, out=out)
    dt = time.perf_counter() - t0
    torch.set_num_threads(old)
    return reps * seeds * batch * hidden * hidden / dt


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
    p.add_argument(
        "--vec-threads",
        type=int,
        default=1,
        help="torch threads of the N-seed run (1: seeds bit-identical to single runs; 2 uses both cores)",
    )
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
            vov = {**ov, "agent.threads": a.vec_threads}
            vec = VecTrainer("arm-reach", "ddpg", Path(tmp) / f"vec{rep}", list(range(a.seeds)), vov)
            wn, cn = timed(vec.train)
            torch.set_num_threads(1)
            updates = int(solo.updates)
            rows.append(
                {
                    "rep": rep,
                    "wall_1": w1,
                    "cpu_1": c1,
                    f"wall_{a.seeds}": wn,
                    f"cpu_{a.seeds}": cn,
                    "wall_ratio": wn / w1,
                    "gradient_steps_per_seed": updates,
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
    # The floor: the N seeds' update matmuls alone, at this machine's measured batched-matmul rate
    # (with the N-seed run's threads), against the target's 2.5 x the 1-seed wall time.
    from teachbot import make_env

    env = make_env("arm-reach")
    sp = env.observation_space
    obs_dim = int(sp["observation"].shape[0] + sp["desired_goal"].shape[0])
    act_dim = int(env.action_space.shape[0])
    env.close()
    hidden = tuple(int(h) for h in str(ov["agent.hidden"]).strip("()").split(",") if h.strip())
    macs = update_macs(obs_dim, act_dim, hidden, int(ov["batch_size"]))
    rate = matmul_rate(hidden[0], int(ov["batch_size"]), a.seeds, a.vec_threads)
    floor_s = a.seeds * rows[-1]["gradient_steps_per_seed"] * macs / rate
    res = {
        "seeds": a.seeds,
        "vec_threads": a.vec_threads,
        "update_macs_per_gradient_step": macs,
        "measured_bmm_macs_per_s": rate,
        "matmul_floor_s_for_all_seeds": floor_s,
        "matmul_floor_over_1_seed_wall": floor_s / float(np.median(w1s)),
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
        f"floor: the {a.seeds} seeds' update matmuls alone take {floor_s:.1f} s at the measured "
        f"{rate / 1e9:.1f} GMAC/s = x{res['matmul_floor_over_1_seed_wall']:.2f} of the 1-seed wall time"
    )
    print(
        f"{a.seeds} seeds / 1 seed: x{res['median_wall_ratio']:.2f} wall, x{res['median_cpu_ratio']:.2f} CPU "
        f"(target <= 2.5: {'met' if res['target_met'] else 'MISSED'}); wrote {out}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
