"""``arena``: collision avoidance of a tracked robot with four ultrasonic sensors (Human-in-the-loop Transfer Learning).

Robot + task + safety, as every teachbot env. The robot is a driver picked by a robot spec
(:func:`teachbot.robots.spec.make_robot`, family ``rover``): the in-process simulator ``sim-rover``
(``"sim"``, default), or the ``serial-rover`` driver on a serial port (``robot="serial:/dev/pts/3"``,
a real Arduino robot or ``teachbot rover serve-fake``), so the same task and learner run on both.

Observation: the four readings front, rear, right, left [cm] at t, t-1, t-2 (``history`` frames,
newest first, 4 x history values); missing history at the start is zero (Human-in-the-loop Transfer Learning §2.3).
Actions (§3.2), at ``speed_pwm`` = 200 of +-400: 0 forward (200, 200), 1 backward (-200, -200),
2 right turn (200, 0), 3 left turn (0, 200): a turn stops one track and pivots about it.
Continuous control (Experiment G, §4.7): the action is the four output activations in [0, 1]; the
robot moves in the direction of the largest at a speed set by its value: < 0.1 stop, < 0.2 low
(PWM 100), < 0.55 moderate (200), else fast (300). (The paper lists 0.2-0.5 moderate and 0.6+ fast;
we split the gap in the middle.)
Reward: U(a(t)) of Eqs 1-2 (distance gained from the two nearest sensors of time t); positive when
the robot moved away from obstacles. Episodes end by truncation after ``max_episode_steps``.
Faults applied on the host side, so they work over a real robot as the paper did: ``faulty_sensor``
adds U(-150, 150) to that reading (Experiment E, clipped to the 2-400 cm range), ``faulty_motor``
runs that track at half speed (F). The moving obstacle (D) is part of the robot's world: a sim-rover
option (``moving_obstacle=True``) or ``serve-fake --moving-obstacle``.
info: ``collision`` (this step), ``collisions`` (episode count), ``min_sensor`` (healthy sensors
only), ``pose`` (x, y, heading) when the robot knows it, ``is_success`` = no collision yet.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces

from teachbot.envs.base import Task
from teachbot.envs.topdown import TopDownEnv, check_render_args, draw_arena
from teachbot.registry import register
from teachbot.robots.base import RobotDriver, RobotState
from teachbot.robots.rover.sim import SimRover
from teachbot.robots.spec import make_robot
from teachbot.safety import SafetyLayer, SafetyLimits

SENSORS = ("front", "rear", "right", "left")
ACTIONS = ("forward", "backward", "right", "left")
MOTORS = ("left", "right")
MAX_CM = 400.0
#: (left, right) track sign pattern of each action
PATTERNS = np.array([[1.0, 1.0], [-1.0, -1.0], [1.0, 0.0], [0.0, 1.0]])
#: continuous control: activation thresholds and the PWM of stop / low / moderate / fast
LEVEL_EDGES = (0.1, 0.2, 0.55)
LEVEL_PWM = (0.0, 100.0, 200.0, 300.0)
START_MARKS = ("bottom-left", "bottom-centre", "bottom-right", "centre")


def start_pose(name: str, width: float, height: float) -> np.ndarray:
    """The paper's start marks (§4.2): bottom-left, bottom-centre, bottom-right (facing up), centre."""
    xs = {"bottom-left": width / 6, "bottom-centre": width / 2, "bottom-right": 5 * width / 6}
    if name == "centre":
        return np.array([width / 2, height / 2, math.pi / 2])
    if name not in xs:
        raise ValueError(f"start={name!r}: must be one of {', '.join([*xs, 'centre'])}")
    return np.array([xs[name], 20.0, math.pi / 2])


def distance_gain(prev: np.ndarray, new: np.ndarray) -> np.ndarray:
    """U(a(t)) of Human-in-the-loop Transfer Learning Eqs 1-2 for readings (..., 4): ||new[i1, i2]|| - ||prev[i1, i2]||,
    where i1, i2 index the two smallest readings of ``prev`` (time t)."""
    prev, new = np.asarray(prev, float), np.asarray(new, float)
    idx = np.argsort(prev, axis=-1, kind="stable")[..., :2]
    before = np.take_along_axis(prev, idx, -1)
    after = np.take_along_axis(new, idx, -1)
    return np.sqrt((after**2).sum(-1)) - np.sqrt((before**2).sum(-1))


