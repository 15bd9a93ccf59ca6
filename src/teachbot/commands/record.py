"""``teachbot record --robot SPEC --camera SRC --out DIR``: record demonstrations.

At ``--hz`` the recorder reads the arm's joint angles, velocities and currents and the camera's
newest frame (buffer-less, at most ``--max-age`` s old) and appends them to an episode folder of
:mod:`teachbot.datasets` (flushed every step; frames as PNGs, the episode's video in
``DIR/videos/`` at its end — the folder the perception pipeline reads)::

    teachbot record --robot http://127.0.0.1:8765 --camera 0 --out runs/demos --episodes 5 --duration 20
    teachbot perception train --videos runs/demos/videos --out runs/perception/model.pt

``--robot`` is a robot spec (:mod:`teachbot.robots.spec`): an arm by default (a bare URL is a REST
arm); with ``--env arena`` a rover spec (``serial:/dev/ttyACM0``, ``sim``), whose sensor readings are
stored too. ``--camera`` is a device index, a video file (played in real time, looping, like a live camera), a
stream URL or ``none``. The demonstrator moves the arm (by hand, a leader arm, the vendor's
teach pendant); ``--drive ik`` instead drives it to random reachable goals with the analytic IK
(scripted demonstrations, e.g. on the fake server). ``--wait`` asks for Enter before each episode.
A robot or camera failure (or Ctrl-C) stops the arm, closes the episode with its status and
reason (everything recorded so far stays on disk) and exits with code 1.

``--format lerobot`` also writes this run's episodes as a LeRobotDataset v3.0 (``--lerobot-out``,
default ``OUT/lerobot``; :mod:`teachbot.lerobot_format`, the ``[lerobot]`` extra) when the run
ends, loadable by LeRobot's ``LeRobotDataset``; the episode folders above stay (they are the
crash-safe log). The LeRobot folder must be new or empty and ``--hz`` an integer (LeRobot's fps),
both checked before anything is recorded. After a failure, ``teachbot dataset to-lerobot OUT DIR``
converts what was recorded::

    teachbot record --robot http://127.0.0.1:8765 --camera 0 --out runs/demos --format lerobot --task "reach"
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

from teachbot.commands.robot import robot_errors


def open_source(spec: str) -> Any:
    """``none`` -> None; a digit -> device; an existing file -> looping real-time file; else a URL."""
    from teachbot.robots.camera import BufferlessCamera, VideoFileCamera

    if spec.lower() == "none":
        return None
    if spec.isdigit():
        return BufferlessCamera(int(spec))
    if Path(spec).is_file():
        return VideoFileCamera(spec, loop=True)
    if "://" not in spec:
        from teachbot.errors import UsageError

        raise UsageError(
            f"--camera {spec!r}: not a device index, an existing video file, a stream URL or 'none'"
        )
    return BufferlessCamera(spec, reconnect_s=0.5)


class IKDriver:
    """Scripted demonstrations: walk the joints towards ik(goal) by at most ``step`` rad per tick.

    With no ``goal`` it picks a new random reachable goal whenever it arrives. With a ``goal``
    (3,) [m] every episode is one demonstration of reaching it: :meth:`preposition` first moves the
    arm (not recorded) to a random start pose, then the recorded ticks walk to the goal and hold it."""

    def __init__(self, rng: np.random.Generator, step: float = 0.05, goal: Any = None):
        from teachbot.envs.arm.reach import sample_goal

        self.rng, self.step, self.sample_goal = rng, step, sample_goal
        self.fixed = None if goal is None else np.asarray(goal, dtype=np.float64)
        self.q_goal: np.ndarray | None = None
        self.goal = np.zeros(3) if self.fixed is None else self.fixed.copy()

    def new_goal(self, q: np.ndarray) -> None:
        from teachbot.robots.arm.kinematics import ik

        if self.fixed is not None:
            self.q_goal = ik(self.fixed, q_ref=q)[0]
            return
        for _ in range(20):
            self.goal = self.sample_goal("front", self.rng)
            q_goal, ok = ik(self.goal, q_ref=q)
            if ok:
                self.q_goal = q_goal
                return

    def target(self, q: np.ndarray) -> np.ndarray:
        if self.q_goal is None or (self.fixed is None and np.max(np.abs(self.q_goal - q)) < 0.01):
            self.new_goal(q)
        assert self.q_goal is not None
        return q + np.clip(self.q_goal - q, -self.step, self.step)

    def preposition(self, arm: Any, safety: Any, period: float, max_ticks: int = 400) -> None:
        """Before an episode (``goal`` given): move to a random start pose in front of the arm."""
        from teachbot.robots.arm.kinematics import ik

        start = ik(self.sample_goal("front", self.rng))[0]
        for _ in range(max_ticks):
            q = arm.read().positions
            if np.max(np.abs(start - q)) < 0.01:
                break
            arm.command(safety.filter(q + np.clip(start - q, -self.step, self.step), q))
            time.sleep(period)
        self.q_goal = None


def record(
    arm: Any,
    cam: Any,
    out: str | Path,
    episodes: int,
    steps: int | None,
    duration: float | None,
    hz: float,
    max_age: float,
    drive: str = "none",
    wait: bool = False,
    seed: int = 0,
    meta: dict[str, Any] | None = None,
    sensors: bool = False,
    goal: Any = None,
) -> list[Path]:
    """Record ``episodes`` episodes of ``steps`` ticks (or ``duration`` s) each; returns their folders.

    ``sensors``: also store each reading's named sensors (a rover's ultrasonic ranges, ...) as
    ``sensor_<name>`` fields."""
    from teachbot.datasets import DatasetWriter
    from teachbot.safety import SafetyLayer, SafetyLimits

    dataset = DatasetWriter(out, {"hz": hz, **(meta or {})}, fps=hz, save_frames=cam is not None)
    driver = IKDriver(np.random.default_rng(seed), goal=goal) if drive == "ik" else None
    safety = None
    if driver is not None:  # scripted motion goes through the safety layer like any command
        from teachbot.robots.arm.model import JOINT_HIGH, JOINT_LOW

        safety = SafetyLayer(SafetyLimits(JOINT_LOW, JOINT_HIGH, np.full(4, 0.1)))
    folders = []
    period = 1.0 / hz
    for episode in range(episodes):
        if wait:
            input(f"episode {episode}: get ready, then press Enter (Ctrl-C ends) ")
        if driver is not None and driver.fixed is not None and safety is not None:
            driver.preposition(arm, safety, period)
        log = dataset.episode(
            {
                "episode": episode,
                "drive": drive,
                **({"goal_xyz": driver.goal.tolist()} if driver and driver.fixed is not None else {}),
            }
        )
        folders.append(log.path)
        from tqdm import tqdm

        ticks = steps if steps is not None else int(round((duration or 0.0) * hz))  # a bar over the ticks
        bar = tqdm(
            total=ticks, desc=f"episode {episode + 1}/{episodes}", unit="tick", leave=False, mininterval=0.5
        )
        with log, bar:
            try:
                t_end = time.monotonic() + duration if duration else None
                i, next_t = 0, time.monotonic()
                while (steps is None or i < steps) and (t_end is None or time.monotonic() < t_end):
                    extra: dict[str, Any] = {}
                    if driver is not None and safety is not None:
                        q = arm.read().positions
                        tgt = safety.filter(driver.target(q), q)
                        arm.command(tgt)
                        extra = {"target": tgt, "goal": driver.goal}
                    state = arm.read()
                    if sensors:
                        extra.update({f"sensor_{k}": v for k, v in state.sensors.items()})
                    frame, frame_t = cam.read_latest(max_age=max_age) if cam is not None else (None, None)
                    log.add(state, frame, frame_t, **extra)
                    bar.update(1)
                    i += 1
                    next_t += period
                    time.sleep(max(0.0, next_t - time.monotonic()))
            except BaseException:
                arm.stop()
                raise
        print(f"episode {episode + 1}/{episodes}: {i} ticks -> {log.path}", flush=True)
    return folders


def open_robot(spec: str, env: str | None, token: str | None) -> tuple[Any, Any, str]:
    """(robot driver, env or None, family): the robot of ``env`` built with ``robot=spec``, or
    without ``--env`` an arm robot spec (:mod:`teachbot.robots.spec`; a bare URL is a REST arm)."""
    if env is None:
        from teachbot.robots.spec import make_robot

        return make_robot(spec, "arm", {"token": token}), None, "arm"
    from teachbot.registry import make_env

    kw: dict[str, Any] = {"robot": spec}
    if token is not None:
        kw["token"] = token
    e = make_env(env, **kw)
    robot = e.unwrapped.robot
    family = "arm" if env.startswith("arm-reach") else "other"
    return robot, e, family


def lerobot_target(fmt: str, out: str | Path, lerobot_out: str | None, fps: float, flag: str) -> Path | None:
    """``--format lerobot``: the LeRobot output folder, checked before a run (new or empty folder,
    integer fps, pyarrow and PyAV installed); ``None`` for ``--format teachbot``."""
    from teachbot.errors import UsageError

    if fmt == "teachbot":
        if lerobot_out is not None:
            raise UsageError(f"--lerobot-out {lerobot_out!r} needs --format lerobot")
        return None
    from teachbot.extras import require
    from teachbot.lerobot_format import LeRobotFormatError, check_fps, check_target

    require("pyarrow", "--format lerobot")
    require("av", "--format lerobot (H.264 videos)")
    target = Path(lerobot_out) if lerobot_out is not None else Path(out) / "lerobot"
    try:
        check_fps(fps, flag)
        return check_target(target)
    except LeRobotFormatError as e:
        raise UsageError(str(e)) from None


def write_lerobot(
    src: str | Path, folders: list[Path], target: Path, fps: float, task: str, robot: str
) -> Path:
    """This run's episode folders of ``src`` as a new LeRobotDataset v3.0 at ``target``."""
    from teachbot.errors import UsageError
    from teachbot.lerobot_format import LeRobotFormatError, from_teachbot_dataset

    only = [f.name for f in folders]
    try:
        out = from_teachbot_dataset(src, target, task=task, only=only, robot_type=robot, fps=fps)
    except LeRobotFormatError as e:
        raise UsageError(f"{e} (the episodes stay in {src})") from None
    print(f"wrote LeRobotDataset v3.0 ({len(only)} episode(s)): {out}")
    return out


