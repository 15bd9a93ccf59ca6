"""N seeds of arm-reach DDPG+HER in one process (``--seeds N``) vs one seed trained alone (issue 17).

Pre-registered (before the first run): settings of ``configs/arm-reach-ddpg.toml`` (Table 4.1 nets
3 x 256, batch 256, HER future k = 4, 50 gradient steps after each 50-step episode, one episode of
random warm-up) on a short budget (``--steps``, default 500 = 10 episodes; one 2-episode evaluation
at the end). Repetitions alternate: 1 seed with the ordinary ``Trainer``, then N seeds with
``VecTrainer``, ``--reps`` times, so both see the same load on the shared machine. Metric: the ratio
of median wall times, N seeds / 1 seed (target for N = 8: <= 2.5); CPU-time ratio and the load
average beside it. No statistical test: a timing ratio on a shared machine, reported with its spread.

Round 4 (``--threads 1,2``): the N-seed run is timed with ``seed_threads`` 1 and 2 (T threads
step seed groups at once, every kernel 1-threaded, so seeds stay bit-identical to single runs at
either setting); each rep runs 1 seed before each N-seed run. Every run's wall time is split into
update rounds, run reports (report.md and plots) and the rest (env steps, acting, buffers,
evaluation, checkpoints, CSVs).

Also printed: the *matmul floor*, the time the N seeds' update matmuls alone need at this machine's
measured batched-matmul rate in the run's schedule (``update_macs`` x gradient steps x N / rate,
T threads each multiplying its own seed group), as a multiple of the 1-seed wall time; and a
*profiled floor*: the per-seed gradient step of ``profile_round`` (one seed group's tape call by
call: 256-wide products, small products, elementwise passes, Adam, Python, soft update, HER
sampling) x steps x N / T, plus the N-seed run's measured time outside update rounds. Every seed
does the same gradient steps, so a stacked update still does N times the FLOPs: where a floor is
above 2.5, the target cannot be met on this machine with this schedule.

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
from functools import partial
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


def _op_kind(op: Any) -> str:
    """Category of one tape call: matmul with every side >= 64 ("matmul"), other matmuls ("small
    matmul"), Adam, or everything else (elementwise passes and reductions)."""
    f = getattr(op, "func", op)
    name = getattr(f, "__name__", str(f))
    if name in ("bmm", "baddbmm"):
        ts = [a for a in getattr(op, "args", ()) if isinstance(a, torch.Tensor)][-2:]
        dims = [*ts[0].shape[1:], ts[1].shape[2]]
        return "matmul" if min(dims) >= 64 else "small matmul"
    return "adam" if name == "adam_step" else "elementwise"


def profile_round(seeds: int, threads: int, hidden: str, reps: int = 8) -> dict[str, Any]:
    """Where one update step of ``seeds`` stacked seeds goes (arm-reach dims, CONFIG's nets and batch).

    Per-call times of the tape of one seed group (seeds / threads seeds, 1 torch thread, run alone),
    by kind; Python = the step's wall time minus its calls; the soft update; per-seed HER sampling and
    ``batch_tensors``; then the whole step with ``threads`` groups at once (the trainer's schedule), as
    wall time per step for all seeds, against the same groups run one after the other."""
    from concurrent.futures import ThreadPoolExecutor

    from teachbot import make_env
    from teachbot.agents.base import build_agent
    from teachbot.agents.ddpg.agent import stack_agents
    from teachbot.agents.her import HERSampler
    from teachbot.buffers import ReplayBuffer

    torch.set_num_threads(1)
    env = make_env("arm-reach")
    ag_ov = {"hidden": hidden, "threads": 1, "device": "cpu"}
    agents = [build_agent("ddpg", env.observation_space, env.action_space, ag_ov, s) for s in range(seeds)]
    core = stack_agents(agents)
    B = int(CONFIG["batch_size"])
    bufs, rngs = [], [np.random.default_rng(s) for s in range(seeds)]
    sampler = HERSampler(env.unwrapped.compute_reward, "future", 4)  # type: ignore[attr-defined]
    for k in range(seeds):  # 10 random episodes per seed
        buf = ReplayBuffer(10_000, env.observation_space, env.action_space)
        for ep in range(10):
            obs, _ = env.reset(seed=1000 * k + ep)
            for _t in range(50):
                a = env.action_space.sample()
                nobs, r, term, trunc, _ = env.step(a)
                buf.add(obs, a, float(r), nobs, bool(term), bool(trunc))
                obs = nobs
                if term or trunc:
                    break
        agents[k].on_episode_end(buf)
        bufs.append(buf)
    env.close()
    g = max(1, seeds // threads)
    groups = [(lo, min(lo + g, seeds)) for lo in range(0, seeds, g)]

    def batch(lo: int, hi: int) -> tuple[torch.Tensor, ...]:
        ts = [agents[k].batch_tensors(sampler.sample(bufs[k], B, rngs[k])) for k in range(lo, hi)]
        return tuple(torch.stack([t[j] for t in ts]) for j in range(5))

    data = {gr: batch(*gr) for gr in groups}
    lo, hi = groups[0]
    for _ in range(3):
        core.update(*data[groups[0]], lo, hi)
    tape = core._tapes[(lo, hi, B)]
    ops = tape.grad_ops + tape.step_ops
    kinds = [_op_kind(op) for op in ops]
    per: dict[str, float] = {}
    wall_step = soft = sample = 0.0
    for _ in range(reps):
        with torch.no_grad():
            tape.load(*data[groups[0]])
            for op, kd in zip(ops, kinds):
                t0 = time.perf_counter()
                op()
                per[kd] = per.get(kd, 0.0) + time.perf_counter() - t0
        t0 = time.perf_counter()
        core.update(*data[groups[0]], lo, hi)
        t1 = time.perf_counter()
        core.soft_update(lo, hi)
        t2 = time.perf_counter()
        batch(lo, hi)
        t3 = time.perf_counter()
        wall_step, soft, sample = wall_step + t1 - t0, soft + t2 - t1, sample + t3 - t2
    n = hi - lo
    per = {k: v / reps / n for k, v in per.items()}  # seconds per seed and gradient step
    wall_step, soft, sample = wall_step / reps / n, soft / reps / n, sample / reps / n
    calls = sum(per.values())  # timed one by one: includes the timer's own cost (a few us a call)
    per["python (step wall - calls)"] = max(0.0, wall_step - calls)
    per["soft update"] = soft
    per["HER sample + batch_tensors + stack"] = sample

    def steps(gr: tuple[int, int], m: int) -> None:
        for _ in range(m):
            core.update(*data[gr], *gr)
            core.soft_update(*gr)

    m = reps
    t0 = time.perf_counter()
    for gr in groups:
        steps(gr, m)
    serial = (time.perf_counter() - t0) / m
    with ThreadPoolExecutor(len(groups), initializer=torch.set_num_threads, initargs=(1,)) as ex:
        list(ex.map(lambda gr: steps(gr, 1), groups))  # warm the workers
        t0, c0 = time.perf_counter(), time.process_time()
        list(ex.map(lambda gr: steps(gr, m), groups))
        conc, conc_cpu = (time.perf_counter() - t0) / m, (time.process_time() - c0) / m
    return {
        "seeds": seeds,
        "threads": threads,
        "group_size": n,
        "per_seed_step_s_by_kind": per,
        "per_seed_step_s_total": sum(per.values()),
        "per_seed_update_wall_s (core.update alone)": wall_step,
        "per_seed_update_calls_s (sum of its calls, timed one by one)": calls,
        "tape_calls": len(ops),
        "all_seeds_step_wall_s_groups_one_after_another": serial,
        "all_seeds_step_wall_s_groups_at_once": conc,
        "all_seeds_step_cpu_s_groups_at_once": conc_cpu,
        "thread_speedup": serial / conc,
        "loadavg": list(os.getloadavg()),
    }


def timed(fn: Any) -> tuple[float, float]:
    t0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - t0, time.process_time() - c0


def matmul_rate_groups(hidden: int, batch: int, seeds: int, threads: int, reps: int = 30) -> float:
    """As :func:`matmul_rate` in the trainer's ``seed_threads`` schedule: ``threads`` threads, each
    1-threaded, each multiplying its own group of ``seeds / threads`` stacked matrices at once."""
    from concurrent.futures import ThreadPoolExecutor

    if threads == 1:
        return matmul_rate(hidden, batch, seeds, 1, reps)
    g = max(1, seeds // threads)
    mats = [(torch.randn(g, batch, hidden), torch.randn(g, hidden, hidden), torch.empty(g, batch, hidden))]
    mats *= threads

    def work(m: tuple[torch.Tensor, ...], n: int) -> None:
        for _ in range(n):
            torch.bmm(m[0], m[1], out=m[2])

    with ThreadPoolExecutor(threads, initializer=torch.set_num_threads, initargs=(1,)) as ex:
        list(ex.map(lambda m: work(m, 3), mats))
        t0 = time.perf_counter()
        list(ex.map(lambda m: work(m, reps), mats))
        dt = time.perf_counter() - t0
    return reps * threads * g * batch * hidden * hidden / dt


class Clock:
    """Wall time spent inside a wrapped callable (update rounds, run reports)."""

    def __init__(self) -> None:
        self.s = 0.0

    def wrap(self, fn: Any) -> Any:
        def inner(*a: Any, **k: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                self.s += time.perf_counter() - t0

        return inner


def run_timed(make: Any) -> dict[str, float]:
    """Build a trainer with ``make()``, train it; wall, CPU, and the wall inside update rounds and
    run reports (the rest: env steps, acting, buffers, evaluation, checkpoints, CSVs)."""
    import teachbot.report

    t = make()
    upd, rep = Clock(), Clock()
    t.update_round = upd.wrap(t.update_round)
    orig = teachbot.report.write_run_report
    teachbot.report.write_run_report = rep.wrap(orig)
    try:
        w, c = timed(t.train)
    finally:
        teachbot.report.write_run_report = orig
        torch.set_num_threads(1)
    return {
        "wall": w,
        "cpu": c,
        "update_wall": upd.s,
        "report_wall": rep.s,
        "other_wall": w - upd.s - rep.s,
        "gradient_steps_per_seed": int(t.updates if np.ndim(t.updates) == 0 else t.updates[0]),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--smoke", action="store_true")
    p.add_argument("--seeds", type=int, default=8)
    p.add_argument("--steps", type=int, default=500)
    p.add_argument("--reps", type=int, default=2)
    p.add_argument("--out", type=Path, default=None)
    p.add_argument(
        "--threads",
        default="1,2",
        help="seed_threads of the N-seed runs, comma-separated (each run 1-threaded kernels, seeds "
        "bit-identical to single runs); every rep runs 1 seed before each of them",
    )
    p.add_argument("--profile-only", action="store_true", help="only the per-step profile (profile_round)")
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    threads = [int(t) for t in str(a.threads).split(",")]
    ov = dict(CONFIG)
    if a.smoke:
        a.seeds, a.steps, a.reps = 2, 100, 1
        ov.update({"gradient_steps": 5, "agent.hidden": "(32, 32)"})
    out = a.out or (Path(tempfile.gettempdir()) / "vec_seeds_smoke.json" if a.smoke else RESULTS)
    ov.update({"steps": a.steps, "eval_every": a.steps, "checkpoint_every": a.steps})
    hidden = tuple(int(h) for h in str(ov["agent.hidden"]).strip("()").split(",") if h.strip())
    B = int(ov["batch_size"])
    profiles = {
        t: profile_round(a.seeds, t, str(ov["agent.hidden"]), reps=2 if a.smoke else 8) for t in threads
    }
    for t, pr in profiles.items():
        kinds = ", ".join(f"{k} {v * 1e3:.2f}" for k, v in pr["per_seed_step_s_by_kind"].items())
        print(
            f"profile, {a.seeds} seeds in groups of {pr['group_size']}: per seed and step (ms): {kinds}; "
            f"all seeds' step {pr['all_seeds_step_wall_s_groups_at_once'] * 1e3:.1f} ms wall with {t} "
            f"thread(s) ({pr['thread_speedup']:.2f}x the groups one after another; load {pr['loadavg'][0]:.1f})",
            flush=True,
        )
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(0 if a.profile_only else a.reps):
            for t in threads:
                load0 = list(os.getloadavg())
                solo = run_timed(
                    partial(Trainer, "arm-reach", "ddpg", Path(tmp) / f"solo{rep}_{t}", {**ov, "seed": 0})
                )
                vec = run_timed(
                    partial(
                        VecTrainer,
                        "arm-reach",
                        "ddpg",
                        Path(tmp) / f"vec{rep}_{t}",
                        list(range(a.seeds)),
                        ov,
                        seed_threads=t,
                    )
                )
                rows.append(
                    {
                        "rep": rep,
                        "seed_threads": t,
                        "solo": solo,
                        "vec": vec,
                        "wall_ratio": vec["wall"] / solo["wall"],
                        "cpu_ratio": vec["cpu"] / solo["cpu"],
                        "loadavg_before": load0,
                        "loadavg_after": list(os.getloadavg()),
                    }
                )
                print(
                    f"rep {rep}: 1 seed {solo['wall']:.1f} s wall ({solo['cpu']:.1f} s CPU; updates "
                    f"{solo['update_wall']:.1f}, report {solo['report_wall']:.1f}), {a.seeds} seeds on {t} "
                    f"thread(s) {vec['wall']:.1f} s wall ({vec['cpu']:.1f} s CPU; updates {vec['update_wall']:.1f}, "
                    f"report {vec['report_wall']:.1f}, rest {vec['other_wall']:.1f}): x{vec['wall'] / solo['wall']:.2f} "
                    f"wall (load {load0[0]:.1f})",
                    flush=True,
                )
    from teachbot import make_env

    env = make_env("arm-reach")
    sp = env.observation_space
    obs_dim = int(sp["observation"].shape[0] + sp["desired_goal"].shape[0])
    act_dim = int(env.action_space.shape[0])
    env.close()
    macs = update_macs(obs_dim, act_dim, hidden, B)
    res: dict[str, Any] = {
        "seeds": a.seeds,
        "update_macs_per_gradient_step": macs,
        "env_steps_per_seed": a.steps,
        "settings": ov,
        "smoke": a.smoke,
        "profiles": {str(t): pr for t, pr in profiles.items()},
        "reps": rows,
        "target_wall_ratio": 2.5,
        "torch": torch.__version__,
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
    }
    for t in threads:
        rs = [r for r in rows if r["seed_threads"] == t]
        rate = matmul_rate_groups(hidden[0], B, a.seeds, t)
        pr = profiles[t]
        summary: dict[str, Any] = {"measured_bmm_macs_per_s": rate}
        if rs:
            w1 = float(np.median([r["solo"]["wall"] for r in rs]))
            wn = float(np.median([r["vec"]["wall"] for r in rs]))
            g = rs[-1]["solo"]["gradient_steps_per_seed"]
            flop_floor = a.seeds * g * macs / rate
            # the update at the profile's per-seed step time, all of it split perfectly over t threads,
            # plus the N-seed run's measured time outside update rounds (env, acting, eval, reports)
            upd_floor = a.seeds * g * pr["per_seed_step_s_total"] / t
            outside = float(np.median([r["vec"]["wall"] - r["vec"]["update_wall"] for r in rs]))
            summary.update(
                {
                    "median_wall_1": w1,
                    f"median_wall_{a.seeds}": wn,
                    "median_wall_ratio": wn / w1,
                    "median_cpu_ratio": float(
                        np.median([r["vec"]["cpu"] for r in rs]) / np.median([r["solo"]["cpu"] for r in rs])
                    ),
                    "matmul_floor_s": flop_floor,
                    "matmul_floor_over_1_seed_wall": flop_floor / w1,
                    "update_floor_s (profile per-seed step x steps x seeds / threads)": upd_floor,
                    "outside_updates_s": outside,
                    "floor_over_1_seed_wall (update floor + outside)": (upd_floor + outside) / w1,
                    "target_met": wn / w1 <= 2.5,
                }
            )
            print(
                f"{a.seeds} seeds on {t} thread(s) / 1 seed: x{wn / w1:.2f} wall (target <= 2.5: "
                f"{'met' if wn / w1 <= 2.5 else 'MISSED'}); floors: matmuls alone at {rate / 1e9:.1f} GMAC/s "
                f"x{flop_floor / w1:.2f}, profiled update / {t} + the run's time outside updates "
                f"x{(upd_floor + outside) / w1:.2f}"
            )
        res[f"threads_{t}"] = summary
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
