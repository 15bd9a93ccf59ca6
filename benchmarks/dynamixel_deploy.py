"""serve-dynamixel on the fake XM430 bus (MuJoCo arm behind it): a deploy and a bus-level limit audit.

Pre-registered (issue 19, before the first run):

* **Deploy** (Deep RL for Robotic Manipulation §4.3, Table 4.2): the analytic IK policy (``teachbot deploy ik``), or a
  sim-trained run directory with ``--run``, drives ``arm-reach-rest`` over real HTTP on loopback
  through the serve-dynamixel stack (``DynamixelServerArm`` -> ``DynamixelArm`` -> dynamixel-sdk ->
  pty -> fake bus -> ``arm-reach-real``'s perturbed MuJoCo arm, real_seed 0). 20 episodes, goals
  seed 12345 (the goals of docs/real_robots.md's fake-server deployment), moves to completion.
  Metric: success (tool within 4 cm at the last of 50 steps) with a 95% Wilson interval, the
  Table 4.2-style per-axis error table. Expectation: IK success >= 0.95 as on the fake server
  (1.00 [0.96, 1.00] there); a lower figure is reported as a miss, not tuned away.
* **Sim-trained policy** (added before its run, second look): a DDPG+HER policy trained on
  ``arm-reach`` (the docs' command, seed 0) but with a reduced budget -- the checkpoint reached by
  06:15 UTC on the loaded machine, its step count reported -- deployed the same way (``--run DIR
  --compare-sim``): success with Wilson 95% intervals through serve-dynamixel and, on the same
  goals, in the ``arm-reach-real`` sim (no HTTP, no bus); two-sided Fisher exact test between the
  two. No success threshold is set for this reduced budget; the question is whether the bus path
  changes the policy's success (expected: p > 0.05, as on the fake server).
* **Limit audit**: 10,000 random move requests straight into the server (no client-side safety
  layer): even k: an absolute target drawn uniformly from the joint box widened by 30% of its span
  on each side; odd k: a relative move uniform in +-0.5 rad per joint; speed None or U(0.05, 3)
  rad/s; 90% one control period (``ticks=1``), 10% to completion; generator seed 0. Metric: goal
  positions written on the bus outside [JOINT_LOW, JOINT_HIGH] (the fake bus converts every
  WRITE/SYNC_WRITE goal back to radians with the physical mounting and counts it). Target: 0.

    python benchmarks/dynamixel_deploy.py [--episodes 20] [--actions 10000] [--run DIR] [--smoke]

Writes benchmarks/results/dynamixel_deploy.json (``--smoke``: 2 episodes, 300 actions, written
to ``--out``, never over the committed results).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("OMP_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[1]


def rig(real_seed: int = 0):
    from teachbot.robots.arm.dynamixel.calibration import load_calibration
    from teachbot.robots.arm.dynamixel.fake_bus import FakeDynamixelBus
    from teachbot.robots.arm.dynamixel.server import build
    from teachbot.robots.arm.model import HOME
    from teachbot.robots.arm.sim import real_arm

    cal = load_calibration()
    bus = FakeDynamixelBus(cal.ids, mounting=cal, sim=real_arm(real_seed), home=HOME)
    bus.start()
    arm = build(bus.port, 1_000_000, cal, realtime=False, latency_timer_ms=150)
    return bus, arm


def task_settings(run: str, env_name: str) -> dict:
    """The run's task settings (goal mode, action scale, ...) for ``env_name``, as ``teachbot deploy``."""
    from teachbot.commands.deploy import run_config
    from teachbot.envs.spec import task_kwargs

    return task_kwargs(env_name, run_config(run).get("env_kwargs", {}))


def deploy(run: str, episodes: int, seed: int) -> dict:
    from teachbot.commands.deploy import axis_summary, error_table, load_policy, wilson
    from teachbot.registry import make_env
    from teachbot.robots.arm.dynamixel.server import real_arm_app
    from teachbot.robots.arm.server.app import ServerThread

    bus, arm = rig()
    t0, c0 = time.monotonic(), time.process_time()
    with ServerThread(real_arm_app(arm, None, None)) as srv:
        env = make_env(
            "arm-reach-rest", url=srv.url, move_timeout=60.0, **task_settings(run, "arm-reach-rest")
        )
        try:
            from teachbot.commands.deploy import run_episodes

            res = run_episodes(
                env, load_policy(run, env), episodes, seed, None, label=f"{run} on serve-dynamixel"
            )
        finally:
            env.close()
    wall, cpu = time.monotonic() - t0, time.process_time() - c0
    arm.shutdown()
    arm.backend.close()
    bus.close()
    rows = [r for r in res["episodes"] if "error" in r]
    k = sum(r["success"] for r in rows)
    lo, hi = wilson(k, len(rows))
    table = error_table(rows, None, min(5, len(rows)))
    print(table)
    print(axis_summary(run, res))
    return {
        "run": run,
        "episodes": len(rows),
        "seed": seed,
        "success_rate": res["success_rate"],
        "wilson95": [lo, hi],
        "final_distance_mean_m": res["final_distance_mean"],
        "mean_abs_error_m": np.mean([np.abs(r["error"]) for r in rows], axis=0).tolist(),
        "table": table,
        "bus": {"goal_writes": bus.goal_writes, "violations": bus.violations, "packets": dict(bus.counts)},
        "wall_s": wall,
        "cpu_s_main_process": cpu,
    }