def add_format_args(parser: Any, default_out: str) -> None:
    parser.add_argument(
        "--format",
        choices=("teachbot", "lerobot"),
        default="teachbot",
        help="'lerobot': also write the run's episodes as a LeRobotDataset v3.0 ([lerobot] extra)",
    )
    parser.add_argument("--lerobot-out", help=f"LeRobot dataset folder, new or empty (default {default_out})")
    parser.add_argument("--task", default="", help="task text of the LeRobot dataset (meta/tasks.parquet)")


@robot_errors
def cmd_record(args: argparse.Namespace) -> int:
    from teachbot.errors import UsageError

    if args.steps is None and args.duration is None:
        args.steps = 200
    goal = None
    if args.goal is not None:
        from teachbot.perception.demos import parse_goal

        if args.drive != "ik":
            raise UsageError("--goal names where --drive ik takes the arm; add --drive ik")
        try:
            goal = parse_goal(args.goal, seed=args.seed)
        except ValueError as e:
            raise UsageError(f"--goal {args.goal}: {e}") from None
    from teachbot.datasets import DatasetError, check_dataset_out

    try:
        check_dataset_out(args.out)  # new, empty or a teachbot dataset: before the robot is opened
    except DatasetError as e:
        raise UsageError(f"--out {args.out}: {e}") from None
    lerobot = lerobot_target(args.format, args.out, args.lerobot_out, args.hz, "--hz")
    cam = open_source(args.camera)
    arm, env, family = open_robot(args.robot, args.env, args.token)
    if args.drive == "ik" and family != "arm":
        raise UsageError(f"--drive ik drives an arm; env {args.env!r} is not an arm reacher")
    if cam is not None:
        cam.start()
    try:
        with arm:
            folders = record(
                arm,
                cam,
                args.out,
                args.episodes,
                args.steps,
                args.duration,
                args.hz,
                args.max_age,
                args.drive,
                args.wait,
                args.seed,
                {"robot": args.robot, "camera": args.camera, "env": args.env},
                sensors=family != "arm",
                goal=goal,
            )
    finally:
        if cam is not None:
            cam.close()
        if env is not None:
            env.close()
    print(f"recorded {len(folders)} episode(s) into {args.out} (videos in {Path(args.out) / 'videos'})")
    if lerobot is not None:
        robot_type = "openmanipulator-x" if family == "arm" else str(args.env)
        write_lerobot(args.out, folders, lerobot, args.hz, args.task, robot_type)
    return 0


