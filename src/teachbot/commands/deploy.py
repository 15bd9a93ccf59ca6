"""``teachbot deploy RUN --robot URL``: run a trained policy on a (REST) arm and log every step.

Seed 001 §4.3: the policy learned in simulation drives the real arm to goals from Eq. 4.1, and
Table 4.2 compares its per-axis error with the analytic inverse kinematics'. Here::

    teachbot robot serve-fake --real &                       # or your arm's API
    teachbot deploy runs/arm-reach-ddpg-s0 --robot http://127.0.0.1:8765 --episodes 50 \\
        --compare-sim --ik-baseline --out runs/deploy

``RUN`` is a run directory (its checkpoint, via ``teachbot.evaluate.load_agent``) or ``ik`` (the
analytic IK controller). ``--robot fake`` / ``fake-real`` starts a fake server in-process (real
HTTP on loopback). Each episode is an episode folder of :mod:`teachbot.datasets` (steps flushed
as they happen); ``deploy.json`` (rewritten after each episode) and ``report.md`` hold the
success rate, the Table 4.2-style error table and, with ``--compare-sim``, the same policy's
success in simulation on the same goals. A robot error, timeout or Ctrl-C ends the deployment:
the env sends a stop, the episode is closed with its status and reason, and the summary is written.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from teachbot.commands.robot import robot_errors
from teachbot.datasets import DatasetWriter
from teachbot.io import atomic_write_json, atomic_write_text
from teachbot.robots.arm.ik_policy import IKPolicy


def load_policy(spec: str, env: Any) -> Any:
    if spec == "ik":
        return IKPolicy(getattr(env.unwrapped.task, "action_scale", 0.1))
    from teachbot.evaluate import load_agent

    return load_agent(spec, env.observation_space, env.action_space)


def run_config(spec: str) -> dict[str, Any]:
    """The env kwargs of a run directory's config (task settings to reuse on the robot)."""
    if spec == "ik":
        return {}
    cfg = json.loads((Path(spec) / "config.json").read_text())
    keep = ("goal_mode", "max_episode_steps", "action_scale", "distance_threshold", "fixed_goal", "start")
    return {k: v for k, v in cfg.get("env_kwargs", {}).items() if k in keep}


def _status_of(e: BaseException) -> str:
    from teachbot.robots.base import RobotTimeout

    if isinstance(e, KeyboardInterrupt):
        return "interrupted"
    return "timeout" if isinstance(e, RobotTimeout) else "error"


