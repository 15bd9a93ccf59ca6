"""Teach any goal: `teach` with its defaults at goals spread over the arm's workspace.

The claim: a few demonstration videos and a goal image teach the simulated OpenMANIPULATOR-X the
goal shown, wherever it is in the reachable workspace that the camera sees (joint 1 from about
-90 deg to +90 deg, low and high, near and far), with the default learner and no true position
used by the learner or by the choice of the policy.

Pre-registered design (written before the confirmation run; nothing below is tuned on it):

* Goals (``--set any``): 8 goals, one per cell of 4 bins of the goal's azimuth about joint 1
  (-90..-45, -45..0, 0..45, 45..90 deg) x 2 heights (tool below / above 0.17 m), each the first
  draw of ``sample_goal('front', rng)`` (``rng = default_rng(GOAL_SEED)``, drawn in turn) that
  falls in its cell, lies inside the camera image and is >= 6 cm from the fixed goal
  (0.17, 0, 0.17). ``GOAL_SEED = 29_001`` (no earlier experiment used it).
* Per goal: 15 demos (``make_demos(goal=g, n=15, frames=100, seed=2_000 + k)``), then ``teach``
  with its defaults (learner, steps, perception) at seeds 31, 32, 33 (fresh), evaluations of 20
  episodes (``--eval-episodes 20``).
* Metric: success = the tool within 4 cm of the goal's true position at the end of an evaluation
  episode, of the final evaluation (the policy at the end of training; chosen without the true
  position). Per goal: the mean over the 3 seeds.
* Targets: median over goals >= 0.8, every goal >= 0.6, mean final distance <= 3 cm; every later
  evaluation >= 0.6 once one reached 0.8 (reported per run).
* ``--set reuse`` (perception once, many goals): one perception model trained on 16 demos to 4
  goals (``--set any``'s cells 0, 2, 5, 7), then ``teach --perception`` at 4 goals no demo reached
  (one per azimuth bin, drawn as above from ``default_rng(29_002)``), seeds 31-33; the same targets.
* ``--set demos``: success against the number of demos (3, 5, 10, 15) at ``fresh``'s goals, seed
  41, demos seeded as ``fresh``'s (2_200 + k): the 15-demo point is ``fresh``'s own run at seed 41
  (the same job, not run twice).
* ``--set fresh`` (a second confirmation on the current code, registered before its run): 8 new
  goals drawn as ``any``'s from ``default_rng(29_003)`` (``FRESH_SEED``), demos seeded 2_200 + k,
  seeds 41, 42, 43 (``FRESH_SEEDS``, unused before), otherwise ``any``'s design and targets.
* ``--set camera`` (the goal estimate under camera moves): at ``any``'s goals, the goal-pose search
  alone (no learner): 40 resets of the image env (``goal_space=pose``, ``explore=0.05``: its looks
  around the estimate), each followed by 10 uniform random actions (``default_rng(7)``), with the
  camera clean and at two draws of :class:`~teachbot.perception.demos.Randomization` (defaults:
  camera moved up to 3 cm / 3 deg, random colours and light, 3 distractors; draws
  ``default_rng(101)`` and ``(102)``), the goal image taken by the same camera. Reported: the
  estimate's tool error and the Spearman with minus the true tool distance (within 8 cm / over the
  workspace, as below) of the reward (``tool_spearman_*``: minus the tool's distance to the
  estimate's) and of pets-head's planner cost (``pose_spearman_*``: the distance over the whole
  pose, joints 3, 4 and the tool). The perception model is
  ``teach``'s default, untrained above its pre-trained base (the goal estimate uses the base only).
* Reward precision (clean camera): per run, the Spearman of its final reward with minus the true
  tool distance over poses within 8 cm of the goal and over the workspace (target >= 0.9 both), and
  the error of the goal position the run read from the goal image (reported; never used).

CPU: each ``teach`` records its process CPU, wall time and load average in its report.json;
``--workers 2`` runs two at a time. Results: ``benchmarks/results/teach_any_goal/<set>/``
(per-run report.json files, summary.json, plots). Re-running skips runs whose report.json exists.

    python benchmarks/bench_teach_goals.py --set any --workers 2
    python benchmarks/bench_teach_goals.py --set any --smoke      # 1 goal, 1 seed, tiny budget
    python benchmarks/bench_teach_goals.py --set camera           # the goal estimate under camera moves
"""

