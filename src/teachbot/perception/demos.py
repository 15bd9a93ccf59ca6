"""Scripted reaching demonstrations of the simulated arm, rendered offscreen and written as videos.

Each demo starts from a varied configuration (the analytic IK of a random reachable tool position
in front of the arm, seeded) and moves in joint space along a minimum-jerk profile
s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 to the goal configuration IK(goal), arriving at the last
frame. Every command goes through the arm's safety layer. Frames come from :class:`ArmCamera`:
a fixed free camera closer to the arm than the scene's ``workspace`` camera (at 64x64 the arm
would be ~15 px there), without shadows (6x faster on CPU), with the green goal marker hidden (the goal is given by an image here,
so a marker would leak it into the frames).

Written next to the videos: ``goal.png`` (the goal configuration rendered; the last frame of
every demo), ``goal.json`` (goal tool xyz and joint angles, so envs can report the true error) and
``demos.json`` (start angles per video).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from teachbot.config import check, field
from teachbot.io import atomic_write_json

CAMERA_LOOKAT = (0.08, 0.0, 0.12)
CAMERA: dict[str, Any] = {"lookat": CAMERA_LOOKAT, "distance": 0.75, "azimuth": -60.0, "elevation": -30.0}


@dataclass(frozen=True)
class Randomization:
    """Domain randomization of demo frames (Tobin et al. 2017), ``make-demos --randomize``.

    Drawn once per video (a demonstration is one recording: one light, one camera placement), from
    the demos' seed: link/floor colours and the light (:meth:`SimArm.randomize_appearance`), the
    camera's look-at point and distance moved by up to ``camera_shift`` m and its azimuth/elevation
    by up to ``camera_degrees``, and ``distractors`` random boxes/spheres/cylinders standing on
    the floor outside the arm's reach (0.40-0.55 m from its base)."""

    appearance: bool = field(True, "random link/floor colours and light colour/position")
    camera_shift: float = field(0.03, "max camera look-at/distance change [m]")
    camera_degrees: float = field(3.0, "max camera azimuth/elevation change [deg]")
    distractors: int = field(3, "random objects on the floor behind/beside the arm")

    def __post_init__(self) -> None:
        check(self.camera_shift >= 0, "camera_shift", self.camera_shift, "must be >= 0")
        check(self.camera_degrees >= 0, "camera_degrees", self.camera_degrees, "must be >= 0")
        check(0 <= self.distractors <= 20, "distractors", self.distractors, "must be in [0, 20]")


