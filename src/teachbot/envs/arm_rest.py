"""``arm-reach-rest``: the arm-reach task on an arm driven over REST (seed 000 §2.3, seed 001 §4.3).

The same spaces, task (:class:`~teachbot.envs.arm.reach.ArmReachTask`) and safety layer as
``arm-reach``; only the robot differs: a :class:`~teachbot.robots.rest_arm.RestArm` whose tool
position is the arm's forward kinematics of the joint angles it reports (a real arm has no tool
sensor; ``kinematics.fk`` equals the MuJoCo tool site to 1e-16 m).

A step follows seed 000 §2.3: validate the action, scale it to joint-angle offsets, filter the
target through the safety layer, send it, **wait until the motion ends**, then read the joint
angles and currents. A current above ``effort_limit`` trips the safety layer's lockdown, which
ends the episode after a safe stop. Any robot error or Ctrl-C during a step sends a stop before it
propagates. A watchdog thread sends a stop when no call succeeded for ``watchdog_s`` seconds
during an episode (a hung network, or a stuck caller). ``place_objects`` (a callback, or
``"prompt"`` to ask on the terminal) runs after the arm reached its start pose at each reset.

``url=None`` (the default) starts an in-process fake arm server (MuJoCo arm, see
:mod:`teachbot.robots.fake_arm_server`) on a free loopback port, so the env builds with default
kwargs; ``real=True`` gives that server the perturbed dynamics of ``arm-reach-real``.
``jump_reset`` (default: only for that in-process server) resets by jumping to the start angles
(reproducible seeded episodes) instead of driving there. ``move_ticks=1`` asks the fake server for exactly one 50 ms control period per step (the sim
env's timing); the default moves to completion, as a real arm does.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from teachbot.envs.arm.kinematics import fk
from teachbot.envs.arm.model import HOME, JOINT_HIGH, JOINT_LOW
from teachbot.envs.arm.reach import ACTION_SCALE, EFFORT_LIMIT, ArmReachEnv, ArmReachTask, arm_safety
from teachbot.registry import register
from teachbot.robots.base import RobotError, RobotState
from teachbot.robots.rest_arm import RestArm


def sim_arm_backend(real: bool = False, real_seed: int = 0) -> tuple[Any, np.ndarray, np.ndarray, float]:
    """(sim-arm driver, joint low, joint high, control period) for the fake server.

    ``real``: ``arm-reach-real``'s arm (REAL_RANGES drawn with ``real_seed``, 2 ms physics, delay, noise)."""
    from teachbot.envs.arm.reach import real_arm
    from teachbot.robots.sim_arm import SimArm

    robot = real_arm(real_seed) if real else SimArm()  # the very robot arm-reach / arm-reach-real use
    return robot, JOINT_LOW.copy(), JOINT_HIGH.copy(), robot.control_dt


class FKRestArm(RestArm):
    """A REST arm whose ``sensors["tool"]`` is the forward kinematics of the reported angles.

    ``jump_reset`` (only for the fake server): reset by ``POST /admin/reset`` (jump to the start
    angles at rest, noise re-seeded from the episode's rng) instead of driving there, so seeded
    episodes are reproducible bit for bit; a real arm always drives.
    """

    jump_reset = False

    def reset(
        self, positions: np.ndarray | None = None, rng: np.random.Generator | None = None
    ) -> RobotState:
        if not self.jump_reset:
            return super().reset(positions, rng)
        if self.client is None:
            self.connect()
        assert self.client is not None
        q = np.zeros(self.n_joints) if positions is None else np.asarray(positions, float)
        body: dict[str, Any] = {"positions": q.tolist()}
        if rng is not None:
            body["seed"] = int(rng.integers(2**31))
        r = self.client.post("/admin/reset", json=body)
        if r.status_code != 200:
            raise RobotError(f"fake arm: /admin/reset answered HTTP {r.status_code}: {r.text[:200]}")
        return self.read()

    def read(self) -> RobotState:
        s = super().read()
        s.sensors["tool"] = fk(s.positions)
        return s


class Watchdog:
    """Sends ``robot.stop()`` once whenever no call succeeded for ``timeout`` s while armed."""

    def __init__(self, robot: RestArm, timeout: float):
        self.robot, self.timeout = robot, timeout
        self.armed = False
        self.trips = 0
        self._fired_for = -1.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="rest-arm-watchdog", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        period = min(0.05, self.timeout / 4)
        while not self._stop.wait(period):
            last = self.robot.last_ok
            if self.armed and time.monotonic() - last > self.timeout and self._fired_for != last:
                self._fired_for = last  # once per silence: re-armed by the next successful call
                self.trips += 1
                self.robot.stop()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(1.0)


