"""``sim-rover``: a simulated tracked robot (the Zumo of Human-in-the-loop Transfer Learning, §3) in an arena of wall panels.

The world: a rectangle of wall panels (default 150 x 150 cm, 3 panels of 50 cm a side = the
paper's 12 polypropylene panels), optionally an identical obstacle robot driving back and forth
along a line at 70 % PWM duty cycle (Experiment D, §4.4).

The robot: two tracks, PWM in [-400, 400] each (§3.2); a track at PWM p moves at
``p / 400 * v_max`` cm/s. One command runs both tracks for ``step_s`` seconds and stops (one action
of the paper). Kinematics are differential drive, integrated exactly along the arc; turning with
one track stopped pivots about that track, as the paper's turns do. Tracks slip a little: each
command's track speeds are multiplied by ``1 + N(0, motion_noise)``.

Collision model: the body is a disc of radius 6.5 cm (half the diagonal of 87 x 98 mm, Table 1).
A motion that would make the disc overlap a wall or the obstacle robot is cut at first contact
(found by bisection) and the robot stalls there for the rest of the step; the reading reports
``collision = 1``. Episodes do not end on a collision (the paper's robots kept going).

Sensors: four ultrasonic rangers (front, rear, right, left) on the body's edge, 2-400 cm (Table 1).
A reading is the nearest echo in a +-15 deg beam (three rays), plus Gaussian noise of standard
deviation ``0.3 cm + 1 %`` of the distance, quantised to 1 mm and clipped to [2, 400] cm.

RobotState of this driver: ``positions`` = the two tracks' last commanded PWM (left, right) (the
actuator state the safety layer limits), ``velocities`` = their speeds in cm/s, ``efforts`` = None,
``sensors`` = ``ultrasonic`` (4,) cm, ``pose`` (3,) = x, y [cm], heading [rad], ``collision`` (1,),
``obstacle`` (2,) [cm] when a moving obstacle exists.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from teachbot.registry import register
from teachbot.robots.base import RobotDriver, RobotError, RobotState

SENSORS = ("front", "rear", "right", "left")
#: sensor direction relative to the heading, in the SENSORS order
SENSOR_ANGLES = np.array([0.0, math.pi, -math.pi / 2, math.pi / 2])
PWM_MAX = 400.0
MIN_CM, MAX_CM = 2.0, 400.0


@dataclass(frozen=True)
class RoverBody:
    """Geometry and drive of the tracked robot (Zumo-like, Human-in-the-loop Transfer Learning Table 1)."""

    radius_cm: float = 6.5  # collision disc: half diagonal of 8.7 x 9.8 cm
    track_cm: float = 8.5  # distance between the two track centre lines
    sensor_offset_cm: tuple[float, float, float, float] = (4.35, 4.35, 4.9, 4.9)  # centre -> sensor
    v_max_cm_s: float = 50.0  # track speed at PWM 400
    beam_half_angle: float = math.radians(15.0)  # ultrasonic cone half-width


def panel_walls(width: float, height: float, panels_per_side: int) -> np.ndarray:
    """Wall segments (n, 2, 2) of a width x height rectangle made of ``panels_per_side`` panels a side."""
    corners = np.array([[0, 0], [width, 0], [width, height], [0, height], [0, 0]], float)
    segs = []
    for a, b in zip(corners[:-1], corners[1:]):
        for k in range(panels_per_side):
            segs.append([a + (b - a) * k / panels_per_side, a + (b - a) * (k + 1) / panels_per_side])
    return np.asarray(segs)


def ray_distances(
    origins: np.ndarray, dirs: np.ndarray, walls: np.ndarray, discs: np.ndarray, disc_r: float
) -> np.ndarray:
    """Distance along each ray (n, 2)+(n, 2 unit) to the nearest wall segment or disc; inf if none.

    Batched over rays x segments: solve o + t u = p + s e with t >= 0, s in [0, 1].
    """
    p, e = walls[:, 0], walls[:, 1] - walls[:, 0]  # (m, 2)
    d = p[None] - origins[:, None]  # (n, m, 2)
    den = dirs[:, None, 0] * e[None, :, 1] - dirs[:, None, 1] * e[None, :, 0]  # cross(u, e)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (d[..., 0] * e[None, :, 1] - d[..., 1] * e[None, :, 0]) / den
        s = (d[..., 0] * dirs[:, None, 1] - d[..., 1] * dirs[:, None, 0]) / den
    ok = (np.abs(den) > 1e-12) & (t >= 0) & (s >= 0) & (s <= 1)
    best = np.where(ok, t, np.inf).min(axis=1)
    if len(discs):
        oc = origins[:, None] - discs[None]  # (n, k, 2)
        b = np.einsum("nkj,nj->nk", oc, dirs)
        c = np.einsum("nkj,nkj->nk", oc, oc) - disc_r**2
        disc = b * b - c
        with np.errstate(invalid="ignore"):
            th = -b - np.sqrt(disc)
        hit = (disc >= 0) & (th >= 0)
        best = np.minimum(best, np.where(hit, th, np.inf).min(axis=1))
    return best


def segment_distance(point: np.ndarray, walls: np.ndarray) -> float:
    """Smallest distance from ``point`` (2,) to any segment of ``walls`` (m, 2, 2)."""
    p, e = walls[:, 0], walls[:, 1] - walls[:, 0]
    s = np.clip(np.einsum("mj,mj->m", point - p, e) / np.einsum("mj,mj->m", e, e), 0.0, 1.0)
    return float(np.min(np.linalg.norm(p + s[:, None] * e - point, axis=1)))


def arc(pose: np.ndarray, vl: float, vr: float, dt: float, track: float) -> np.ndarray:
    """Differential-drive pose after ``dt`` s at track speeds ``vl``, ``vr`` (exact integration)."""
    x, y, th = pose
    v, w = 0.5 * (vl + vr), (vr - vl) / track
    if abs(w) < 1e-12:
        return np.array([x + v * dt * math.cos(th), y + v * dt * math.sin(th), th])
    th2 = th + w * dt
    return np.array(
        [
            x + v / w * (math.sin(th2) - math.sin(th)),
            y - v / w * (math.cos(th2) - math.cos(th)),
            math.atan2(math.sin(th2), math.cos(th2)),
        ]
    )


def noise_seed(rng: np.random.Generator | None) -> int | None:
    """The rovers' noise seed for a reset: one draw from the caller's ``rng`` (None: fresh entropy)."""
    return None if rng is None else int(rng.integers(2**31 - 1))


@register(
    "robot",
    "sim-rover",
    description="simulated tracked rover (Zumo-like) with 4 ultrasonic sensors in a panel arena",
)
class SimRover(RobotDriver):
    """The arena world and the rover; see the module docstring for the model."""

    n_joints = 2  # the two tracks

    def __init__(
        self,
        width_cm: float = 150.0,
        height_cm: float = 150.0,
        panels_per_side: int = 3,
        step_s: float = 0.25,
        sensor_noise: bool = True,
        motion_noise: float = 0.03,
        moving_obstacle: bool = False,
        obstacle_duty: float = 0.7,
        obstacle_line: tuple[float, float, float] | None = None,
        substeps: int = 10,
        body: RoverBody | None = None,
    ):
        if width_cm <= 20 or height_cm <= 20:
            raise ValueError(f"arena {width_cm} x {height_cm} cm: too small for the robot")
        if not 0 < step_s <= 2:
            raise ValueError(f"step_s={step_s}: must be in (0, 2] s")
        self.body = body or RoverBody()
        self.width, self.height = float(width_cm), float(height_cm)
        self.walls = panel_walls(self.width, self.height, panels_per_side)
        self.step_s, self.substeps = float(step_s), int(substeps)
        self.sensor_noise, self.motion_noise = bool(sensor_noise), float(motion_noise)
        self.moving_obstacle = bool(moving_obstacle)
        self.obstacle_speed = obstacle_duty * self.body.v_max_cm_s  # 70 % duty = PWM 280 of 400
        # (y, x_from, x_to): the obstacle's line, across the upper part of the arena (Fig. 7a)
        self.obstacle_line = obstacle_line or (0.72 * self.height, 0.2 * self.width, 0.8 * self.width)
        self.pose = np.array([self.width / 2, self.height / 2, math.pi / 2])
        self.obstacle = np.array([self.obstacle_line[1], self.obstacle_line[0]])
        self.obstacle_dir = 1.0
        self.pwm = np.zeros(2)
        self.speed = np.zeros(2)
        self.collided = False
        self.connected = False
        self.rng = np.random.default_rng(0)

    # -- RobotDriver -------------------------------------------------------------------------------
    def connect(self) -> None:
        self.connected = True

    def close(self) -> None:
        self.connected = False

    def stop(self) -> None:
        self.pwm[:] = 0.0
        self.speed[:] = 0.0

    def reset(
        self, positions: np.ndarray | None = None, rng: np.random.Generator | None = None
    ) -> RobotState:
        """Place the robot at pose (x, y, heading) (default: centre, facing up); reseed the noise with
        :func:`noise_seed` of ``rng`` (the draw the serial rover sends to its robot)."""
        return self.reset_seeded(positions, noise_seed(rng))

    def reset_seeded(self, positions: np.ndarray | None, seed: int | None) -> RobotState:
        """:meth:`reset` with the noise seed itself (the serial fake's side of ``R``)."""
        self.connect()
        pose = (
            np.array([self.width / 2, self.height / 2, math.pi / 2])
            if positions is None
            else np.asarray(positions, float)
        )
        if pose.shape != (3,) or not np.isfinite(pose).all():
            raise RobotError(f"sim-rover: bad start pose {pose}")
        r = self.body.radius_cm
        if not (r <= pose[0] <= self.width - r and r <= pose[1] <= self.height - r):
            raise RobotError(
                f"sim-rover: start pose ({pose[0]:.4g}, {pose[1]:.4g}) cm is outside the "
                f"{self.width:g} x {self.height:g} cm arena"
            )
        self.rng = np.random.default_rng(seed)
        self.pose = pose.copy()
        self.obstacle = np.array([self.obstacle_line[1], self.obstacle_line[0]])
        self.obstacle_dir = 1.0
        if self._overlaps(self.pose[:2]):
            raise RobotError(f"sim-rover: start pose {pose} overlaps a wall or the obstacle")
        self.stop()
        self.collided = False
        return self.read()

    def command(self, target: np.ndarray, **kwargs: Any) -> None:
        """Run the tracks at PWM ``target`` = (left, right) for ``duration_s`` (default step_s), then stop."""
        if not self.connected:
            raise RobotError("sim-rover: command() before connect()")
        t = np.asarray(target, dtype=np.float64)
        if t.shape != (2,) or not np.isfinite(t).all() or np.any(np.abs(t) > PWM_MAX):
            raise RobotError(f"sim-rover: refusing track command {t} (need 2 finite PWM values in +-400)")
        duration = float(kwargs.get("duration_s", self.step_s))
        self.pwm = t.copy()
        v = t / PWM_MAX * self.body.v_max_cm_s
        if self.motion_noise > 0:
            v = v * (1.0 + self.motion_noise * self.rng.standard_normal(2))
        self.speed = v
        self.collided = self._integrate(v, duration)

    def read(self) -> RobotState:
        if not self.connected:
            raise RobotError("sim-rover: read() before connect()")
        sensors = {
            "ultrasonic": self.ultrasonic(),
            "pose": self.pose.copy(),
            "collision": np.array([float(self.collided)]),
        }
        if self.moving_obstacle:
            sensors["obstacle"] = self.obstacle.copy()
        return RobotState(self.pwm.copy(), self.speed.copy(), None, sensors)

    # -- the world ---------------------------------------------------------------------------------
    def _discs(self) -> np.ndarray:
        return self.obstacle[None] if self.moving_obstacle else np.zeros((0, 2))

    def _overlaps(self, c: np.ndarray) -> bool:
        r = self.body.radius_cm
        if segment_distance(c, self.walls) < r - 1e-9:
            return True
        return self.moving_obstacle and float(np.linalg.norm(c - self.obstacle)) < 2 * r - 1e-9

    def _integrate(self, v: np.ndarray, duration: float) -> bool:
        """Move robot (and obstacle) for ``duration`` in substeps; True if the robot hit something."""
        dt = duration / self.substeps
        hit, blocked = False, False
        for _ in range(self.substeps):
            if self.moving_obstacle:
                hit |= self._move_obstacle(dt)
            if blocked or not np.any(v):
                continue
            new = arc(self.pose, v[0], v[1], dt, self.body.track_cm)
            if not self._overlaps(new[:2]):
                self.pose = new
                continue
            lo, hi = 0.0, 1.0  # bisect the largest free fraction of this substep
            for _ in range(12):
                mid = 0.5 * (lo + hi)
                if self._overlaps(arc(self.pose, v[0], v[1], mid * dt, self.body.track_cm)[:2]):
                    hi = mid
                else:
                    lo = mid
            self.pose = arc(self.pose, v[0], v[1], lo * dt, self.body.track_cm)
            hit = blocked = True  # the tracks stall against the obstacle for the rest of the step
        return hit

    def _move_obstacle(self, dt: float) -> bool:
        y, x0, x1 = self.obstacle_line
        new = self.obstacle + np.array([self.obstacle_dir * self.obstacle_speed * dt, 0.0])
        if new[0] > x1 or new[0] < x0:
            self.obstacle_dir = -self.obstacle_dir
            new = np.array([np.clip(new[0], x0, x1), y])
        if float(np.linalg.norm(new - self.pose[:2])) < 2 * self.body.radius_cm:
            self.obstacle_dir = -self.obstacle_dir  # it bumps into our robot and turns back
            return True
        self.obstacle = new
        return False

    def true_distances(self) -> np.ndarray:
        """Noise-free beam distances (4,) [cm] from each sensor to the nearest surface."""
        b = self.body
        phi = self.pose[2] + SENSOR_ANGLES
        off = np.asarray(b.sensor_offset_cm)
        origins = self.pose[:2] + off[:, None] * np.stack([np.cos(phi), np.sin(phi)], 1)
        spread = np.array([-b.beam_half_angle, 0.0, b.beam_half_angle])
        ang = (phi[:, None] + spread[None]).reshape(-1)
        dirs = np.stack([np.cos(ang), np.sin(ang)], 1)
        d = ray_distances(np.repeat(origins, 3, axis=0), dirs, self.walls, self._discs(), b.radius_cm)
        return d.reshape(4, 3).min(axis=1)

    def ultrasonic(self) -> np.ndarray:
        """One reading of the four rangers [cm]: noisy, 1 mm resolution, clipped to 2-400 cm."""
        d = self.true_distances()
        if self.sensor_noise:
            d = d + (0.3 + 0.01 * np.minimum(d, MAX_CM)) * self.rng.standard_normal(4)
        return np.clip(np.round(np.minimum(d, MAX_CM) * 10.0) / 10.0, MIN_CM, MAX_CM)