from __future__ import annotations

import argparse
import contextlib
import json
import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

#: worker processes start fresh: the reuse set trains its shared perception (torch, OpenMP threads)
#: in this process first, and a worker forked after that can deadlock
SPAWN = multiprocessing.get_context("spawn")

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "teach_any_goal"
GOAL_SEED, REUSE_SEED, FRESH_SEED = 29_001, 29_002, 29_003
SEEDS = (31, 32, 33)
FRESH_SEEDS = (41, 42, 43)
AZIMUTH_BINS = ((-90, -45), (-45, 0), (0, 45), (45, 90))
HEIGHT_SPLIT = 0.17  # [m]


def cell_of(g: np.ndarray) -> tuple[int, int]:
    az = float(np.degrees(np.arctan2(g[1], g[0])))
    a = next((i for i, (lo, hi) in enumerate(AZIMUTH_BINS) if lo <= az < hi), len(AZIMUTH_BINS) - 1)
    return a, int(g[2] >= HEIGHT_SPLIT)


def spread_goals(seed: int, cells: list[tuple[int, int]]) -> list[np.ndarray]:
    """One goal per cell, in order: the first draw of the seeded stream that falls in it."""
    from teachbot.envs.arm.reach import FIXED_GOAL, sample_goal
    from teachbot.perception.demos import goal_in_view

    rng, out = np.random.default_rng(seed), []
    for cell in cells:
        for _ in range(100_000):
            g = sample_goal("front", rng)
            if cell_of(g) == cell and goal_in_view(g) and np.linalg.norm(g - FIXED_GOAL) >= 0.06:
                out.append(g)
                break
        else:  # pragma: no cover - every cell is reachable and visible
            raise RuntimeError(f"no goal found in cell {cell}")
    return out


def any_goals() -> list[np.ndarray]:
    return spread_goals(GOAL_SEED, [(a, h) for a in range(4) for h in range(2)])


def fresh_goals() -> list[np.ndarray]:
    return spread_goals(FRESH_SEED, [(a, h) for a in range(4) for h in range(2)])


def reuse_goals() -> list[np.ndarray]:
    return spread_goals(REUSE_SEED, [(a, a % 2) for a in range(4)])


def run_teach(job: dict[str, Any]) -> dict[str, Any]:
    """One job in a worker process: demos (cached) then teach; returns its report summary."""
    os.environ.setdefault("MUJOCO_GL", "osmesa")
    import torch

    torch.set_num_threads(1)
    from teachbot.perception.demos import make_demos
    from teachbot.pipelines.teach import teach

    out = Path(job["out"])
    if (out / "report.json").is_file():
        return json.loads((out / "report.json").read_text())
    demos = Path(job["demos"]) if job.get("demos") else None
    if demos is not None and not (demos / "demos.json").is_file():
        make_demos(
            demos, n=job["n"], frames=100, seed=job["demo_seed"], goal=job["demo_goals"], progress=False
        )
    goal_img = job["goal_image"]
    if goal_img is None:
        goal_img = str(demos / "goal.png")
    kw = dict(job.get("teach_kw", {}))
    s = teach(
        demos if not job.get("perception") else None,
        goal_img,
        out,
        seed=job["seed"],
        eval_episodes=job["eval_episodes"],
        progress=False,
        perception=job.get("perception"),
        **kw,
    )
    return s


def goal_image_job(goal: np.ndarray, folder: Path) -> str:
    """A goal image (and goal.json) of ``goal`` without demos: what a user photographs."""
    from teachbot.io import atomic_write_json
    from teachbot.perception.demos import ArmCamera, goal_configuration
    from teachbot.perception.video import write_image
    from teachbot.robots.arm.sim import SimArm

    folder.mkdir(parents=True, exist_ok=True)
    if not (folder / "goal.png").is_file():
        robot = SimArm()
        robot.connect()
        q = goal_configuration(goal)
        robot.reset(q)
        write_image(folder / "goal.png", ArmCamera(robot, 64)())
        robot.close()
        atomic_write_json(folder / "goal.json", {"goal_xyz": goal.tolist(), "goal_joints": q.tolist()})
    return str(folder / "goal.png")


