"""``teachbot deploy RUN --robot SPEC``: run a trained policy on a robot and log every step.

As in Remman 2019 §4.3, the policy learned in simulation drives the real arm to goals from Eq. 4.1,
and Table 4.2 compares its per-axis error with the analytic inverse kinematics'. Here::

    teachbot robot serve-fake --real &                       # or your arm's API
    teachbot deploy runs/arm-reach-ddpg-s0 --robot http://127.0.0.1:8765 --episodes 50 \\
        --compare-sim --ik-baseline --out runs/deploy

``RUN`` is a run directory (its checkpoint, via ``teachbot.evaluate.load_agent``) or ``ik`` (the
analytic IK controller). ``--robot`` is any robot spec of :mod:`teachbot.robots.spec`; the env is
the run's own (``--env`` picks another) with ``robot=SPEC`` and the run's task settings, so a rover
run deploys with ``--robot serial:/dev/ttyACM0``; an arm reacher on a REST arm runs in
``arm-reach-rest`` (watchdog, a stop on every failure). ``--robot fake`` / ``fake-real`` starts a fake server in-process (real
HTTP on loopback). Each episode is an episode folder of :mod:`teachbot.datasets` (steps flushed
as they happen); ``deploy.json`` (rewritten after each episode) and ``report.md`` hold the
success rate, the Table 4.2-style error table and, with ``--compare-sim``, the same policy's
success in simulation on the same goals. A robot error, timeout or Ctrl-C ends the deployment:
the env sends a stop, the episode is closed with its status and reason, and the summary is written.
``--format lerobot`` also writes each robot dataset (``OUT/robot``, ``OUT/robot-ik``) as a
LeRobotDataset v3.0 in its ``lerobot`` folder (``--lerobot-out``: the robot's) at the end: frame t
= (joint positions, the policy's action from them, its reward); fps = the env's ``render_fps``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from teachbot.commands.record import add_format_args, lerobot_target, write_lerobot
from teachbot.commands.robot import robot_errors
from teachbot.datasets import DatasetWriter
from teachbot.deploy_stats import (
    axis_summary,
    error_table,
    fisher_p,
    rate_summary,
    wilson,  # noqa: F401  (imported from here by users and tests)
)
from teachbot.envs.spec import deploy_env, task_kwargs
from teachbot.io import atomic_write_json, atomic_write_text
from teachbot.rollout import Callback, EpisodeEnd, Step, rollout


def load_policy(spec: str, env: Any) -> Any:
    from teachbot.robots.arm.ik_policy import IKPolicy

    if spec == "ik":
        return IKPolicy(getattr(env.unwrapped.task, "action_scale", 0.1))
    from teachbot.evaluate import load_agent

    return load_agent(spec, env.observation_space, env.action_space)


def run_config(spec: str) -> dict[str, Any]:
    """The run directory's config.json (``{}`` for ``ik``)."""
    if spec == "ik":
        return {}
    return json.loads((Path(spec) / "config.json").read_text())


def _status_of(e: BaseException) -> str:
    from teachbot.robots.base import RobotTimeout

    if isinstance(e, KeyboardInterrupt):
        return "interrupted"
    return "timeout" if isinstance(e, RobotTimeout) else "error"


