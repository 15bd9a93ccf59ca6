"""Top-down RGB frames of the planar envs (``arena``, ``point-reach``), drawn with OpenCV.

What ``render_mode="rgb_array"`` gives those envs, so ``teachbot eval --video`` and the trainer's
``eval_videos`` work on them as on the MuJoCo arm:

* :func:`draw_arena` — the panel arena seen from above: walls, the start marks, the rover (its
  collision disc and heading), its four ultrasonic beams drawn to the length each sensor *read*
  (what the learner saw: a faulty sensor's noise shows as a beam of the wrong length), the moving
  obstacle, the path driven since the reset, a red disc on a collision step, and a caption (step,
  U(a), collisions). A robot that does not report its pose (a real rover over serial) gets a
  sensor-only view: the beams around a robot fixed at the centre.
* :func:`draw_point` — the [-1, 1]^2 table: the goal and its success radius, the point and its path.
* :func:`draw_nav` — ``nav-marker``'s room (Lifelong Learning Perspective): walls, furniture, the obstacle boxes, the
  marker on its wall and the success radius, the robot with its 24 sonar readings (decoded from
  the percept it was given) and its path.

World coordinates have y up; images have row 0 at the top. ``Canvas`` maps between them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from teachbot.envs.base import RobotTaskEnv, Task
from teachbot.robots.base import RobotDriver
from teachbot.safety import SafetyLayer

BG = (250, 250, 247)
WALL = (60, 60, 60)
GRID = (225, 225, 220)
PATH = (120, 150, 220)
ROBOT = (40, 90, 200)
HIT = (220, 40, 40)
BEAM = (235, 150, 30)
GOAL = (40, 170, 70)
TEXT = (20, 20, 20)
#: sensor directions relative to the heading: front, rear, right, left (the arena's SENSORS order)
SENSOR_ANGLES = (0.0, math.pi, -math.pi / 2, math.pi / 2)


def check_render_args(render_mode: str | None, render_size: Any) -> tuple[int, int]:
    """The (height, width) of a top-down env's frames, or a ValueError naming the bad argument
    (called by the env factories before they open a robot)."""
    if render_mode not in (None, "rgb_array"):
        raise ValueError(f"render_mode={render_mode!r}: only 'rgb_array' is supported")
    try:
        h, w = (int(v) for v in render_size)
    except (TypeError, ValueError):
        raise ValueError(f"render_size={render_size!r}: must be (height, width) in pixels") from None
    if not (32 <= h <= 4096 and 32 <= w <= 4096):
        raise ValueError(f"render_size={tuple(render_size)}: height and width must be in [32, 4096] pixels")
    return h, w


class TopDownEnv(RobotTaskEnv):
    """A :class:`RobotTaskEnv` drawn from above: checks ``render_mode`` / ``render_size``, keeps the
    path since the reset (one :meth:`_trail_point` per reset and step, only when rendering) and
    calls :meth:`_draw` from :meth:`render`. Subclasses give ``_trail_point`` and ``_draw``."""

    def __init__(
        self,
        robot: RobotDriver,
        task: Task,
        safety: SafetyLayer,
        max_episode_steps: int,
        render_mode: str | None = None,
        render_size: tuple[int, int] = (320, 320),
    ):
        size = check_render_args(render_mode, render_size)
        super().__init__(robot, task, safety, max_episode_steps)
        self.render_mode, self.render_size = render_mode, size
        self._path: list[np.ndarray] = []

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        out = super().reset(seed=seed, options=options)
        self._path = []
        self._remember()
        return out

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        out = super().step(action)
        self._remember()
        return out

    def _remember(self) -> None:
        if self.render_mode is not None and self._state is not None:
            point = self._trail_point()
            if point is not None:
                self._path.append(np.asarray(point, float).copy())

    def _trail_point(self) -> np.ndarray | None:
        """Where the robot is now, for the path (None: this robot does not know)."""
        raise NotImplementedError

    def _draw(self) -> np.ndarray:
        raise NotImplementedError

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        if self.render_mode != "rgb_array":
            return None
        if self._state is None:
            raise RuntimeError("render() before reset()")
        return self._draw()


class Canvas:
    """An (h, w, 3) uint8 RGB image showing the world box ``[x0, x1] x [y0, y1]`` with a margin."""

    def __init__(
        self, x0: float, x1: float, y0: float, y1: float, size: tuple[int, int], margin_px: int = 24
    ):
        h, w = int(size[0]), int(size[1])
        if h < 32 or w < 32 or h > 4096 or w > 4096:
            raise ValueError(f"render_size={size}: height and width must be in [32, 4096] pixels")
        if not (x1 > x0 and y1 > y0):
            raise ValueError(f"empty world box x [{x0}, {x1}], y [{y0}, {y1}]")
        self.h, self.w = h, w
        top = margin_px  # room for the caption
        self.scale = min((w - 2 * margin_px) / (x1 - x0), (h - top - margin_px) / (y1 - y0))
        self.ox = (w - self.scale * (x1 - x0)) / 2 - self.scale * x0
        self.oy = top + (h - top - margin_px - self.scale * (y1 - y0)) / 2 + self.scale * y1
        self.img = np.empty((h, w, 3), np.uint8)
        self.img[:] = BG

    def px(self, x: float, y: float) -> tuple[int, int]:
        """The pixel (column, row) of world point (x, y)."""
        return int(round(self.ox + self.scale * x)), int(round(self.oy - self.scale * y))

    def length(self, d: float) -> int:
        return max(1, int(round(self.scale * d)))

    def line(self, a: Any, b: Any, color: tuple[int, int, int], width: int = 1) -> None:
        import cv2

        cv2.line(self.img, self.px(a[0], a[1]), self.px(b[0], b[1]), color, width, cv2.LINE_AA)

    def polyline(self, pts: np.ndarray, color: tuple[int, int, int], width: int = 1) -> None:
        import cv2

        if len(pts) < 2:
            return
        p = np.array([self.px(x, y) for x, y in pts], np.int32).reshape(-1, 1, 2)
        cv2.polylines(self.img, [p], False, color, width, cv2.LINE_AA)

    def disc(
        self, c: Any, r: float, color: tuple[int, int, int], filled: bool = True, width: int = 1
    ) -> None:
        import cv2

        cv2.circle(self.img, self.px(c[0], c[1]), self.length(r), color, -1 if filled else width, cv2.LINE_AA)

    def box(self, b: Any, color: tuple[int, int, int]) -> None:
        """A filled axis-aligned box (x0, y0, x1, y1)."""
        import cv2

        (c0, r0), (c1, r1) = self.px(b[0], b[3]), self.px(b[2], b[1])
        cv2.rectangle(self.img, (c0, r0), (c1, r1), color, -1)

    def text(self, s: str, row: int = 0) -> None:
        import cv2

        scale = max(0.35, min(0.6, self.w / 640))
        y = int(14 + row * 18 * scale / 0.45)
        cv2.putText(self.img, s, (6, y), cv2.FONT_HERSHEY_SIMPLEX, scale, TEXT, 1, cv2.LINE_AA)


def _finite(a: np.ndarray | None) -> bool:
    return a is not None and bool(np.isfinite(np.asarray(a, float)).all())


def draw_arena(
    width_cm: float,
    height_cm: float,
    readings: np.ndarray,
    pose: np.ndarray | None = None,
    path: Sequence[np.ndarray] = (),
    obstacle: np.ndarray | None = None,
    collision: bool = False,
    starts: Sequence[np.ndarray] = (),
    caption: str = "",
    size: tuple[int, int] = (320, 320),
    radius_cm: float = 6.5,
    sensor_offset_cm: Any = (4.35, 4.35, 4.9, 4.9),
    max_cm: float = 400.0,
) -> np.ndarray:
    """One top-down frame of the arena (see the module docstring); ``readings`` (4,) [cm] in the
    order front, rear, right, left; ``pose`` (x, y, heading) or None for the sensor-only view."""
    r = np.asarray(readings, float).reshape(-1)
    if r.shape != (4,):
        raise ValueError(f"readings must be 4 values (front, rear, right, left), got shape {r.shape}")
    r = np.clip(np.nan_to_num(r, nan=0.0, posinf=max_cm), 0.0, max_cm)
    if _finite(pose):
        p = np.asarray(pose, float)
        c = Canvas(0.0, width_cm, 0.0, height_cm, size)
        step = width_cm / 6
        for k in range(1, 6):  # a light grid every 1/6 of the arena (the start marks' spacing)
            c.line((k * step, 0), (k * step, height_cm), GRID)
        c.line((0, 0), (width_cm, 0), WALL, 3)
        c.line((width_cm, 0), (width_cm, height_cm), WALL, 3)
        c.line((width_cm, height_cm), (0, height_cm), WALL, 3)
        c.line((0, height_cm), (0, 0), WALL, 3)
        for s in starts:
            c.disc(s[:2], 2.0, GRID, filled=False, width=2)
        pts = np.asarray([q[:2] for q in path if _finite(q)], float).reshape(-1, 2)
        c.polyline(pts, PATH, 2)
    else:  # sensor-only: the robot fixed at the centre, heading up, beams to scale
        reach = float(max(40.0, min(max_cm, r.max() + 10.0)))
        c = Canvas(-reach, reach, -reach, reach, size)
        p = np.array([0.0, 0.0, math.pi / 2])
        c.disc((0, 0), reach, GRID, filled=False)
    x, y, th = (float(v) for v in p)
    if _finite(obstacle):
        c.disc(np.asarray(obstacle, float), radius_cm, (110, 110, 110))
    for k, ang in enumerate(SENSOR_ANGLES):
        phi = th + ang
        u = np.array([math.cos(phi), math.sin(phi)])
        o = np.array([x, y]) + float(sensor_offset_cm[k]) * u
        c.line(o, o + r[k] * u, BEAM, 2)
    c.disc((x, y), radius_cm, HIT if collision else ROBOT)
    c.line((x, y), (x + radius_cm * math.cos(th), y + radius_cm * math.sin(th)), (255, 255, 255), 2)
    if caption:
        c.text(caption)
    return c.img


def draw_point(
    position: np.ndarray,
    goal: np.ndarray,
    threshold: float,
    bound: float = 1.0,
    path: Sequence[np.ndarray] = (),
    caption: str = "",
    size: tuple[int, int] = (320, 320),
) -> np.ndarray:
    """One top-down frame of point-reach: the table, the goal with its success radius, the path."""
    c = Canvas(-bound, bound, -bound, bound, size)
    for k in np.linspace(-bound, bound, 9)[1:-1]:
        c.line((k, -bound), (k, bound), GRID)
        c.line((-bound, k), (bound, k), GRID)
    corners = [(-bound, -bound), (bound, -bound), (bound, bound), (-bound, bound), (-bound, -bound)]
    c.polyline(np.asarray(corners), WALL, 2)
    g = np.asarray(goal, float)
    c.disc(g, threshold, GOAL, filled=False, width=2)
    c.disc(g, 0.015 * bound, GOAL)
    pts = np.asarray([q for q in path if _finite(q)], float).reshape(-1, 2)
    c.polyline(pts, PATH, 2)
    q = np.asarray(position, float)
    inside = float(np.linalg.norm(q - g)) <= threshold
    c.disc(q, 0.03 * bound, GOAL if inside else ROBOT)
    if caption:
        c.text(caption)
    return c.img


def draw_nav(
    width: float,
    depth: float,
    furniture: Sequence[Any],
    obstacles: np.ndarray,
    marker: np.ndarray,
    pose: np.ndarray,
    sonar_m: np.ndarray,
    success_radius: float,
    radius: float = 0.3,
    path: Sequence[np.ndarray] = (),
    marker_seen: bool = True,
    caption: str = "",
    size: tuple[int, int] = (300, 360),
) -> np.ndarray:
    """One top-down frame of the navigation room; ``sonar_m`` (24,) the sonar distances [m] every
    15 deg counter-clockwise from the heading; ``obstacles`` (k, 4) boxes (parked ones, outside the
    room, are not drawn); ``marker`` (x, y, nx, ny) on its wall with the inward normal."""
    c = Canvas(0.0, width, 0.0, depth, size)
    for b in furniture:
        c.box(b, (170, 170, 160))
    for b in np.asarray(obstacles, float).reshape(-1, 4):
        if np.isfinite(b).all() and b[2] > 0 and b[3] > 0:
            c.box(b, (120, 120, 120))
    c.polyline(np.array([(0, 0), (width, 0), (width, depth), (0, depth), (0, 0)], float), WALL, 3)
    mx, my, nx, ny = (float(v) for v in marker)
    c.disc((mx, my), success_radius, GOAL, filled=False, width=1)
    pts = np.asarray([q[:2] for q in path if _finite(q)], float).reshape(-1, 2)
    c.polyline(pts, PATH, 2)
    x, y, th = (float(v) for v in pose)
    d = np.clip(np.nan_to_num(np.asarray(sonar_m, float).reshape(-1), nan=0.0), 0.0, 100.0)
    for k, dk in enumerate(d):
        phi = th + 2 * math.pi * k / len(d)
        c.line((x, y), (x + dk * math.cos(phi), y + dk * math.sin(phi)), (245, 205, 140), 1)
    if marker_seen:
        c.line((x, y), (mx, my), (150, 215, 160), 1)
    tx, ty = -ny, nx  # along the wall
    c.line((mx - 0.25 * tx, my - 0.25 * ty), (mx + 0.25 * tx, my + 0.25 * ty), GOAL, 5)
    c.disc((x, y), radius, ROBOT)
    c.line((x, y), (x + radius * math.cos(th), y + radius * math.sin(th)), (255, 255, 255), 2)
    if caption:
        c.text(caption)
    return c.img