def reward_precision(run: dict[str, Any], goal: np.ndarray, n: int = 400, seed: int = 0) -> dict[str, float]:
    """Spearman of the run's final reward with minus the true tool distance, over poses within 8 cm
    of the goal and over the workspace (:func:`teachbot.perception.poses.sample_pose_joints`): the
    reward of a tool- or pose-space run is minus the distance of the tool from the joint readings to
    the goal image's refined estimate of the tool (its report's ``goal_estimate``); for a pose-space
    run also ``cost_spearman_*``, the same for pets-head's planner cost (the distance over the whole
    pose: joints 3, 4 and the tool). NaN for embedding runs."""
    from scipy.stats import spearmanr

    from teachbot.perception.calibrate import pose_points
    from teachbot.perception.poses import sample_pose_joints
    from teachbot.robots.arm.kinematics import fk

    est = run.get("goal_estimate") or {}
    if "pose_m" not in est:
        return {"spearman_within_8cm": float("nan"), "spearman_all": float("nan")}
    rng = np.random.default_rng(seed)
    q, _ = sample_pose_joints(n, rng, goal)
    near, _ = sample_pose_joints(5 * n, rng, goal)
    near = near[np.linalg.norm(fk(near) - goal, axis=1) <= 0.08]
    out = {}
    for name, qs in (("spearman_all", q), ("spearman_within_8cm", near)):
        truth = -np.linalg.norm(fk(qs) - goal, axis=1)
        r = -np.linalg.norm(fk(qs) - np.asarray(est["tool_m"]), axis=1)
        out[name] = float(spearmanr(r, truth).statistic)
        if run.get("goal_space") == "pose":
            c = -np.linalg.norm(pose_points(qs) - np.asarray(est["pose_m"]), axis=1)
            out[f"cost_{name}"] = float(spearmanr(c, truth).statistic)
    return out


def pose_spearman(est: np.ndarray, goal: np.ndarray, n: int = 400, seed: int = 0) -> dict[str, float]:
    """Spearman with minus the true tool distance of the pose distance (9 values: the planner's cost)
    and of the reward (the tool's distance) to the estimate ``est``, over poses within 8 cm of ``goal`` and over the workspace."""
    from scipy.stats import spearmanr

    from teachbot.perception.calibrate import pose_points
    from teachbot.perception.poses import sample_pose_joints
    from teachbot.robots.arm.kinematics import fk

    rng = np.random.default_rng(seed)
    q, _ = sample_pose_joints(n, rng, goal)
    near, _ = sample_pose_joints(5 * n, rng, goal)
    near = near[np.linalg.norm(fk(near) - goal, axis=1) <= 0.08]
    out = {}
    for name, qs in (("all", q), ("within_8cm", near)):
        truth = -np.linalg.norm(fk(qs) - goal, axis=1)
        pose = -np.linalg.norm(pose_points(qs) - est, axis=1)
        tool = -np.linalg.norm(fk(qs) - est[6:9], axis=1)
        out[f"pose_spearman_{name}"] = float(spearmanr(pose, truth).statistic)
        out[f"tool_spearman_{name}"] = float(spearmanr(tool, truth).statistic)
    return out


#: camera conditions of --set camera: (name, Randomization draw seed or None for the clean camera)
CAMERA_CONDITIONS = (("clean", None), ("moved-101", 101), ("moved-102", 102))


def camera_job(job: dict[str, Any]) -> dict[str, Any]:
    """The goal-pose search alone at one goal and camera condition (see the module docstring)."""
    os.environ.setdefault("MUJOCO_GL", "osmesa")
    import torch

    torch.set_num_threads(1)
    from teachbot.perception.demos import Randomization
    from teachbot.registry import make_env

    goal = np.asarray(job["goal"], float)
    t0 = time.process_time()
    env = make_env(
        "arm-reach-image", model=job["model"], goal_xyz=goal.tolist(), goal_space="pose", explore=0.05
    )
    task = env.unwrapped.task
    view = None
    if job["camera_seed"] is not None:  # before the first reset: the goal image is taken by this camera
        view = task.frame_fn.randomize(Randomization(), np.random.default_rng(job["camera_seed"]))
    rng = np.random.default_rng(7)
    try:
        for r in range(job["resets"]):
            env.reset(seed=r)
            for _ in range(job["steps"]):
                env.step(rng.uniform(-1, 1, 4))
        est = task.calibration.refine()
        base = task.calibration.base_goal
    finally:
        env.close()
    return {
        "_goal": job["_goal"],
        "camera": job["camera"],
        "view": view,
        "estimate_error_m": float(np.linalg.norm(est[6:9] - goal)),
        "base_error_m": float(np.linalg.norm(base[6:9] - goal)),
        **pose_spearman(est, goal),
        "cpu_seconds": time.process_time() - t0,
    }