def run_episodes(
    env: Any,
    policy: Any,
    episodes: int,
    seed: int,
    out: str | Path | None = None,
    label: str = "robot",
    stop_on_lockdown: bool = True,
) -> dict[str, Any]:
    """Run ``episodes`` noise-free episodes, logging each step (flushed) to ``out`` if given.

    Returns {"episodes": [per-episode dicts], "success_rate", ...}. A robot error closes the
    episode (status error/timeout/interrupted, reason), writes the summary and re-raises.
    """
    from teachbot.train import episode_seed

    writer = DatasetWriter(out, {"label": label, "seed": seed}, save_frames=False) if out else None
    results: list[dict[str, Any]] = []
    base = env.unwrapped

    def summary() -> dict[str, Any]:
        done = [r for r in results if r["status"] in ("ok", "lockdown")]
        s = {
            "label": label,
            "seed": seed,
            "episodes_requested": episodes,
            "episodes": results,
            "n": len(done),
            "success_rate": float(np.mean([r["success"] for r in done])) if done else float("nan"),
            "final_distance_mean": float(np.mean([r["distance"] for r in done])) if done else float("nan"),
        }
        if out:
            atomic_write_json(Path(out) / "deploy.json", s)
        return s

    for ep in range(episodes):
        ep_seed = episode_seed(seed, ep, stream=1)
        log = writer.episode({"episode": ep, "seed": ep_seed}) if writer else None
        res: dict[str, Any] = {"episode": ep, "seed": ep_seed, "status": "ok", "reason": ""}
        try:
            obs, info = env.reset(seed=ep_seed)
            goal = np.asarray(obs["desired_goal"], float)
            res["goal"] = goal.tolist()
            if log:
                log.update_meta(goal=goal)
                log.add(base._state, action=None, tool=obs["achieved_goal"], goal=goal)
            done, t = False, 0
            while not done:
                a = np.asarray(policy.act(obs, explore=False))
                obs, r, term, trunc, info = env.step(a)
                t += 1
                done = term or trunc
                if log:
                    log.add(
                        base._state,
                        action=a,
                        reward=r,
                        tool=obs["achieved_goal"],
                        distance=info.get("distance"),
                        is_success=info.get("is_success"),
                        lockdown=bool(info.get("lockdown", False)),
                    )
            achieved = np.asarray(obs["achieved_goal"], float)
            res.update(
                achieved=achieved.tolist(),
                error=(goal - achieved).tolist(),
                steps=t,
                distance=float(info.get("distance", np.linalg.norm(goal - achieved))),
                success=float(info.get("is_success", 0.0)),
            )
            if info.get("lockdown"):
                res.update(status="lockdown", reason=str(info.get("lockdown_reason", "")))
            if log:
                log.close(res["status"], res["reason"])
        except BaseException as e:
            res.update(status=_status_of(e), reason=f"{type(e).__name__}: {e}")
            if log:
                log.close(res["status"], res["reason"])
            results.append(res)
            summary()
            raise
        results.append(res)
        summary()
        if res["status"] == "lockdown" and stop_on_lockdown:
            break
    return summary()


def error_table(rows: list[dict[str, Any]], ik_rows: list[dict[str, Any]] | None, n: int) -> str:
    """Table 4.2 of seed 001: goal, achieved and per-axis error (goal - achieved) [m]."""
    f = lambda v: " ".join(f"{x:.4f}" for x in v)  # noqa: E731
    head = "| goal point | learned policy achieved goal | learned policy goal error |"
    sep = "|---|---|---|"
    if ik_rows:
        head += " inverse kinematics achieved goal | inverse kinematics goal error |"
        sep += "---|---|"
    lines = [head, sep]
    for i, r in enumerate(rows[:n]):
        line = f"| {f(r['goal'])} | {f(r['achieved'])} | {f(r['error'])} |"
        if ik_rows and i < len(ik_rows):
            line += f" {f(ik_rows[i]['achieved'])} | {f(ik_rows[i]['error'])} |"
        lines.append(line)
    return "\n".join(lines)


def axis_summary(name: str, s: dict[str, Any]) -> str:
    """Mean |goal - achieved| per axis over all finished episodes [cm]."""
    err = np.abs([r["error"] for r in s["episodes"] if "error" in r])
    if err.size == 0:
        return f"- {name}: no finished episode"
    m = 100 * err.mean(axis=0)
    return (
        f"- {name}: mean |error| over {len(err)} episodes: x {m[0]:.2f} cm, y {m[1]:.2f} cm, z {m[2]:.2f} cm"
    )


def fisher_p(a: dict[str, Any], b: dict[str, Any]) -> float:
    """Two-sided Fisher exact test of equal success rates."""
    from scipy.stats import fisher_exact

    ka, kb = round(a["success_rate"] * a["n"]), round(b["success_rate"] * b["n"])
    return float(fisher_exact([[ka, a["n"] - ka], [kb, b["n"] - kb]])[1])


def _rate(s: dict[str, Any]) -> str:
    n, p = s["n"], s["success_rate"]
    lo, hi = wilson(p * n, n)
    return f"{p:.3f} [{lo:.3f}, {hi:.3f}] (n = {n})"