class ArmCamera:
    """Renders a :class:`~teachbot.robots.arm.sim.SimArm` from the perception camera, marker hidden."""

    def __init__(self, robot: Any, size: int = 64, hide_goal_marker: bool = True):
        import mujoco

        import teachbot.robots.arm.sim  # noqa: F401  (sets MUJOCO_GL=osmesa before mujoco loads)

        self.robot, self.size = robot, int(size)
        # Shadows cost ~85 % of an osmesa frame (74 -> 12 ms at 64x64 on this CPU); the demos and the
        # env both render through this class, so frames stay alike.
        robot.model.light_castshadow[:] = 0
        self._marker = -1
        if hide_goal_marker:
            self._marker = mujoco.mj_name2id(robot.model, mujoco.mjtObj.mjOBJ_GEOM, "goal_marker")
        self._hide_marker()
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.cam = cam
        self.distractors: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []
        self._renderer: Any = None
        self.set_view(CAMERA)

    def _hide_marker(self) -> None:
        if self._marker >= 0:
            self.robot.model.geom_rgba[self._marker, 3] = 0.0

    def set_view(self, view: dict[str, Any]) -> None:
        self.cam.lookat[:] = view["lookat"]
        self.cam.distance, self.cam.azimuth = view["distance"], view["azimuth"]
        self.cam.elevation = view["elevation"]

    def randomize(self, r: Randomization, rng: np.random.Generator) -> dict[str, Any]:
        """Draw a new appearance, camera pose and distractor set; returns what was drawn."""
        import mujoco

        if r.appearance:
            self.robot.randomize_appearance(rng)
            self._hide_marker()  # randomize_appearance restores the original colours first
        s, d = r.camera_shift, r.camera_degrees
        view = {
            "lookat": (np.asarray(CAMERA["lookat"]) + rng.uniform(-s, s, 3)).tolist(),
            "distance": float(CAMERA["distance"] + rng.uniform(-s, s)),
            "azimuth": float(CAMERA["azimuth"] + rng.uniform(-d, d)),
            "elevation": float(CAMERA["elevation"] + rng.uniform(-d, d)),
        }
        self.set_view(view)
        kinds = (mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CYLINDER)
        self.distractors = []
        for _ in range(r.distractors):
            k = int(rng.integers(len(kinds)))
            h = rng.uniform(0.02, 0.05)
            rad, ang = rng.uniform(0.40, 0.55), rng.uniform(-np.pi, np.pi)
            pos = np.array([rad * np.cos(ang), rad * np.sin(ang), h])
            rgba = np.append(rng.uniform(0.0, 1.0, 3), 1.0)
            self.distractors.append((int(kinds[k]), np.array([h, h, h]), pos, rgba))
        return {**view, "distractors": len(self.distractors)}

    def close(self) -> None:
        """Free the distractor renderer's GL context now (in its own context), not at interpreter exit."""
        if self._renderer is not None:
            from teachbot.robots.arm.sim import close_renderer

            r, self._renderer = self._renderer, None
            close_renderer(r)

    def __call__(self) -> np.ndarray:
        if not self.distractors:
            return self.robot.render(width=self.size, height=self.size, camera=self.cam)
        import mujoco

        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.robot.model, height=self.size, width=self.size)
        r = self._renderer
        r.update_scene(self.robot.data, camera=self.cam)
        sc = r.scene
        for kind, size, pos, rgba in self.distractors:  # extra scene geoms: drawn, never simulated
            if sc.ngeom >= sc.maxgeom:
                break
            mujoco.mjv_initGeom(
                sc.geoms[sc.ngeom], kind, size, pos, np.eye(3).ravel(), rgba.astype(np.float32)
            )
            sc.ngeom += 1
        return np.asarray(r.render(), dtype=np.uint8)


@contextlib.contextmanager
def arm_camera(size: int = 64) -> Iterator[tuple[Any, ArmCamera]]:
    """A connected simulated arm and its perception camera; both closed on leaving (a Ctrl-C too:
    their GL contexts are freed then, not by finalizers at interpreter exit)."""
    from teachbot.robots.arm.sim import SimArm

    robot = SimArm()
    robot.connect()
    cam = ArmCamera(robot, size)
    try:
        yield robot, cam
    finally:
        cam.close()
        robot.close()


#: vertical field of view of the perception camera [deg] (MuJoCo's default for a free camera)
CAMERA_FOVY = 45.0
#: a goal is visible when its tool point projects inside this fraction of the image's half-width
VIEW_MARGIN = 0.92