def run_camera(goals: list[np.ndarray], out: Path, workers: int, smoke: bool) -> dict[str, Any]:
    from teachbot.io import atomic_write_json
    from teachbot.perception.model import build_model, save_model
    from teachbot.pipelines.teach import default_embedding

    out.mkdir(parents=True, exist_ok=True)
    model = out / "model.pt"
    if not model.is_file():  # teach's default model; only its pre-trained base is used here
        save_model(model, build_model(default_embedding(), seed=0))
    conds = CAMERA_CONDITIONS[:2] if smoke else CAMERA_CONDITIONS
    jobs = [
        {
            "_goal": k,
            "goal": g.tolist(),
            "camera": name,
            "camera_seed": cs,
            "model": str(model),
            "resets": 3 if smoke else 40,
            "steps": 2 if smoke else 10,
        }
        for k, g in enumerate(goals)
        for name, cs in conds
    ]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers, mp_context=SPAWN) as pool:
        rows = list(pool.map(camera_job, jobs))
    for r in rows:
        print(
            f"goal {r['_goal']} {r['camera']}: estimate {r['estimate_error_m'] * 100:.2f} cm off (base "
            f"{r['base_error_m'] * 100:.1f} cm); Spearman within 8 cm: reward (tool) "
            f"{r['tool_spearman_within_8cm']:.2f}, planner cost (pose) {r['pose_spearman_within_8cm']:.2f}",
            flush=True,
        )
    err = [r["estimate_error_m"] for r in rows]
    summary = {
        "set": "camera",
        "smoke": smoke,
        "goals": [np.round(g, 4).tolist() for g in goals],
        "runs": rows,
        "estimate_error_m": {"median": float(np.median(err)), "max": float(np.max(err))},
        "pose_spearman_within_8cm_min": float(min(r["pose_spearman_within_8cm"] for r in rows)),
        "tool_spearman_within_8cm_min": float(min(r["tool_spearman_within_8cm"] for r in rows)),
        "wall_seconds": time.perf_counter() - t0,
        "loadavg_end": list(os.getloadavg()),
    }
    atomic_write_json(out / "summary.json", summary)
    plot_camera(summary, out / "estimate_by_camera.png")
    print(f"wrote {out / 'summary.json'}")
    return summary