class ArmRestEnv(ArmReachEnv):
    """arm-reach over REST: stop on any failure, watchdog, lockdown, optional object placement."""

    def __init__(
        self,
        robot: FKRestArm,
        task: ArmReachTask,
        max_episode_steps: int,
        effort_limit: float | None,
        watchdog_s: float | None,
        place_objects: Callable[[dict[str, Any]], None] | str | None,
        server: Any = None,
    ):
        self._server = server  # (FakeArm, ServerThread) started by make_arm_reach_rest, or None
        super().__init__(robot, task, arm_safety(task.action_scale, effort_limit), max_episode_steps)
        self.place_objects = place_objects
        self.rest, self.arm_task = robot, task  # typed handles (self.robot / self.task are the base types)
        self.watchdog = Watchdog(robot, watchdog_s) if watchdog_s else None
        self._trips_seen = 0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        if self.watchdog:
            self.watchdog.armed = False  # a user placing objects is not a hung connection
        obs, info = self._guarded(lambda: super(ArmRestEnv, self).reset(seed=seed, options=options))
        if self.place_objects is not None:
            ctx = {
                "goal": self.arm_task.goal.copy(),
                "positions": self._state.positions.copy() if self._state else None,
            }
            if self.place_objects == "prompt":
                goal = np.round(self.arm_task.goal, 3).tolist()
                input(f"Place the objects for goal {goal}, then press Enter: ")
            elif callable(self.place_objects):
                self.place_objects(ctx)
            self._state = self._guarded(self.robot.read)
            obs = self.task.observe(self._state)
        if self.watchdog:
            self.rest.last_ok = time.monotonic()
            self.watchdog.armed = True
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, r, term, trunc, info = self._guarded(lambda: super(ArmRestEnv, self).step(action))
        if self.watchdog and self.watchdog.trips > self._trips_seen:
            info["watchdog_stop"] = True  # the watchdog stopped the arm since the last step
            self._trips_seen = self.watchdog.trips
        if term or trunc:
            if self.watchdog:
                self.watchdog.armed = False
        return obs, r, term, trunc, info

    def _guarded(self, fn: Callable[[], Any]) -> Any:
        """Run ``fn``; on a robot error or Ctrl-C send a stop first, then let it propagate."""
        try:
            return fn()
        except (RobotError, KeyboardInterrupt, TimeoutError, OSError):
            self.robot.stop()
            if self.watchdog:
                self.watchdog.armed = False
            raise

    def close(self) -> None:
        if self.watchdog:
            self.watchdog.close()
        try:
            super().close()
        finally:
            if self._server is not None:
                arm, srv = self._server
                srv.__exit__(None, None, None)
                arm.shutdown()
                self._server = None


@register(
    "env",
    "arm-reach-rest",
    description="arm-reach on a REST-controlled arm (default: in-process fake server)",
)
def make_arm_reach_rest(
    url: str | None = None,
    token: str | None = None,
    goal_mode: str = "sphere",
    max_episode_steps: int = 50,
    action_scale: float = ACTION_SCALE,  # the same default as arm-reach (a policy's action units)
    distance_threshold: float = 0.04,
    fixed_goal: Any = None,
    start: Any = None,
    effort_limit: float | None = EFFORT_LIMIT,
    watchdog_s: float | None = 2.0,
    place_objects: Callable[[dict[str, Any]], None] | str | None = None,
    move_ticks: int | None = None,
    real: bool = False,
    real_seed: int = 0,
    jump_reset: bool | None = None,
    **driver: Any,
) -> ArmRestEnv:
    """``url``: the arm's API (None: start a fake server here); ``driver``: RestArmConfig fields
    (timeout, read_retries, move_timeout, speed, ...). ``effort_limit`` is in the arm's current
    unit (the fake reports |servo torque| in N m as its "current")."""
    server = None
    if url is None:
        from teachbot.robots.fake_arm_server import FakeArm, ServerThread, create_app

        backend, low, high, dt = sim_arm_backend(real, real_seed)
        fake = FakeArm(backend, low, high, dt=dt, home=HOME)
        srv = ServerThread(create_app(fake, token)).__enter__()
        server, url = (fake, srv), srv.url
    robot = FKRestArm(url, token=token, **driver)
    robot.jump_reset = server is not None if jump_reset is None else bool(jump_reset)
    if move_ticks:
        robot.move_extra = {"ticks": int(move_ticks)}
    task = ArmReachTask(goal_mode, action_scale, distance_threshold, fixed_goal, start)
    try:
        return ArmRestEnv(robot, task, max_episode_steps, effort_limit, watchdog_s, place_objects, server)
    except BaseException:
        if server is not None:
            server[1].__exit__(None, None, None)
            server[0].shutdown()
        raise