def project(points: np.ndarray, view: dict[str, Any] | None = None, fovy: float = CAMERA_FOVY) -> np.ndarray:
    """World points (..., 3) [m] -> image coordinates (..., 2) of the perception camera ``view``
    (default :data:`CAMERA`): x to the right, y down, -1..1 across the image (pinhole model of
    MuJoCo's free camera: it looks at ``lookat`` from ``distance`` along azimuth/elevation).
    Points behind the camera get NaN."""
    v = CAMERA if view is None else view
    az, el = np.radians(float(v["azimuth"])), np.radians(float(v["elevation"]))
    fwd = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    pos = np.asarray(v["lookat"], float) - float(v["distance"]) * fwd
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    rel = np.asarray(points, float) - pos
    depth = rel @ fwd
    f = 1.0 / np.tan(np.radians(fovy) / 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.stack([f * (rel @ right) / depth, -f * (rel @ up) / depth], axis=-1)
    return np.where((depth > 0)[..., None], uv, np.nan)


def goal_in_view(goal: np.ndarray, view: dict[str, Any] | None = None, margin: float = VIEW_MARGIN) -> bool:
    """True if the tool at ``goal`` (and the arm's joints in its goal configuration) lie inside the
    camera image (within ``margin`` of the border): only then can a goal image show the goal."""
    from teachbot.robots.arm.kinematics import fk_points

    pts = fk_points(goal_configuration(np.asarray(goal, float))[None])[0]
    uv = project(pts, view)
    return bool(np.isfinite(uv).all() and (np.abs(uv) <= margin).all())


def parse_goal(spec: str | None, seed: int = 0) -> np.ndarray:
    """A goal from the command line: ``X,Y,Z`` in metres (arm base frame), ``random`` (a reachable
    goal in front of the arm, drawn from ``seed``, that the camera sees) or ``fixed`` / None (the
    arm's fixed goal). An unreachable or unseen goal raises ``ValueError`` naming it."""
    from teachbot.envs.arm.reach import FIXED_GOAL, check_goal, sample_goal
    from teachbot.robots.arm.kinematics import WorkspaceError

    if spec is None or spec == "fixed":
        return np.asarray(FIXED_GOAL, float)
    if spec == "random":
        rng = np.random.default_rng(seed)
        for _ in range(1000):
            g = sample_goal("front", rng)
            if goal_in_view(g):
                return g
        raise ValueError(f"no goal seen by the camera in 1000 draws (seed {seed})")  # pragma: no cover
    parts = spec.split(",")
    try:
        xyz = [float(p) for p in parts]
    except ValueError:
        raise ValueError(
            f"goal {spec!r}: expected X,Y,Z in metres (e.g. 0.15,0.05,0.2), 'random' or 'fixed'"
        ) from None
    if len(xyz) != 3:
        raise ValueError(f"goal {spec!r}: expected 3 coordinates X,Y,Z in metres, got {len(xyz)}")
    try:
        g = check_goal(xyz)
    except WorkspaceError as e:
        raise ValueError(str(e)) from None
    if not goal_in_view(g):
        raise ValueError(
            f"goal {spec!r}: the arm at that goal is outside the perception camera's image (camera "
            f"looks at {CAMERA['lookat']} from {CAMERA['distance']} m); choose a goal the camera sees"
        )
    return g


def min_jerk(n: int) -> np.ndarray:
    """s(tau) for tau = 0, 1/(n-1), ..., 1: 0 -> 1 with zero velocity and acceleration at both ends."""
    tau = np.linspace(0.0, 1.0, n)
    return 10 * tau**3 - 15 * tau**4 + 6 * tau**5


def goal_configuration(goal: np.ndarray) -> np.ndarray:
    from teachbot.robots.arm.kinematics import ik

    q, ok = ik(np.asarray(goal, float))
    if not ok:
        raise ValueError(f"goal {np.round(goal, 3).tolist()} is not reachable by the arm")
    return q


def random_start(rng: np.random.Generator) -> np.ndarray:
    """A varied, safe start: IK of a random reachable tool position in front of the arm."""
    from teachbot.envs.arm.reach import sample_goal
    from teachbot.robots.arm.kinematics import ik

    while True:  # ik's pitch grid can miss a draw at the edge of reach (NaN angles): draw again
        q, found = ik(sample_goal("front", rng))
        if found:
            return q


def render_demo(
    robot: Any, camera: ArmCamera, start: np.ndarray, goal_q: np.ndarray, frames: int
) -> np.ndarray:
    """Drive ``robot`` from ``start`` to ``goal_q`` through the safety layer; (frames, S, S, 3) uint8.

    The servos lag the profile a little, so the last frame is near (not exactly at) the goal pose;
    ``make_demos`` records the final tool error of each demo."""
    from teachbot.envs.arm.reach import arm_safety

    safety = arm_safety(action_scale=0.1)
    state = robot.reset(start)
    out = [camera()]
    s = min_jerk(frames)
    for k in range(1, frames):
        want = start + s[k] * (goal_q - start)
        robot.command(safety.filter(want, state.positions))
        state = robot.read()
        out.append(camera())
    return np.stack(out)


def make_demos(
    out: str | Path,
    n: int = 10,
    frames: int = 100,
    size: int = 64,
    seed: int = 0,
    suffix: str = ".mp4",
    goal: Any = None,
    progress: bool = True,
    randomize: Randomization | None = None,
    randomize_seed: int | None = None,
    stop: Any = None,
) -> dict[str, Any]:
    """Write ``n`` demos ``demo_000<suffix>`` ... into ``out``; returns what ``demos.json`` holds.

    ``goal``: one goal (3,) [m], several (K, 3), or None (the arm's fixed goal). With K goals the
    videos take them in turn (video i ends at goal i mod K) and each goal gets its image and true
    position as ``goal_00k.png`` / ``goal_00k.json``; ``goal.png`` / ``goal.json`` are the first
    goal's either way.

    ``stop``: a callable checked after each video (e.g. a first Ctrl-C's flag); when it returns true
    the goal image and ``demos.json`` are written for the finished videos, ``info["interrupted"]``.

    ``randomize``: a new :class:`Randomization` draw per video from ``randomize_seed`` (default
    ``seed``; its own stream, so the starts are those of the clean set of the same seed). The goal
    images are rendered with the clean camera either way."""
    from tqdm import tqdm

    from teachbot.envs.arm.reach import FIXED_GOAL
    from teachbot.perception.video import write_image, write_video
    from teachbot.robots.arm.sim import SimArm

    if n < 1 or frames < 3:
        raise ValueError(f"n={n}, frames={frames}: need n >= 1 and frames >= 3")
    goals = np.asarray(FIXED_GOAL if goal is None else goal, float).reshape(-1, 3)
    gqs = [goal_configuration(g) for g in goals]  # raises ValueError naming an unreachable goal
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    robot = SimArm()
    robot.connect()
    cam = ArmCamera(robot, size)
    rng = np.random.default_rng(seed)
    info: dict[str, Any] = {
        "goal_xyz": goals[0].tolist(),
        "goal_joints": gqs[0].tolist(),
        "goals_xyz": goals.tolist(),
        "frames": frames,
        "size": size,
        "seed": seed,
        "videos": [],
        "video_goal": [],
        "starts": [],
        "final_error_m": [],
        "randomize": asdict(randomize) if randomize is not None else None,
        "randomize_seed": (seed if randomize_seed is None else randomize_seed) if randomize else None,
        "views": [],
    }
    goal_imgs = []
    for gq in gqs:  # the goal images: rendered before any randomization (clean scene and camera)
        robot.reset(gq)
        goal_imgs.append(cam())
    rrng = np.random.default_rng([seed if randomize_seed is None else randomize_seed, 7])
    for i in tqdm(range(n), disable=not progress, desc="rendering demos", unit="video"):
        k = i % len(goals)
        start = random_start(rng)
        if randomize is not None:
            info["views"].append(cam.randomize(randomize, rrng))
        video = render_demo(robot, cam, start, gqs[k], frames)
        name = f"demo_{i:03d}{suffix}"
        write_video(d / name, video)
        info["videos"].append(name)
        info["video_goal"].append(k)
        info["starts"].append(start.tolist())
        info["final_error_m"].append(float(np.linalg.norm(robot.read().sensors["tool"] - goals[k])))
        if stop is not None and i + 1 < n and stop():
            info["interrupted"] = True
            break
    names = ["goal"] if len(goals) == 1 else ["goal"] + [f"goal_{k:03d}" for k in range(len(goals))]
    for name in names:
        k = 0 if name == "goal" else int(name[5:])
        write_image(d / f"{name}.png", goal_imgs[k])
        atomic_write_json(d / f"{name}.json", {"goal_xyz": goals[k].tolist(), "goal_joints": gqs[k].tolist()})
    info["goal_image"] = str(d / "goal.png")
    info["goal_images"] = [str(d / f"{nm}.png") for nm in names[1:]] or [info["goal_image"]]
    atomic_write_json(d / "demos.json", info)
    robot.close()
    return info