class DeployLog(Callback):
    """Logs every step of a deployment (flushed) and keeps per-episode results and the summary."""

    EXTRA_INFO = ("collision", "min_sensor")  # the rover's, on every step

    def __init__(self, env: Any, writer: Any, out: str | Path | None, label: str, seed: int, episodes: int):
        self.env, self.writer, self.out = env, writer, out
        self.label, self.seed, self.episodes = label, seed, episodes
        self.results: list[dict[str, Any]] = []
        self.log: Any = None
        self.res: dict[str, Any] = {}
        self.goal: np.ndarray | None = None
        self.stop_after_lockdown = False

    def _state(self) -> Any:
        return getattr(self.env.unwrapped, "robot_state", None)

    def _open(self, episode: int) -> None:
        from teachbot.rollout import episode_seed

        ep_seed = episode_seed(self.seed, episode, stream=1)
        self.res = {"episode": episode, "seed": ep_seed, "status": "ok", "reason": ""}
        self.log = self.writer.episode({"episode": episode, "seed": ep_seed}) if self.writer else None
        if self.log:
            self.res["folder"] = self.log.path.name

    def on_episode_start(self, episode: int, obs: Any, info: dict[str, Any]) -> None:
        self._open(episode)
        goal_obs = isinstance(obs, dict) and "desired_goal" in obs
        self.goal = np.asarray(obs["desired_goal"], float) if goal_obs else None
        extra: dict[str, Any] = {}
        if self.goal is not None:
            self.res["goal"] = self.goal.tolist()
            extra = {"tool": obs.get("achieved_goal"), "goal": self.goal}
        if self.log:
            if self.goal is not None:
                self.log.update_meta(goal=self.goal)
            self.log.add(self._state(), action=None, **extra)

    def on_step(self, step: Step) -> None:
        if self.log:
            info = step.info
            extra: dict[str, Any] = {}
            if isinstance(step.next_obs, dict) and "achieved_goal" in step.next_obs:
                extra["tool"] = step.next_obs["achieved_goal"]
            extra.update(distance=info.get("distance"), is_success=info.get("is_success"))
            extra["lockdown"] = bool(info.get("lockdown", False))
            extra.update({k: info[k] for k in self.EXTRA_INFO if k in info})  # every step has them
            self.log.add(self._state(), action=np.asarray(step.action), reward=step.reward, **extra)

    def on_episode_end(self, ep: EpisodeEnd) -> None:
        info, obs = ep.info, ep.obs
        self.res.update(steps=ep.length, success=float(info.get("is_success", 0.0)), ret=ep.ret)
        if self.goal is not None:
            achieved = np.asarray(obs["achieved_goal"], float)
            self.res.update(
                achieved=achieved.tolist(),
                error=(self.goal - achieved).tolist(),
                distance=float(info.get("distance", np.linalg.norm(self.goal - achieved))),
            )
        elif "distance" in info:
            self.res["distance"] = float(info["distance"])
        if info.get("lockdown"):
            self.res.update(status="lockdown", reason=str(info.get("lockdown_reason", "")))
            self.stop_after_lockdown = True
        if self.log:
            self.log.close(self.res["status"], self.res["reason"])
        self.results.append(self.res)
        self.summary()

    def on_episode_error(self, episode: int, error: BaseException) -> None:
        if not self.res or self.res.get("episode") != episode:
            self._open(episode)  # the reset itself failed: the episode folder still says why
        self.res.update(status=_status_of(error), reason=f"{type(error).__name__}: {error}")
        if self.log:
            self.log.close(self.res["status"], self.res["reason"])
        self.results.append(self.res)
        self.summary()

    def summary(self) -> dict[str, Any]:
        done = [r for r in self.results if r["status"] in ("ok", "lockdown")]
        dists = [r["distance"] for r in done if "distance" in r]
        s = {
            "label": self.label,
            "seed": self.seed,
            "episodes_requested": self.episodes,
            "episodes": self.results,
            "n": len(done),
            "success_rate": float(np.mean([r["success"] for r in done])) if done else float("nan"),
            "final_distance_mean": float(np.mean(dists)) if dists else float("nan"),
        }
        if self.out:
            atomic_write_json(Path(self.out) / "deploy.json", s)
        return s


def run_episodes(
    env: Any,
    policy: Any,
    episodes: int,
    seed: int,
    out: str | Path | None = None,
    label: str = "robot",
    stop_on_lockdown: bool = True,
) -> dict[str, Any]:
    """Run ``episodes`` noise-free episodes (:func:`teachbot.rollout.rollout`), logging each step
    (flushed) to ``out`` if given; any env (goal-conditioned envs also get goal/achieved/error).

    Returns {"episodes": [per-episode dicts], "success_rate", ...}. A robot error closes the
    episode (status error/timeout/interrupted, reason), writes the summary and re-raises.
    """
    writer = DatasetWriter(out, {"label": label, "seed": seed}, save_frames=False) if out else None
    log = DeployLog(env, writer, out, label, seed, episodes)

    class _StopOnLockdown(Callback):
        def should_stop(self) -> bool:
            return stop_on_lockdown and log.stop_after_lockdown

    from teachbot.interrupt import EpisodeBar

    bar = EpisodeBar(episodes, f"deploy {label}")  # episodes on a robot take seconds each
    try:
        rollout(
            env,
            policy,
            n_episodes=episodes,
            seed=seed,
            stream=1,
            explore=False,
            callbacks=[log, _StopOnLockdown(), bar],
        )
    finally:
        bar.close()
    return log.summary()