class ArenaTask(Task):
    """Turns actions into track PWM and readings into the time-delayed observation and U(a) reward."""

    def __init__(
        self,
        width: float = 150.0,
        height: float = 150.0,
        start: str = "bottom-left",
        history: int = 3,
        speed_pwm: float = 200.0,
        continuous: bool = False,
        faulty_sensor: str | None = None,
        faulty_motor: str | None = None,
        fault_cm: float = 150.0,
    ):
        if history < 1:
            raise ValueError(f"history={history}: must be >= 1")
        if faulty_sensor is not None and faulty_sensor not in SENSORS:
            raise ValueError(f"faulty_sensor={faulty_sensor!r}: must be one of {', '.join(SENSORS)} or None")
        if faulty_motor is not None and faulty_motor not in MOTORS:
            raise ValueError(f"faulty_motor={faulty_motor!r}: must be one of {', '.join(MOTORS)} or None")
        if not 0 < speed_pwm <= 400:
            raise ValueError(f"speed_pwm={speed_pwm}: must be in (0, 400]")
        start_pose(start, width, height)  # validates the name
        self.width, self.height, self.start = width, height, start
        self.history, self.speed_pwm, self.continuous = history, float(speed_pwm), continuous
        self.faulty_sensor, self.faulty_motor, self.fault_cm = faulty_sensor, faulty_motor, fault_cm
        self.healthy = np.array([s != faulty_sensor for s in SENSORS])
        self.motor_scale = np.array([0.5 if m == faulty_motor else 1.0 for m in MOTORS])
        self.observation_space = spaces.Box(0.0, MAX_CM, (4 * history,), np.float32)
        self.action_space = spaces.Box(0.0, 1.0, (4,), np.float32) if continuous else spaces.Discrete(4)
        self.frames = np.zeros((history, 4))
        self.fault_rng = np.random.default_rng(0)
        self.collisions = 0

    def reset(
        self, robot: RobotDriver, rng: np.random.Generator, options: dict[str, Any] | None
    ) -> RobotState:
        options = options or {}
        if "pose" in options:
            pose = np.asarray(options["pose"], float)
        else:
            pose = start_pose(options.get("start", self.start), self.width, self.height)
        state = robot.reset(pose, rng=rng)  # the rovers draw their noise seed from rng first
        self.fault_rng = np.random.default_rng(int(rng.integers(2**31 - 1)))
        self.frames = np.zeros((self.history, 4))
        self.collisions = 0
        return state

    def level(self, value: float) -> float:
        """Continuous control: the PWM of an activation (stop / low / moderate / fast)."""
        return LEVEL_PWM[int(np.searchsorted(LEVEL_EDGES, value, side="right"))]

    def target(self, action: np.ndarray, state: RobotState) -> np.ndarray:
        if self.continuous:
            a = np.asarray(action, float)
            k = int(np.argmax(a))
            pwm = self.level(float(a[k]))
        else:
            k, pwm = int(action), self.speed_pwm
        return PATTERNS[k] * pwm * self.motor_scale

    def readings(self, state: RobotState) -> np.ndarray:
        r = np.asarray(state.sensors["ultrasonic"], float).copy()
        if self.faulty_sensor is not None:
            i = SENSORS.index(self.faulty_sensor)
            r[i] = np.clip(r[i] + self.fault_rng.uniform(-self.fault_cm, self.fault_cm), 2.0, MAX_CM)
        return r

    def observe(self, state: RobotState) -> np.ndarray:
        # Called exactly once per reset/step by RobotTaskEnv: it shifts the history window.
        self.frames = np.roll(self.frames, 1, axis=0)
        self.frames[0] = self.readings(state)
        return self.frames.reshape(-1).astype(np.float32)

    def reward(self, state: RobotState, obs: Any) -> tuple[float, bool, dict[str, Any]]:
        new, prev = self.frames[0], self.frames[1] if self.history > 1 else self.frames[0]
        u = float(distance_gain(prev, new)) if np.any(prev) else 0.0
        hit = bool(state.sensors.get("collision", np.zeros(1))[0])
        self.collisions += int(hit)
        info: dict[str, Any] = {
            "collision": hit,
            "collisions": self.collisions,
            "U": u,
            "min_sensor": float(new[self.healthy].min()),
            "is_success": float(self.collisions == 0),
        }
        for key in ("pose", "obstacle"):
            if key in state.sensors:
                info[key] = np.asarray(state.sensors[key], float).copy()
        return u, False, info