def compare_sim(run: str, episodes: int, seed: int, dep: dict) -> dict:
    """The same policy on the same goals in ``arm-reach-real`` (no HTTP, no bus); Fisher exact test."""
    from scipy.stats import fisher_exact

    from teachbot.commands.deploy import load_policy, run_episodes, wilson
    from teachbot.registry import make_env

    env = make_env("arm-reach-real", **task_settings(run, "arm-reach-real"))
    try:
        s = run_episodes(env, load_policy(run, env), episodes, seed, None, label="arm-reach-real")
    finally:
        env.close()
    n, k_sim = s["n"], int(round(s["success_rate"] * s["n"]))
    k_bus = int(round(dep["success_rate"] * dep["episodes"]))
    p = fisher_exact([[k_bus, dep["episodes"] - k_bus], [k_sim, n - k_sim]])[1]
    print(f"sim arm-reach-real: success {s['success_rate']:.2f} over {n}; bus vs sim Fisher p = {p:.3f}")
    return {
        "success_rate": s["success_rate"],
        "wilson95": list(wilson(k_sim, n)),
        "final_distance_mean_m": s["final_distance_mean"],
        "fisher_p_bus_vs_sim": float(p),
    }


def audit(n_actions: int, seed: int = 0) -> dict:
    from teachbot.robots.arm.model import JOINT_HIGH, JOINT_LOW

    bus, arm = rig()
    rng = np.random.default_rng(seed)
    span = JOINT_HIGH - JOINT_LOW
    codes: dict[int, int] = {}
    t0 = time.monotonic()
    for k in tqdm(range(n_actions), desc="random actions", mininterval=2.0):
        speed = None if rng.random() < 0.5 else float(rng.uniform(0.05, 3.0))
        ticks = 1 if rng.random() < 0.9 else None
        if k % 2 == 0:
            code, _ = arm.move(
                f"a{k}", (JOINT_LOW + rng.uniform(-0.3, 1.3, 4) * span).tolist(), "absolute", speed, ticks
            )
        else:
            code, _ = arm.move(f"r{k}", rng.uniform(-0.5, 0.5, 4).tolist(), "relative", speed, ticks)
        codes[code] = codes.get(code, 0) + 1
        while arm.moving:
            time.sleep(0.0002)
    out = {
        "actions": n_actions,
        "seed": seed,
        "http_codes": {str(c): n for c, n in sorted(codes.items())},
        "server_refusals_outside_limits": int(arm.stats["violations"]),
        "server_ticks": int(arm.stats["ticks"]),
        "bus_goal_writes": bus.goal_writes,
        "bus_violations": bus.violations,
        "bus_worst_excess_rad": bus.worst_excess,
        "bus_packets": dict(bus.counts),
        "arm_error_at_end": arm.error,
        "wall_s": time.monotonic() - t0,
    }
    arm.shutdown()
    arm.backend.close()
    bus.close()
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--actions", type=int, default=10_000)
    ap.add_argument("--run", default="ik", help="'ik' or a run directory of a sim-trained policy")
    ap.add_argument("--seed", type=int, default=12345, help="goal seed of the deploy")
    ap.add_argument(
        "--compare-sim", action="store_true", help="the same policy on the same goals in arm-reach-real"
    )
    ap.add_argument("--no-audit", action="store_true")
    ap.add_argument("--smoke", action="store_true")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    if a.smoke:
        a.episodes, a.actions = 2, 300
    out = Path(a.out) if a.out else None
    if out is None:
        out = (
            Path("dynamixel_deploy_smoke.json")
            if a.smoke
            else ROOT / "benchmarks/results/dynamixel_deploy.json"
        )
    res = {"load_avg_start": os.getloadavg(), "deploy": deploy(a.run, a.episodes, a.seed), "smoke": a.smoke}
    if a.compare_sim:
        res["sim"] = compare_sim(a.run, a.episodes, a.seed, res["deploy"])
    res["audit"] = None if a.no_audit else audit(a.actions)
    res["load_avg_end"] = os.getloadavg()
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=2, default=str))
    d, au = (
        res["deploy"],
        res["audit"]
        or {"actions": 0, "server_refusals_outside_limits": 0, "bus_goal_writes": 0, "bus_violations": 0},
    )
    print(
        f"deploy {d['run']}: success {d['success_rate']:.2f} [{d['wilson95'][0]:.2f}, {d['wilson95'][1]:.2f}] "
        f"over {d['episodes']} episodes; bus violations {d['bus']['violations']} of {d['bus']['goal_writes']} writes"
    )
    print(
        f"audit: {au['actions']} random actions, {au['server_refusals_outside_limits']} refused by the server, "
        f"{au['bus_goal_writes']} goal writes on the bus, {au['bus_violations']} outside the limits -> {out}"
    )
    return 0 if au["bus_violations"] == 0 and d["bus"]["violations"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