def _env_params(env_name: str) -> set[str]:
    import inspect

    from teachbot.registry import get, has

    return set(inspect.signature(get("env", env_name).factory).parameters) if has("env", env_name) else set()


@robot_errors
def cmd_deploy(args: argparse.Namespace) -> int:
    import os

    from teachbot.errors import UsageError
    from teachbot.registry import make_env

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if args.run != "ik" and not (Path(args.run) / "config.json").is_file():
        raise UsageError(f"{args.run!r} is not a run directory (no config.json) and not 'ik'")
    cfg = run_config(args.run)
    env_name = deploy_env(cfg.get("env"), args.robot, args.env)
    is_arm = env_name.startswith("arm-reach")
    if args.run == "ik" and not is_arm:
        raise UsageError(f"'ik' is the arm's analytic IK controller; env {env_name!r} is not an arm reacher")
    if args.ik_baseline and not is_arm:
        raise UsageError(f"--ik-baseline: env {env_name!r} is not an arm reacher")
    env_kwargs = task_kwargs(env_name, cfg.get("env_kwargs", {}))
    params = _env_params(env_name)
    for flag, key, value in (
        ("--token", "token", args.token),
        ("--move-ticks", "move_ticks", args.move_ticks),
    ):
        if value is not None:
            if key not in params:
                raise UsageError(f"{flag}: env {env_name!r} takes no {key}")
            env_kwargs[key] = value
    if "robot" not in params:
        raise UsageError(f"env {env_name!r} takes no robot= (it is not robot-backed)")
    out = Path(args.out or f"runs/deploy-{time.strftime('%Y%m%d-%H%M%S')}")
    want_ik = args.ik_baseline and args.run != "ik"
    if args.format == "lerobot" and want_ik and args.lerobot_out:
        raise UsageError(
            f"--lerobot-out {args.lerobot_out!r}: with --ik-baseline there are two datasets "
            "(OUT/robot/lerobot, OUT/robot-ik/lerobot); leave --lerobot-out out"
        )
    check_deploy_out(out, ("robot", "robot-ik") if want_ik else ("robot",))
    targets = {
        d: lerobot_target(args.format, out / d, args.lerobot_out if d == "robot" else None, 1, "fps")
        for d in (("robot", "robot-ik") if want_ik else ("robot",))
    }
    env = make_env(env_name, robot=args.robot, **env_kwargs)
    fps = env.metadata.get("render_fps", 20)
    policy = load_policy(args.run, env)
    t0 = time.monotonic()
    try:
        res = run_episodes(
            env, policy, args.episodes, args.seed, out / "robot", label=f"{args.run} on {args.robot}"
        )
        ik_result = None
        if want_ik:
            from teachbot.robots.arm.ik_policy import IKPolicy

            ik_result = run_episodes(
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
        f"env `{env_name}`; robot: success {rate_summary(res)}, mean final distance "
        f"{100 * res['final_distance_mean']:.2f} cm",
    ]
    if ik_result:
        lines.append(
            f"- analytic IK on the robot: success {rate_summary(ik_result)}, mean final distance "
            f"{100 * ik_result['final_distance_mean']:.2f} cm"
        )
    if args.compare_sim:
        sims = ("arm-reach", "arm-reach-real") if is_arm else (cfg.get("env") or env_name,)
        for name in sims:
            sim_kw = task_kwargs(name, cfg.get("env_kwargs", {}))
            sim = make_env(name, **sim_kw)
            sim_result = run_episodes(
                sim, load_policy(args.run, sim), args.episodes, args.seed, None, label=name
            )
            sim.close()
            lines.append(
                f"- same policy, same goals, in simulation `{name}` (no HTTP): success {rate_summary(sim_result)}, "
                f"mean final distance {100 * sim_result['final_distance_mean']:.2f} cm; robot vs this: "
                f"Fisher exact p = {fisher_p(res, sim_result):.3f}"
            )
            atomic_write_json(out / f"sim_{name}.json", sim_result)
    if any("error" in r for r in res["episodes"]):  # goal-conditioned: Table 4.2's per-axis errors
        lines += [
            "",
            "Per-axis error (the layout of Remman 2019, Table 4.2; metres, error = goal - achieved):",
            "",
            error_table(
                [r for r in res["episodes"] if "error" in r],
                [r for r in ik_result["episodes"] if "error" in r] if ik_result else None,
                args.table_rows,
            ),
        ]
        lines += ["", axis_summary("policy", res)] + (
            [axis_summary("analytic IK", ik_result)] if ik_result else []
        )
    atomic_write_text(out / "report.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    for d, target in targets.items():
        if target is not None:
            eps = (res if d == "robot" else ik_result or {}).get("episodes", [])
            folders = [out / d / r["folder"] for r in eps if "folder" in r]
            write_lerobot(
                out / d, folders, target, fps, args.task, "openmanipulator-x" if is_arm else env_name
            )
    print(f"wrote: {out / 'report.md'} (episode logs and results in {out})")
    return 0


def check_deploy_out(out: Path, datasets: tuple[str, ...]) -> None:
    """``--out`` is new, empty or an earlier deployment's folder (its episodes are appended to),
    never a user's folder whose report.md would be overwritten: UsageError naming it."""
    from teachbot.datasets import DatasetError, check_dataset_out
    from teachbot.errors import UsageError

    if out.is_symlink() or (out.exists() and not out.is_dir()):
        raise UsageError(f"--out {out}: {'a link' if out.is_symlink() else 'a file'}, not a folder")
    if out.is_dir() and any(out.iterdir()) and not (out / "robot" / "dataset.json").is_file():
        raise UsageError(
            f"--out {out}: a non-empty folder that is not an earlier deployment (no robot/dataset.json); "
            "refusing to write into it: choose another --out"
        )
    for d in datasets:
        try:
            check_dataset_out(out / d)
        except DatasetError as e:
            raise UsageError(f"--out {out}: {e}") from None


def add_parser(sub: Any) -> None:
    parser = sub.add_parser(
        "deploy",
        help="run a trained policy on a robot (any robot spec: REST arm, serial rover, ...) and log every episode",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("run", help="run directory (its checkpoint) or 'ik' (analytic inverse kinematics)")
    parser.add_argument(
        "--robot",
        required=True,
        help="robot spec (teachbot.robots.spec): an arm API URL or rest:URL, 'fake' / 'fake-real' (in-process "
        "fake arm server), serial:/dev/ttyACM0 (rover), sim, a registered robot name",
    )
    parser.add_argument(
        "--env",
        help="env to deploy in (default: the run's env; an arm reacher on a REST arm uses arm-reach-rest)",
    )
    parser.add_argument("--token", help="bearer token of the arm API")
    parser.add_argument("--episodes", type=int, default=20, help="episodes on the robot")
    parser.add_argument(
        "--seed", type=int, default=12345, help="seed of the goals (same seeds -> same goals)"
    )
    parser.add_argument("--out", help="output folder (default runs/deploy-<time>)")
    parser.add_argument(
        "--move-ticks",
        type=int,
        default=None,
        help="fake server only: control periods per move (1 = the sim's 50 ms step; default: to completion)",
    )
    parser.add_argument(
        "--compare-sim", action="store_true", help="also run the policy in arm-reach and arm-reach-real"
    )
    parser.add_argument(
        "--ik-baseline", action="store_true", help="also run the analytic IK controller on the robot"
    )
    parser.add_argument("--table-rows", type=int, default=3, help="rows of the Table 4.2-style error table")
    add_format_args(parser, "OUT/robot/lerobot")
    parser.set_defaults(func=cmd_deploy)