class ArenaEnv(TopDownEnv):
    """RobotTaskEnv whose reward needs the previous frame (kept by the task when history == 1).

    ``render_mode="rgb_array"``: :meth:`render` draws the arena from above
    (:func:`teachbot.envs.topdown.draw_arena`): the rover, the beams as its sensors read them, the
    path since the reset, the obstacle, collisions."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}  # one action = step_s = 0.25 s
    _last: dict[str, Any]  # U, collision, collisions of the last step (the caption); set by reset

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        self._last = {}
        return super().reset(seed=seed, options=options)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        task: ArenaTask = self.task  # type: ignore[assignment]
        prev = task.frames[0].copy()
        obs, r, term, trunc, info = super().step(action)
        if task.history == 1:  # no t-1 frame in the observation: compute U from the kept one
            r = float(distance_gain(prev, task.frames[0]))
            info["U"] = r
        self._last = {"U": r, "collision": info["collision"], "collisions": info["collisions"]}
        return obs, r, term, trunc, info

    def _trail_point(self) -> np.ndarray | None:
        return self._state.sensors.get("pose") if self._state is not None else None

    def _draw(self) -> np.ndarray:
        assert self._state is not None
        task: ArenaTask = self.task  # type: ignore[assignment]
        s = self._state.sensors
        body = getattr(self.robot, "body", None)
        last = self._last
        caption = f"step {self._t}"
        if last:
            caption += f"  U {last['U']:+.1f} cm  hits {last['collisions']}"
        if task.faulty_sensor is not None:
            caption += f"  faulty {task.faulty_sensor}"
        return draw_arena(
            task.width,
            task.height,
            task.frames[0],
            pose=s.get("pose"),
            path=self._path,
            obstacle=s.get("obstacle"),
            collision=bool(last.get("collision", False)),
            starts=[start_pose(n, task.width, task.height) for n in START_MARKS],
            caption=caption,
            size=self.render_size,  # type: ignore[arg-type]
            radius_cm=getattr(body, "radius_cm", 6.5),
            sensor_offset_cm=getattr(body, "sensor_offset_cm", (4.35, 4.35, 4.9, 4.9)),
        )


@register(
    "env",
    "arena",
    description="tracked robot, 4 ultrasonic sensors, panel arena: collision avoidance (Oriyama et al. 2025)",
)
def make_arena(
    start: str = "bottom-left",
    max_episode_steps: int = 50,
    history: int = 3,
    continuous: bool = False,
    faulty_sensor: str | None = None,
    faulty_motor: str | None = None,
    moving_obstacle: bool = False,
    speed_pwm: float = 200.0,
    max_pwm: float = 400.0,
    width_cm: float = 150.0,
    height_cm: float = 150.0,
    step_s: float = 0.25,
    sensor_noise: bool = True,
    motion_noise: float = 0.03,
    robot: str | dict[str, Any] | RobotDriver | None = None,
    render_mode: str | None = None,
    render_size: tuple[int, int] = (320, 320),
) -> ArenaEnv:
    """The arena env; ``robot``: a rover spec (:mod:`teachbot.robots.spec`): "sim" (default),
    "serial:/dev/ttyUSB0[@115200]", a registered robot name, a dict config or a driver.
    ``render_mode="rgb_array"``: top-down frames of ``render_size`` (height, width) pixels."""
    check_render_args(render_mode, render_size)  # before a robot is opened
    world = {
        "width_cm": width_cm,
        "height_cm": height_cm,
        "step_s": step_s,
        "sensor_noise": sensor_noise,
        "motion_noise": motion_noise,
        "moving_obstacle": moving_obstacle,
        "step_ms": int(round(1000 * step_s)),
    }
    driver = make_robot(robot, "rover", world)
    if moving_obstacle and not isinstance(driver, SimRover):
        raise ValueError(
            "moving_obstacle is part of the robot's world: start the fake robot with "
            "`teachbot rover serve-fake --moving-obstacle` (or place one in the real arena)"
        )
    task = ArenaTask(width_cm, height_cm, start, history, speed_pwm, continuous, faulty_sensor, faulty_motor)
    if not 0 < max_pwm <= 400:
        raise ValueError(f"max_pwm={max_pwm}: must be in (0, 400]")
    # The safety layer limits each track's PWM and lets a command reverse a track fully.
    limits = SafetyLimits(
        low=np.full(2, -max_pwm), high=np.full(2, max_pwm), max_delta=np.full(2, 2 * max_pwm)
    )
    return ArenaEnv(driver, task, SafetyLayer(limits), max_episode_steps, render_mode, render_size)