def plot_camera(summary: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from teachbot.plots import savefig

    rows = summary["runs"]
    names = list(dict.fromkeys(r["camera"] for r in rows))
    goals = sorted({r["_goal"] for r in rows})
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    w = 0.8 / len(names)
    for i, name in enumerate(names):
        rs = {r["_goal"]: r for r in rows if r["camera"] == name}
        x = np.arange(len(goals)) + (i - (len(names) - 1) / 2) * w
        ax[0].bar(x, [rs[g]["estimate_error_m"] * 100 for g in goals], w, label=name)
        ax[1].bar(x, [rs[g]["tool_spearman_within_8cm"] for g in goals], w, label=f"{name}, reward (tool)")
        ax[1].plot(x, [rs[g]["pose_spearman_within_8cm"] for g in goals], "k_", ms=10,
                   label="planner cost (pose)" if i == 0 else None)  # fmt: skip
    ax[0].set(xticks=range(len(goals)), xlabel="goal", ylabel="goal estimate's tool error [cm]")
    ax[1].axhline(0.9, ls="--", color="0.4", lw=0.8, label="0.9")
    ax[1].set(xticks=range(len(goals)), xlabel="goal", ylabel="Spearman within 8 cm", ylim=(0, 1.05))
    ax[0].legend(fontsize=7)
    ax[1].legend(fontsize=6)
    fig.suptitle("goal-pose search alone (40 looks), clean and moved cameras", fontsize=9)
    savefig(fig, path)


def summarise(runs: list[dict[str, Any]], goals: list[np.ndarray], seeds: tuple[int, ...]) -> dict[str, Any]:
    per_goal = []
    for k, g in enumerate(goals):
        rs = [r for r in runs if r["_goal"] == k]
        succ = [r["final_success_rate"] for r in rs]
        dist = [r["final_distance_m"] for r in rs]
        later_ok = []
        for r in rs:  # once an evaluation reached 0.8, no later one below 0.6
            s = r["eval_success_rate"]
            first = next((i for i, x in enumerate(s) if x >= 0.8), None)
            later_ok.append(first is None or min(s[first:]) >= 0.6)
        prec = [reward_precision(r, g) for r in rs]
        est_err = [(r.get("goal_estimate") or {}).get("error_m", float("nan")) for r in rs]
        per_goal.append(
            {
                "goal_xyz": np.round(g, 4).tolist(),
                "goal_estimate_error_m_per_seed": est_err,
                "reward_spearman_within_8cm_per_seed": [p["spearman_within_8cm"] for p in prec],
                "reward_spearman_all_per_seed": [p["spearman_all"] for p in prec],
                "planner_cost_spearman_within_8cm_per_seed": [
                    p.get("cost_spearman_within_8cm", float("nan")) for p in prec
                ],
                "azimuth_deg": float(np.degrees(np.arctan2(g[1], g[0]))),
                "success_per_seed": succ,
                "success": float(np.mean(succ)) if succ else float("nan"),
                "final_distance_m_per_seed": dist,
                "final_distance_m": float(np.mean(dist)) if dist else float("nan"),
                "stable_after_0.8": all(later_ok),
                "cpu_seconds": [r["cpu_seconds"]["total"] for r in rs],
            }
        )
    succ = np.array([p["success"] for p in per_goal])
    dist = np.array([p["final_distance_m"] for p in per_goal])
    cpu = [c for p in per_goal for c in p["cpu_seconds"]]
    return {
        "goals": per_goal,
        "seeds": list(seeds),
        "median_success": float(np.median(succ)),
        "min_success": float(np.min(succ)),
        "mean_final_distance_m": float(np.mean(dist)),
        "reward_spearman_within_8cm_min": float(
            np.nanmin([x for p in per_goal for x in p["reward_spearman_within_8cm_per_seed"]] or [np.nan])
        ),
        "reward_spearman_all_min": float(
            np.nanmin([x for p in per_goal for x in p["reward_spearman_all_per_seed"]] or [np.nan])
        ),
        "goal_estimate_error_m_max": float(
            np.nanmax([x for p in per_goal for x in p["goal_estimate_error_m_per_seed"]] or [np.nan])
        ),
        "targets": {
            "median_success>=0.8": bool(np.median(succ) >= 0.8),
            "every_goal>=0.6": bool(np.min(succ) >= 0.6),
            "mean_final_distance<=3cm": bool(np.mean(dist) <= 0.03),
            "stable_after_0.8": all(p["stable_after_0.8"] for p in per_goal),
        },
        "cpu_seconds_per_teach": {"median": float(np.median(cpu)), "max": float(np.max(cpu))}
        if cpu
        else None,
    }


def plot_demos(summary: dict[str, Any], path: Path, title: str) -> None:
    """``--set demos``: success and final distance against the number of demos, one line per goal."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from teachbot.plots import savefig

    counts = sorted(summary["by_demos"], key=int)
    n = [int(c) for c in counts]
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    for k, g in enumerate(summary["by_demos"][counts[0]]["goals"]):
        label = f"goal {k}: {g['azimuth_deg']:.0f}°, {g['goal_xyz'][2]:.2f} m"
        ax[0].plot(n, [summary["by_demos"][c]["goals"][k]["success"] for c in counts], "o-", label=label)
        ax[1].plot(n, [100 * summary["by_demos"][c]["goals"][k]["final_distance_m"] for c in counts], "o-")
    ax[0].axhline(0.8, ls="--", color="0.4", lw=0.8)
    ax[0].set(xticks=n, xlabel="demos", ylabel="success within 4 cm", ylim=(0, 1.05))
    ax[0].legend(fontsize=7)
    ax[1].set(xticks=n, xlabel="demos", ylabel="mean final distance [cm]", ylim=(0, None))
    fig.suptitle(title, fontsize=9)
    savefig(fig, path)


def plot(summary: dict[str, Any], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from teachbot.plots import savefig

    gs = summary["goals"]
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    x = np.arange(len(gs))
    ax[0].bar(x, [g["success"] for g in gs], color="tab:green", label="mean over seeds")
    for i, g in enumerate(gs):
        ax[0].plot(
            [i] * len(g["success_per_seed"]), g["success_per_seed"], "k.", label="seed" if i == 0 else None
        )
    ax[0].axhline(0.8, ls="--", color="0.4", lw=0.8, label="0.8")
    ax[0].set(
        xticks=x,
        xticklabels=[f"{g['azimuth_deg']:.0f}°\n{g['goal_xyz'][2]:.2f} m" for g in gs],
        xlabel="goal (azimuth about joint 1, height)",
        ylabel="success within 4 cm",
        ylim=(0, 1.05),
    )
    ax[0].legend(fontsize=7)
    xy = np.array([g["goal_xyz"] for g in gs])
    sc = ax[1].scatter(xy[:, 1], xy[:, 0], c=[g["success"] for g in gs], cmap="RdYlGn", vmin=0, vmax=1, s=80)
    ax[1].plot([0], [0], "ks", label="arm base")
    ax[1].set(xlabel="y [m] (left +)", ylabel="x [m] (front)", title="goals seen from above", aspect="equal")
    ax[1].invert_xaxis()
    ax[1].legend(fontsize=7)
    fig.colorbar(sc, ax=ax[1], label="success")
    fig.suptitle(title, fontsize=9)
    savefig(fig, path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--set", choices=("any", "reuse", "demos", "camera", "fresh"), default="any")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seeds", help=f"default {SEEDS} ({FRESH_SEEDS} for --set fresh and demos)")
    ap.add_argument("--goals", type=int, help="only the first N goals (a partial look, reported as such)")
    ap.add_argument(
        "--smoke", action="store_true", help="1 goal, 1 seed, tiny budget (CI's check that it runs)"
    )
    ap.add_argument("--out", default=str(RESULTS))
    ap.add_argument(
        "--summarise",
        action="store_true",
        help="run nothing: summarise the runs already done (a stopped run; reported as partial)",
    )
    a = ap.parse_args(argv)
    default_seeds = FRESH_SEEDS if a.set in ("fresh", "demos") else SEEDS
    seeds = tuple(int(s) for s in a.seeds.split(",")) if a.seeds else default_seeds
    out = Path(a.out) / (a.set + ("-smoke" if a.smoke else ""))
    goals = {"reuse": reuse_goals, "fresh": fresh_goals, "demos": fresh_goals}.get(a.set, any_goals)()
    if a.goals:
        goals = goals[: a.goals]
    if a.set == "camera":
        run_camera(goals[:1] if a.smoke else goals, out, a.workers, a.smoke)
        return 0
    teach_kw: dict[str, Any] = {}
    eval_episodes = 20
    if a.smoke:
        goals, seeds, eval_episodes = goals[:1], seeds[:1], 2
        teach_kw = {"steps": 60, "eval_every": 60, "tcn": None}
    jobs = []
    if a.set in ("any", "fresh"):
        demo_seed0 = 2_200 if a.set == "fresh" else 2_000
        for k, g in enumerate(goals):
            for s in seeds:
                jobs.append(
                    {
                        "_goal": k,
                        "out": str(out / f"goal{k}" / f"seed{s}"),
                        "demos": str(out / f"goal{k}" / "demos"),
                        "n": 3 if a.smoke else 15,
                        "demo_seed": demo_seed0 + k,
                        "demo_goals": g,
                        "goal_image": None,
                        "seed": s,
                        "eval_episodes": eval_episodes,
                        "teach_kw": teach_kw,
                    }
                )
    elif a.set == "demos":  # fresh's goals, demos and first seed; 15 demos is fresh's own run
        fresh = Path(a.out) / ("fresh" + ("-smoke" if a.smoke else ""))
        for n in (3, 5, 10, 15):  # the fewest demos first, at every goal
            for k, g in enumerate(goals):
                full = n == 15 and not a.smoke
                jobs.append(
                    {
                        "_goal": k,
                        "_n": n,
                        "out": str(
                            fresh / f"goal{k}" / f"seed{seeds[0]}" if full else out / f"goal{k}" / f"n{n}"
                        ),
                        "demos": str(
                            fresh / f"goal{k}" / "demos" if full else out / f"goal{k}" / f"demos{n}"
                        ),
                        "n": n,
                        "demo_seed": 2_200 + k,
                        "demo_goals": g,
                        "goal_image": None,
                        "seed": seeds[0],
                        "eval_episodes": eval_episodes,
                        "teach_kw": {**teach_kw, "holdout": 1 if n <= 5 else 2},
                    }
                )
    else:  # reuse: the perception of one teach run on demos to 4 goals, then 4 new goals
        base = any_goals()
        demo_goals = [base[i] for i in (0, 2, 5, 7)]
        shared = out / "perception"
        if not (shared / "perception" / "model.pt").is_file():
            run_teach(
                {
                    "_goal": -1,
                    "out": str(shared),
                    "demos": str(out / "demos"),
                    "n": 4 if a.smoke else 16,
                    "demo_seed": 2_100,
                    "demo_goals": np.stack(demo_goals),
                    "goal_image": None,
                    "seed": seeds[0],
                    "eval_episodes": 2,
                    "teach_kw": {**teach_kw, "steps": 60, "eval_every": 60},
                }
            )
        for k, g in enumerate(goals):
            img = goal_image_job(g, out / f"goal{k}" / "goal")
            for s in seeds:
                jobs.append(
                    {
                        "_goal": k,
                        "out": str(out / f"goal{k}" / f"seed{s}"),
                        "goal_image": img,
                        "perception": str(shared),
                        "seed": s,
                        "eval_episodes": eval_episodes,
                        "teach_kw": teach_kw,
                    }
                )
    t0, _c0 = time.perf_counter(), time.process_time()
    runs = []
    missing = []
    if a.summarise:  # only the finished runs; the rest are listed as missing
        missing = [j["out"] for j in jobs if not (Path(j["out"]) / "report.json").is_file()]
        jobs = [j for j in jobs if j["out"] not in missing]
    # --summarise reads the finished runs' reports in this process: no worker pool to start
    pool = None if a.summarise else ProcessPoolExecutor(max_workers=a.workers, mp_context=SPAWN)
    with pool or contextlib.nullcontext():
        for job, res in zip(jobs, pool.map(run_teach, jobs) if pool else map(run_teach, jobs)):
            res = {**res, "_goal": job["_goal"], "_n": job.get("_n")}
            runs.append(res)
            print(
                f"goal {job['_goal']} seed {job['seed']}{' n ' + str(job['_n']) if job.get('_n') else ''}: success "
                f"{res['final_success_rate']:.2f}, final distance {res['final_distance_m'] * 100:.1f} cm, "
                f"CPU {res['cpu_seconds']['total']:.0f} s",
                flush=True,
            )
    if a.set == "demos":  # a number of demos is summarised only when every goal's run is done
        summary: dict[str, Any] = {"by_demos": {}}
        for n in (3, 5, 10, 15):
            rs = [r for r in runs if r["_n"] == n]
            if len({r["_goal"] for r in rs}) == len(goals):
                summary["by_demos"][str(n)] = summarise(rs, goals, seeds[:1])
    else:
        if missing:
            raise SystemExit(f"--summarise: {len(missing)} runs not done ({missing[0]} ...); run them first")
        summary = summarise(runs, goals, seeds)
    summary.update(
        {
            "set": a.set,
            "smoke": a.smoke,
            # a summary of finished runs took no teaching time: their CPU seconds are per run
            "wall_seconds": None if a.summarise else time.perf_counter() - t0,
            "summarised_only": a.summarise,
            "loadavg_end": list(os.getloadavg()),
            "partial_goals": a.goals,
            "missing_runs": [str(Path(m).relative_to(Path(a.out))) for m in missing],
        }
    )
    from teachbot.io import atomic_write_json

    atomic_write_json(out / "summary.json", summary)
    if a.set == "demos":
        plot_demos(
            summary, out / "success_by_demos.png", f"teach against the number of demos; seed {seeds[0]}"
        )
    else:
        plot(
            summary,
            out / "success_by_goal.png",
            f"teach at goals over the workspace ({a.set}); seeds {list(seeds)}",
        )
        print(
            json.dumps(
                {
                    k: summary[k]
                    for k in ("median_success", "min_success", "mean_final_distance_m", "targets")
                },
                indent=2,
            )
        )
    print(f"wrote {out / 'summary.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
