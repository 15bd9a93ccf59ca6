"""A vectorised simulation of many Xavier-like robots navigating to a marker (Lifelong Learning Perspective, §IV).

Every robot of a :class:`NavBatch` lives in its own copy of one room (axis-aligned walls and
furniture, optional obstacles), carries 24 noisy sonars, a narrow laser and a camera tracking the
marker, and is driven by 7 discrete actions from sharp turns to straight motion, one per "3 s".
Everything is numpy, batched over robots (no Python loop over robots in ``step``).

Percept (46 values, all in [0, 1]), as in §IV:

* 24 sonars, every 15 deg around the robot, distance d with multiplicative noise, log-scaled:
  ``log(d / d_min) / log(d_max / d_min)``;
* 10 laser beams over +-15 deg in front, each the mean of 3 sub-beams ("locally averaged"),
  accurate (small noise), short range: ``d / laser_range``;
* 12 camera values: a Gaussian population code of the marker's horizontal bearing over the
  camera's field of view; all zero when the marker is out of view.

Obstacle avoidance (§IV: "whenever the projected path of the robot was blocked by an obstacle, the
robot decelerated and, if necessary, changed its motion direction (regardless of the commanded
action)"): the commanded turn is always executed (a round robot can turn on the spot); the
projected path is the swept disc of the robot (rays parallel to the heading across its width);
when it is blocked within ``turn_dist`` the motion direction is changed by the smallest deflection
(10 ... 90 deg, the commanded turn's side first) that frees it, and the robot decelerates with the
clearance. A routine that probes 5 rays over +-20 deg from the centre would miss
box corners beside the robot; the disc check then refused the move while the search undid the
commanded turn, and the bearing-steering reference dead-locked in 83 % of the obstacle episodes.

Camera: the pan unit tracks the marker ("making heavily use of the robot's pan/tilt unit", §IV)
over +-90 deg (the paper gives no range; the earlier +-70 deg lost the marker whenever the
avoidance routine turned the robot round a box: the reference controller then lost it in 19 %).

Departures from the paper (it used a real robot): the world is 2-D and exact; by default the marker
is seen over obstacles (it hangs above them; ``occlusion=True``: a box on the line of sight hides
it, the camera values are zero, and the episode goes on), so "lost" means outside the field of view
or behind its wall;
"halting in front of the marker" is reaching ``success_radius`` with the marker near the image
centre (the robot then halts: its avoidance routine would stop it at the wall anyway).

Noise comes from a counter-based hash of (robot key, step, sensor), so robot ``i`` of a batch
produces exactly the same percepts as a single env reset with the same seed.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from teachbot.envs.nav.geometry import box_segments, hash_normal, raycast, wall_distance, wrap

__all__ = [
    "NavBatch",
    "NavParams",
    "ROOMS",
    "Room",
    "box_segments",
    "hash_normal",
    "raycast",
    "wall_distance",
    "wrap",
]

N_SONAR, N_LASER, N_CAMERA = 24, 10, 12
OBS_DIM = N_SONAR + N_LASER + N_CAMERA  # 46
N_ACTIONS = 7
#: heading change (deg) and forward travel (m) per 3-s action: sharp left ... straight ... sharp right
TURN_DEG = np.array([60.0, 30.0, 12.0, 0.0, -12.0, -30.0, -60.0])
TRAVEL_M = np.array([0.35, 0.6, 0.8, 0.9, 0.8, 0.6, 0.35])

Box = tuple[float, float, float, float]  # x0, y0, x1, y1


@dataclass(frozen=True)
class Room:
    """A rectangular room [0, width] x [0, depth] with furniture boxes and marker places.

    markers: (x, y, nx, ny) marker positions on walls with the inward wall normal. The first is
    the fixed marker of this room; ``marker="moving"`` samples one of all of them each episode.
    """

    name: str
    width: float
    depth: float
    furniture: tuple[Box, ...]
    markers: tuple[tuple[float, float, float, float], ...]


ROOMS: dict[str, Room] = {
    # task A: the "laboratory": desks and a cabinet along the walls
    "A": Room(
        "A",
        10.0,
        8.0,
        furniture=((0.0, 6.6, 1.6, 8.0), (3.0, 0.0, 5.0, 0.8), (9.2, 2.0, 10.0, 4.0)),
        markers=(
            (6.5, 8.0, 0.0, -1.0),
            (10.0, 6.0, -1.0, 0.0),
            (0.0, 3.5, 1.0, 0.0),
            (7.0, 0.0, 0.0, 1.0),
            (3.5, 8.0, 0.0, -1.0),
        ),
    ),
    # task B: another room, another marker: a long office with a partition and a pillar
    "B": Room(
        "B",
        12.0,
        7.0,
        furniture=((5.9, 0.0, 6.1, 2.4), (8.5, 4.5, 9.3, 5.3), (0.0, 0.0, 1.2, 1.2)),
        markers=((12.0, 4.0, -1.0, 0.0), (3.0, 7.0, 0.0, -1.0), (9.0, 0.0, 0.0, 1.0), (0.0, 4.5, 1.0, 0.0)),
    ),
}


def room_segments(room: Room) -> np.ndarray:
    """(S, 4) wall + furniture segments of a room."""
    walls = box_segments(np.array([0.0, 0.0, room.width, room.depth]))
    furn = (
        box_segments(np.array(room.furniture, float)).reshape(-1, 4) if room.furniture else np.zeros((0, 4))
    )
    return np.concatenate([walls, furn], 0)


@dataclass(frozen=True)
class NavParams:
    """Sensor, motion and task constants of the navigation world (lengths in m, angles in deg)."""

    radius: float = 0.3
    sonar_min: float = 0.15
    sonar_max: float = 6.0
    sonar_noise: float = 0.06
    laser_range: float = 4.0
    laser_fov: float = 30.0
    laser_noise: float = 0.01
    camera_fov: float = 180.0  # the pan unit tracks the marker over +-90 deg (see the module docstring)
    camera_sigma: float = 11.0
    success_radius: float = 1.2
    success_bearing: float = 25.0
    start_dist: tuple[float, float] = (3.0, 7.0)
    start_bearing: float = 30.0
    substeps: int = 3
    slow_dist: float = 0.9
    turn_dist: float = 0.55
    stop_dist: float = 0.15
    obstacle_size: tuple[float, float] = (0.8, 1.1)  # side of the square obstacles, uniform in this range
    occlusion: bool = False  # obstacles hide the marker from the camera (they are lower by default)
    # free space between an obstacle and any wall or furniture: a box 0.1 m from a wall sealed the
    # corridor, and the avoidance routine turned the robot away from the marker in that pocket
    obstacle_passage: float = 0.9


class NavBatch:
    """``n`` robots at once. ``reset(seeds, mask)`` / ``step(actions)`` on (n,) arrays.

    room: "A" or "B" (see :data:`ROOMS`); marker: "fixed" (the room's marker place
    ``marker_index`` for the whole experiment) or "moving" (a random one of the places
    ``marker_choices``, all by default, each episode); obstacles: number of square boxes put on
    the way at each reset (the first on the straight line start -> marker), their side uniform in
    ``obstacle_size`` (default 0.8-1.1 m), at least ``obstacle_passage`` (default 0.9 m) from every
    wall and piece of furniture; ``occlusion``: the boxes hide the marker from the camera while they
    are on the line of sight (default: it hangs above them). These override :class:`NavParams`.
    """

    #: deflections (deg) of the motion direction the avoidance routine tries, smallest first
    _AVOID_OFFSETS = np.array(
        [0.0, 10.0, -10.0, 20.0, -20.0, 30.0, -30.0, 45.0, -45.0, 60.0, -60.0, 90.0, -90.0]
    )
    _MARGIN = 0.02  # safety margin (m) around the robot's disc

    def __init__(
        self,
        n: int,
        room: str = "A",
        marker: str = "fixed",
        obstacles: int = 0,
        max_steps: int = 25,
        params: NavParams | None = None,
        marker_index: int = 0,
        marker_choices: tuple[int, ...] | None = None,
        start_bearing: float | None = None,
        obstacle_size: tuple[float, float] | None = None,
        occlusion: bool | None = None,
        obstacle_passage: float | None = None,
    ):
        if room not in ROOMS:
            raise ValueError(f"room={room!r}: known rooms {sorted(ROOMS)}")
        if marker not in ("fixed", "moving"):
            raise ValueError(f"marker={marker!r}: expected 'fixed' or 'moving'")
        n_places = len(ROOMS[room].markers)
        choices = tuple(range(n_places)) if marker_choices is None else tuple(marker_choices)
        if not choices or not all(0 <= k < n_places for k in (marker_index, *choices)):
            raise ValueError(
                f"marker_index={marker_index}, marker_choices={marker_choices}: room {room} has "
                f"marker places 0..{n_places - 1}"
            )
        self.marker_index, self.marker_choices = marker_index, choices
        if obstacles < 0 or n < 1 or max_steps < 1:
            raise ValueError(
                f"need n >= 1, obstacles >= 0, max_steps >= 1 (got {n}, {obstacles}, {max_steps})"
            )
        self.n, self.room, self.marker_mode, self.n_obstacles = n, ROOMS[room], marker, obstacles
        self.max_steps, self.p = max_steps, params or NavParams()
        if start_bearing is not None:  # the marker's bearing at the start is uniform in +-start_bearing
            if not 0.0 <= start_bearing < self.p.camera_fov / 2:
                raise ValueError(
                    f"start_bearing={start_bearing}: must be in [0, {self.p.camera_fov / 2}) (the marker "
                    "must be in view at the start)"
                )
            self.p = dataclasses.replace(self.p, start_bearing=float(start_bearing))
        if obstacle_size is not None:
            lo, hi = (float(v) for v in obstacle_size)
            if not 0.2 <= lo <= hi <= 3.0:
                raise ValueError(
                    f"obstacle_size={tuple(obstacle_size)}: need 0.2 <= smallest <= largest <= 3.0 (the "
                    "side of a square obstacle in m)"
                )
            self.p = dataclasses.replace(self.p, obstacle_size=(lo, hi))
        if occlusion is not None:
            self.p = dataclasses.replace(self.p, occlusion=bool(occlusion))
        if obstacle_passage is not None:
            if not 0.0 <= obstacle_passage <= 2.0:
                raise ValueError(f"obstacle_passage={obstacle_passage}: must be in [0, 2] m")
            self.p = dataclasses.replace(self.p, obstacle_passage=float(obstacle_passage))
        self.static_segs = room_segments(self.room)
        self.rngs = [np.random.default_rng(i) for i in range(n)]
        self.pose = np.zeros((n, 3))
        self.marker = np.tile(np.array(self.room.markers[marker_index], float), (n, 1))
        self.obstacles = np.full((n, obstacles, 4), -10.0)  # boxes, parked far away until reset
        self.key = np.zeros(n, np.uint64)
        self.t = np.zeros(n, np.int64)
        p = self.p
        self.sonar_rel = np.deg2rad(np.arange(N_SONAR) * 360.0 / N_SONAR)
        beams = np.linspace(-p.laser_fov / 2, p.laser_fov / 2, N_LASER)
        sub = (p.laser_fov / N_LASER) / 3.0
        self.laser_rel = np.deg2rad((beams[:, None] + np.array([-sub, 0.0, sub])[None, :]).ravel())
        self.cam_centres = np.deg2rad(np.linspace(-p.camera_fov / 2, p.camera_fov / 2, N_CAMERA))

    # -- geometry ----------------------------------------------------------------------------
    def segments(self, idx: np.ndarray | None = None) -> np.ndarray:
        """(n, S, 4) segments each robot sees: room + its own obstacles."""
        obs = self.obstacles if idx is None else self.obstacles[idx]
        m = len(obs)
        st = np.broadcast_to(self.static_segs, (m, *self.static_segs.shape))
        return np.concatenate([st, box_segments(obs).reshape(m, -1, 4)], 1)

    def occupied(self, xy: np.ndarray, boxes: np.ndarray, margin: float) -> np.ndarray:
        """(m,) whether points (m, 2) are within ``margin`` of a wall, furniture or a box (m, k, 4)."""
        r = self.room
        out = (
            (xy[:, 0] < margin)
            | (xy[:, 1] < margin)
            | (xy[:, 0] > r.width - margin)
            | (xy[:, 1] > r.depth - margin)
        )
        allb = np.concatenate(
            [
                np.broadcast_to(
                    np.array(r.furniture, float).reshape(1, -1, 4), (len(xy), len(r.furniture), 4)
                ),
                boxes,
            ],
            1,
        )
        inside = (
            (xy[:, None, 0] > allb[..., 0] - margin)
            & (xy[:, None, 0] < allb[..., 2] + margin)
            & (xy[:, None, 1] > allb[..., 1] - margin)
            & (xy[:, None, 1] < allb[..., 3] + margin)
        )
        return out | inside.any(-1)

    def bearing(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(bearing to marker in robot frame, distance, in front of the marker's wall) per robot."""
        dx = self.marker[:, 0] - self.pose[:, 0]
        dy = self.marker[:, 1] - self.pose[:, 1]
        b = wrap(np.arctan2(dy, dx) - self.pose[:, 2])
        front = (-dx * self.marker[:, 2] - dy * self.marker[:, 3]) > 0.05
        return b, np.hypot(dx, dy), front

    def visible(self) -> np.ndarray:
        b, _, front = self.bearing()
        return front & (np.abs(b) < np.deg2rad(self.p.camera_fov / 2))

    def succeeded(self) -> np.ndarray:
        b, dist, front = self.bearing()
        return front & (dist < self.p.success_radius) & (np.abs(b) < np.deg2rad(self.p.success_bearing))

    # -- reset -------------------------------------------------------------------------------
    def reset(self, seeds: Sequence[int | None] | None = None, mask: np.ndarray | None = None) -> np.ndarray:
        """Reset robots where ``mask`` (all by default); ``seeds[i]`` reseeds robot i's generator."""
        idx = np.arange(self.n) if mask is None else np.flatnonzero(mask)
        for i in map(int, idx):  # resets are rare and use rejection sampling: a loop over them
            s = None if seeds is None else seeds[i]
            if s is not None:
                self.rngs[i] = np.random.default_rng(s)
            self._reset_one(i, self.rngs[i])
        return self.observe()

    def _reset_one(self, i: int, rng: np.random.Generator) -> None:
        p, r = self.p, self.room
        self.marker[i] = (
            r.markers[self.marker_choices[rng.integers(len(self.marker_choices))]]
            if self.marker_mode == "moving"
            else r.markers[self.marker_index]
        )
        mx, my, nx, ny = self.marker[i]
        no_boxes = np.zeros((1, 0, 4))
        # a start where the first obstacle does not fit on the way is drawn again, so that a test
        # "with one obstacle" always has one (large obstacles need starts far from the marker)
        for _ in range(10_000):
            xy = rng.uniform([0.0, 0.0], [r.width, r.depth])
            d = np.hypot(xy[0] - mx, xy[1] - my)
            depth = (xy[0] - mx) * nx + (xy[1] - my) * ny
            if not (
                p.start_dist[0] <= d <= p.start_dist[1]
                and depth > 1.0
                and not self.occupied(xy[None], no_boxes, 0.7)[0]
            ):
                continue
            head = np.arctan2(my - xy[1], mx - xy[0]) + np.deg2rad(
                rng.uniform(-p.start_bearing, p.start_bearing)
            )
            boxes = self._place_obstacles(rng, xy, self.marker[i, :2])
            if self.n_obstacles == 0 or boxes[0, 0] != -10.0:
                break
        else:  # pragma: no cover - every shipped room has room to start in
            raise RuntimeError(f"room {r.name}: found no start pose (obstacle_size={p.obstacle_size})")
        self.pose[i] = (xy[0], xy[1], wrap(head))
        self.obstacles[i] = boxes
        self.key[i] = rng.integers(0, 2**63, dtype=np.int64)
        self.t[i] = 0

    def _place_obstacles(self, rng: np.random.Generator, xy: np.ndarray, marker_xy: np.ndarray) -> np.ndarray:
        """(n_obstacles, 4) boxes for a start at ``xy``: the first on the straight path to the
        marker, the others anywhere free; a box that finds no place stays parked at -10 (none)."""
        p, r = self.p, self.room
        mx, my = marker_xy
        no_boxes = np.zeros((1, 0, 4))
        boxes = np.full((self.n_obstacles, 4), -10.0)
        for k in range(self.n_obstacles):
            for _ in range(1000):
                if k == 0:  # on the straight path, 35-60 % of the way, slightly off the line
                    f = rng.uniform(0.35, 0.6)
                    c = xy + f * (np.array([mx, my]) - xy) + rng.uniform(-0.3, 0.3, 2)
                else:
                    c = rng.uniform([0.0, 0.0], [r.width, r.depth])
                half = rng.uniform(p.obstacle_size[0] / 2, p.obstacle_size[1] / 2)
                bx = np.array([c[0] - half, c[1] - half, c[0] + half, c[1] + half])
                far_start = np.hypot(*(c - xy)) > half + 0.9
                far_marker = np.hypot(c[0] - mx, c[1] - my) > half + p.success_radius + 0.3
                clear = not self.occupied(c[None], no_boxes, half + p.obstacle_passage)[0]
                if far_start and far_marker and clear:
                    boxes[k] = bx
                    break
        return boxes

    def occluded(self) -> np.ndarray:
        """(n,) whether an obstacle box lies on the line of sight robot -> marker (slab test)."""
        if self.n_obstacles == 0:
            return np.zeros(self.n, bool)
        p0 = self.pose[:, None, :2]  # n 1 2
        d = self.marker[:, None, :2] - p0
        lo, hi = self.obstacles[..., :2], self.obstacles[..., 2:]  # n k 2
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (lo - p0) / d, (hi - p0) / d
        tmin, tmax = np.minimum(t1, t2), np.maximum(t1, t2)
        # a coordinate along which the sight line does not move: inside the slab or never in it
        flat = np.abs(d) < 1e-12
        inside = (p0 >= lo) & (p0 <= hi)
        tmin = np.where(flat, np.where(inside, -np.inf, np.inf), tmin)
        tmax = np.where(flat, np.where(inside, np.inf, -np.inf), tmax)
        enter, leave = tmin.max(-1), tmax.min(-1)
        return ((leave >= np.maximum(enter, 0.0)) & (enter <= 1.0)).any(-1)

    # -- sensing -----------------------------------------------------------------------------
    def observe(self) -> np.ndarray:
        """(n, 46) float32 percepts of the present poses (noise keyed by robot key and step)."""
        p = self.p
        segs = self.segments()
        rel = np.concatenate([self.sonar_rel, self.laser_rel])
        d = raycast(self.pose[:, :2], self.pose[:, 2:3] + rel[None, :], segs, max(p.sonar_max, p.laser_range))
        noise = hash_normal(self.key, self.t, N_SONAR + N_LASER)
        sonar = np.clip(d[:, :N_SONAR] * np.exp(p.sonar_noise * noise[:, :N_SONAR]), p.sonar_min, p.sonar_max)
        sonar = np.log(sonar / p.sonar_min) / np.log(p.sonar_max / p.sonar_min)
        laser = np.minimum(d[:, N_SONAR:], p.laser_range).reshape(self.n, N_LASER, 3).mean(-1)
        laser = np.clip(laser / p.laser_range + p.laser_noise * noise[:, N_SONAR:], 0.0, 1.0)
        b, _, _ = self.bearing()
        cam = np.exp(-0.5 * ((b[:, None] - self.cam_centres[None, :]) / np.deg2rad(p.camera_sigma)) ** 2)
        seen = self.visible() & ~self.occluded() if p.occlusion else self.visible()
        cam = cam * seen[:, None]
        return np.concatenate([sonar, laser, cam], 1).astype(np.float32)

    # -- motion ------------------------------------------------------------------------------
    def _clearance(self, heading: np.ndarray, segs: np.ndarray, idx: np.ndarray | None = None) -> np.ndarray:
        """How far the robot's disc can travel along each of ``heading`` (N, H) before it touches
        anything (less the safety margin): the *projected path* is the swept disc, probed by rays
        parallel to the heading across the robot's width (§IV: "whenever the projected path of
        the robot was blocked by an obstacle"). Exact for walls and boxes wider than the ray
        spacing (every wall, furniture and obstacle here)."""
        R = self.p.radius + self._MARGIN
        lat = np.linspace(-R, R, 7)
        n, h = heading.shape
        xy = self.pose[:, :2] if idx is None else self.pose[idx, :2]
        perp = np.stack([-np.sin(heading), np.cos(heading)], -1)  # n h 2
        org = xy[:, None, None, :] + lat[None, None, :, None] * perp[:, :, None, :]  # n h L 2
        ang = np.broadcast_to(heading[:, :, None], (n, h, len(lat)))
        d = raycast(org.reshape(n, -1, 2), ang.reshape(n, -1), segs, 10.0).reshape(n, h, len(lat))
        # the disc's front reaches a point at lateral offset y after the centre went t - sqrt(R² - y²)
        return (d - np.sqrt(np.maximum(R * R - lat * lat, 0.0))).min(-1)

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """Apply one action per robot (validated by the caller). Returns obs, reward, terminated,
        truncated, info{"is_success", "lost", "avoided"}; finished robots must be reset by the caller."""
        p = self.p
        a = np.asarray(actions, np.int64)
        segs = self.segments()
        dtheta = np.deg2rad(TURN_DEG[a]) / p.substeps
        travel = TRAVEL_M[a] / p.substeps
        halted = self.succeeded()
        avoided = np.zeros(self.n, bool)
        cand = np.deg2rad(self._AVOID_OFFSETS)
        for _ in range(p.substeps):
            move = ~halted
            # the commanded turn is always executed: a round robot can always turn on the spot
            head = self.pose[:, 2] + np.where(move, dtheta, 0.0)
            # pre-coded obstacle avoidance (§IV), whatever the command: when the projected path is
            # blocked, change the motion direction by the smallest deflection (10 ... 90 deg) that
            # frees it, and decelerate with the remaining clearance; when no direction is free, stop
            clear = self._clearance(head[:, None], segs)[:, 0]
            pick = np.zeros(self.n, np.int64)
            bl = np.flatnonzero(move & (clear < p.turn_dist))
            # of two equal deflections, the one on the side of the commanded turn comes first
            side = np.where(dtheta < 0, -1.0, 1.0)
            if len(bl):  # only the blocked robots search the other deflections
                clear_c = self._clearance(head[bl, None] + side[bl, None] * cand[None, :], segs[bl], bl)
                ok = clear_c >= p.turn_dist
                pick[bl] = np.where(ok.any(1), ok.argmax(1), 0)
                clear[bl] = clear_c[np.arange(len(bl)), pick[bl]]
            head = head + side * cand[pick]
            avoided |= move & ((pick > 0) | (clear < p.slow_dist))
            scale = np.clip((clear - p.stop_dist) / (p.slow_dist - p.stop_dist), 0.0, 1.0)
            dist = np.where(move, np.minimum(travel * scale, np.maximum(clear - p.stop_dist, 0.0)), 0.0)
            # the disc must stay clear of every segment: shorten the move (full, 1/2, 1/4, none)
            frac = np.array([1.0, 0.5, 0.25, 0.0])
            cand_xy = (
                self.pose[:, None, :2]
                + (dist[:, None] * frac)[..., None] * np.stack([np.cos(head), np.sin(head)], -1)[:, None, :]
            )
            free = (wall_distance(cand_xy, segs) > p.radius + self._MARGIN) | (frac == 0.0)
            dist = dist * frac[free.argmax(1)]
            self.pose[:, 2] = wrap(head)
            self.pose[:, 0] += dist * np.cos(head)
            self.pose[:, 1] += dist * np.sin(head)
            halted |= self.succeeded()
        self.t += 1
        success = self.succeeded()
        lost = ~success & ~self.visible()
        terminated = success | lost
        truncated = ~terminated & (self.t >= self.max_steps)
        reward = np.where(success, 100.0, np.where(lost, -100.0, 0.0))
        return (
            self.observe(),
            reward,
            terminated,
            truncated,
            {"is_success": success, "lost": lost, "avoided": avoided},
        )

    # -- maps for plots ----------------------------------------------------------------------
    def occupancy(self, i: int = 0, res: float = 0.05) -> np.ndarray:
        """(H, W) occupancy grid of robot i's world (1 = wall/furniture/obstacle), for plots."""
        xs = np.arange(0, self.room.width, res) + res / 2
        ys = np.arange(0, self.room.depth, res) + res / 2
        gx, gy = np.meshgrid(xs, ys)
        pts = np.stack([gx.ravel(), gy.ravel()], 1)
        occ = self.occupied(
            pts, np.broadcast_to(self.obstacles[i], (len(pts), *self.obstacles[i].shape)), 0.0
        )
        return occ.reshape(gy.shape).astype(np.float32)
