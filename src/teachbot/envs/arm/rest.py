"""``arm-reach-rest``: the arm-reach task on an arm driven over REST (Teaching Real Robots §2.3, Deep RL for Robotic Manipulation §4.3).

The same spaces, task (:class:`~teachbot.envs.arm.reach.ArmReachTask`) and safety layer as
``arm-reach``; only the robot differs: a :class:`~teachbot.robots.arm.rest.RestArm` whose tool
position is the arm's forward kinematics of the joint angles it reports (a real arm has no tool
sensor; ``kinematics.fk`` equals the MuJoCo tool site to 1e-16 m).

A step follows Teaching Real Robots §2.3: validate the action, scale it to joint-angle offsets, filter the
target through the safety layer, send it, **wait until the motion ends**, then read the joint
angles and currents. A current above ``effort_limit`` trips the safety layer's lockdown, which
ends the episode after a safe stop. Any robot error or Ctrl-C during a step sends a stop before it
propagates. A watchdog thread sends a stop when no call succeeded for ``watchdog_s`` seconds
during an episode (a hung network, or a stuck caller). ``place_objects`` (a callback, or
``"prompt"`` to ask on the terminal) runs after the arm reached its start pose at each reset.

``robot``: an arm spec (:mod:`teachbot.robots.spec`): ``"rest:http://HOST:PORT"`` (or the bare
URL, or ``url=``), a dict config (``{"type": "rest", "url": ..., "timeout": 2}``), a REST driver,
or ``"fake"`` / ``"fake-real"``. ``robot=None`` / ``"fake"`` with no ``url`` (the default) starts an in-process fake arm server (MuJoCo arm, see
:mod:`teachbot.robots.arm.server.fake`) on a free loopback port, so the env builds with default
kwargs; ``real=True`` (or ``robot="fake-real"``) gives that server the perturbed dynamics of ``arm-reach-real``.
``jump_reset`` (default: only for that in-process server) resets by jumping to the start angles
(reproducible seeded episodes) instead of driving there. ``move_ticks=1`` asks the fake server for exactly one 50 ms control period per step (the sim
env's timing); the default moves to completion, as a real arm does.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from teachbot.envs.arm.reach import ACTION_SCALE, ArmReachEnv, ArmReachTask
from teachbot.registry import register
from teachbot.robots.arm.limits import EFFORT_LIMIT, arm_safety
from teachbot.robots.arm.model import HOME
from teachbot.robots.arm.rest import FKRestArm, RestArm, Watchdog, sim_arm_backend
from teachbot.robots.base import RobotDriver, RobotError
from teachbot.robots.spec import make_robot


class ArmRestEnv(ArmReachEnv):
    """arm-reach over REST: stop on any failure, watchdog, lockdown, optional object placement."""

    def __init__(
        self,
        robot: RestArm,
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


def check_driver_fields(url: str | None, token: str | None, driver: dict[str, Any]) -> None:
    """Build the driver's :class:`RestArmConfig` once (no connection): unknown or bad fields raise
    :class:`~teachbot.config.ConfigError` naming them."""
    import dataclasses

    from teachbot.config import ConfigError
    from teachbot.robots.arm.rest_config import RestArmConfig

    fields = {f.name for f in dataclasses.fields(RestArmConfig)}
    bad = sorted(set(driver) - fields - {"endpoints", "n_joints"})  # the last two: RestArm's own
    if bad:
        known = ", ".join(sorted(fields - {"url", "token"}))
        raise ConfigError(f"arm-reach-rest: unknown driver field(s) {bad}; known: {known}")
    cfg = {k: v for k, v in driver.items() if k in fields}
    RestArmConfig(url=url or "http://127.0.0.1:8765", token=token, **cfg)  # raises on a bad value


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
    robot: str | dict[str, Any] | RobotDriver | None = None,
    **driver: Any,
) -> ArmRestEnv:
    """``url``: the arm's API (None: start a fake server here); ``driver``: RestArmConfig fields
    (timeout, read_retries, move_timeout, speed, ...). ``effort_limit`` is in the arm's current
    unit (the fake reports |servo torque| in N m as its "current")."""
    server = None
    if url is not None and robot is not None:
        raise ValueError(f"arm-reach-rest: give url={url!r} or robot={robot!r}, not both")
    if robot in ("fake", "fake-real"):
        real, robot = real or robot == "fake-real", None
    if robot is None:  # the REST driver built below: refuse bad driver fields before a server starts
        check_driver_fields(url, token, driver)
    if robot is None and url is None:
        from teachbot.robots.arm.limits import ARM_TABLE
        from teachbot.robots.arm.server.app import ServerThread, create_app
        from teachbot.robots.arm.server.fake import FakeArm

        backend, low, high, dt = sim_arm_backend(real, real_seed)
        fake = FakeArm(backend, low, high, dt=dt, home=HOME, workspace=ARM_TABLE)
        srv = ServerThread(create_app(fake, token)).__enter__()
        server, url = (fake, srv), srv.url
    try:
        spec = robot if robot is not None else f"rest:{url}"
        arm = make_robot(spec, "arm", {"token": token, **driver}, default="rest")
        if not isinstance(arm, FKRestArm):
            raise ValueError(
                f"arm-reach-rest: robot={spec!r} is a {type(arm).__name__}, not a REST arm reporting its "
                "tool position; use the 'rest:URL' spec"
            )
    except BaseException:
        if server is not None:
            server[1].__exit__(None, None, None)
            server[0].shutdown()
        raise
    arm.jump_reset = server is not None if jump_reset is None else bool(jump_reset)
    if move_ticks:
        arm.move_extra = {"ticks": int(move_ticks)}
    task = ArmReachTask(goal_mode, action_scale, distance_threshold, fixed_goal, start)
    try:
        return ArmRestEnv(arm, task, max_episode_steps, effort_limit, watchdog_s, place_objects, server)
    except BaseException:
        if server is not None:
            server[1].__exit__(None, None, None)
            server[0].shutdown()
        raise