def add_parser(sub: Any) -> None:
    parser = sub.add_parser(
        "record",
        help="record demonstrations (camera frames + joint states) from a robot",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--robot",
        required=True,
        help="robot spec (teachbot.robots.spec): an arm API URL (e.g. teachbot robot serve-fake), rest:URL, "
        "sim, serial:/dev/ttyACM0 with --env arena, a registered robot name",
    )
    parser.add_argument(
        "--env", help="build the robot as this env does (e.g. arena for a rover); default: an arm"
    )
    parser.add_argument("--token", help="bearer token of the arm API")
    parser.add_argument("--camera", required=True, help="device index, video file, stream URL, or 'none'")
    parser.add_argument("--out", required=True, help="dataset folder (episodes are appended)")
    parser.add_argument("--episodes", type=int, default=1, help="episodes to record")
    parser.add_argument("--steps", type=int, help="ticks per episode (default 200 unless --duration)")
    parser.add_argument("--duration", type=float, help="seconds per episode")
    parser.add_argument("--hz", type=float, default=10.0, help="recording rate")
    parser.add_argument("--max-age", type=float, default=0.5, help="oldest acceptable camera frame [s]")
    parser.add_argument(
        "--drive", choices=("none", "ik"), default="none", help="'ik': scripted motion to random goals"
    )
    parser.add_argument(
        "--goal",
        metavar="X,Y,Z|random",
        help="with --drive ik: every episode starts at a random pose and reaches this goal (metres, arm base "
        "frame; 'random': one reachable goal the camera sees, from --seed)",
    )
    parser.add_argument("--wait", action="store_true", help="press Enter before each episode")
    parser.add_argument("--seed", type=int, default=0, help="seed of the --drive ik goals")
    add_format_args(parser, "OUT/lerobot")
    parser.set_defaults(func=cmd_record)