def wilson(k: float, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a success rate k/n."""
    if n == 0:
        return float("nan"), float("nan")
    p = k / n
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return float(c - h), float(c + h)


@robot_errors
def cmd_deploy(args: argparse.Namespace) -> int:
    import os

    from teachbot.cli import UsageError
    from teachbot.registry import make_env

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if args.run != "ik" and not (Path(args.run) / "config.json").is_file():
        raise UsageError(f"{args.run!r} is not a run directory (no config.json) and not 'ik'")
    kw = run_config(args.run)
    out = Path(args.out or f"runs/deploy-{time.strftime('%Y%m%d-%H%M%S')}")
    url = None if args.robot in ("fake", "fake-real") else args.robot
    env = make_env(
        "arm-reach-rest",
        url=url,
        token=args.token,
        real=args.robot == "fake-real",
        move_ticks=args.move_ticks,
        **kw,
    )
    policy = load_policy(args.run, env)
    t0 = time.monotonic()
    try:
        res = run_episodes(
            env, policy, args.episodes, args.seed, out / "robot", label=f"{args.run} on {args.robot}"
        )
        ik = None
        if args.ik_baseline and args.run != "ik":
            ik = run_episodes(
                env,
                IKPolicy(env.unwrapped.task.action_scale),
                args.episodes,
                args.seed,
                out / "robot-ik",
                label="analytic IK",
            )
    finally:
        env.close()
    lines = [
        f"# Deployment of `{args.run}` on `{args.robot}`",
        "",
        f"{res['n']} episodes, seed {args.seed}, {time.monotonic() - t0:.1f} s, load {os.getloadavg()}",
        "",
        f"- robot: success {_rate(res)}, mean final distance {100 * res['final_distance_mean']:.2f} cm",
    ]
    if ik:
        lines.append(
            f"- analytic IK on the robot: success {_rate(ik)}, mean final distance "
            f"{100 * ik['final_distance_mean']:.2f} cm"
        )
    if args.compare_sim:
        for name in ("arm-reach", "arm-reach-real"):
            sim = make_env(name, **kw)
            s = run_episodes(sim, load_policy(args.run, sim), args.episodes, args.seed, None, label=name)
            sim.close()
            lines.append(
                f"- same policy, same goals, in simulation `{name}` (no HTTP): success {_rate(s)}, "
                f"mean final distance {100 * s['final_distance_mean']:.2f} cm; robot vs this: "
                f"Fisher exact p = {fisher_p(res, s):.3f}"
            )
            atomic_write_json(out / f"sim_{name}.json", s)
    lines += [
        "",
        "Per-axis error (Table 4.2 of seed 001; metres, error = goal - achieved):",
        "",
        error_table(
            [r for r in res["episodes"] if "error" in r],
            [r for r in ik["episodes"] if "error" in r] if ik else None,
            args.table_rows,
        ),
    ]
    lines += ["", axis_summary("policy", res)] + ([axis_summary("analytic IK", ik)] if ik else [])
    atomic_write_text(out / "report.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


def add_parser(sub: Any) -> None:
    s = sub.add_parser(
        "deploy",
        help="run a trained policy on a robot (REST arm) and log every episode",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    s.add_argument("run", help="run directory (its checkpoint) or 'ik' (analytic inverse kinematics)")
    s.add_argument(
        "--robot", required=True, help="arm API base URL, or 'fake' / 'fake-real' (in-process fake server)"
    )
    s.add_argument("--token", help="bearer token of the arm API")
    s.add_argument("--episodes", type=int, default=20)
    s.add_argument("--seed", type=int, default=12345, help="seed of the goals (same seeds -> same goals)")
    s.add_argument("--out", help="output folder (default runs/deploy-<time>)")
    s.add_argument(
        "--move-ticks",
        type=int,
        default=None,
        help="fake server only: control periods per move (1 = the sim's 50 ms step; default: to completion)",
    )
    s.add_argument(
        "--compare-sim", action="store_true", help="also run the policy in arm-reach and arm-reach-real"
    )
    s.add_argument(
        "--ik-baseline", action="store_true", help="also run the analytic IK controller on the robot"
    )
    s.add_argument("--table-rows", type=int, default=3, help="rows of the Table 4.2-style error table")
    s.set_defaults(func=cmd_deploy)
