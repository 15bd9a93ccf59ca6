"""The end-to-end grasper loop (Robotic Grasper using Raspberry Pi): camera frame -> N x N grayscale -> Q-network -> one motor step.

Each step (§V-A): read the newest camera frame through the buffer-less capture
(:class:`~teachbot.robots.camera.BufferlessCamera`, ``read_latest(max_age)``), convert it to 8-bit
grayscale and downsample it to N x N (area averaging), feed it /255 to the numpy-only policy
(:class:`~teachbot.embedded.qpolicy.QPolicy`; "I don't know" becomes a random other action), turn
the action into one fixed step of one joint ("a fixed step size of 1 degree"), pass the target
through the :class:`~teachbot.safety.SafetyLayer` and command the motors.

Action -> joint (the sim's convention, :mod:`teachbot.envs.grasp_grid`): 0/1 hip CW/CCW (+/- 1 deg),
2/3 shoulder CW/CCW, 4/5 elbow CW/CCW, 6 close the gripper. :class:`GridWorld` is the fake that
closes the loop without hardware: it turns the arm's joint angles back into the grid simulation's
object cell and zoom and renders the camera frame from them.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from teachbot.robots.base import RobotDriver
from teachbot.robots.pi_arm.grid_world import GRIP, centre_cells, render_image
from teachbot.robots.pi_arm.motors import JOINT_HIGH, JOINT_LOW, arm_safety
from teachbot.safety import SafetyLayer, validate_action

#: joint index and sign of each of actions 0-5 (6: gripper)
ACTION_JOINT = ((0, +1), (0, -1), (1, +1), (1, -1), (2, +1), (2, -1))
_SEVEN = gym.spaces.Discrete(7)  # what the loop may execute: IDK is resolved by the policy first


class Policy(Protocol):
    def act(self, obs: np.ndarray) -> tuple[int, bool]: ...


def to_gray(frame: np.ndarray) -> np.ndarray:
    """(H, W, 3) RGB uint8 -> (H, W) float32 luma (ITU-R BT.601, as OpenCV's RGB2GRAY)."""
    f = np.asarray(frame)
    if f.ndim == 2:
        return f.astype(np.float32)
    if f.ndim != 3 or f.shape[2] < 3:
        raise ValueError(f"frame of shape {f.shape}: expected (H, W) or (H, W, 3)")
    return f[..., 0] * np.float32(0.299) + f[..., 1] * np.float32(0.587) + f[..., 2] * np.float32(0.114)


def preprocess(frame: np.ndarray, grid: int) -> np.ndarray:
    """A camera frame -> the network's input: (grid*grid,) float32 in [0, 1] (8-bit grayscale / 255).

    With OpenCV (as the paper): ``cvtColor(RGB2GRAY)`` + ``resize(INTER_AREA)``; without it, numpy
    BT.601 luma and block means over a centred crop to a multiple of ``grid``. Both are exact for
    frames whose size is a multiple of ``grid`` and whose pixels are black or white (the fake's).
    """
    f = np.asarray(frame)
    if f.ndim not in (2, 3) or f.shape[0] < grid or f.shape[1] < grid:
        raise ValueError(f"frame of shape {f.shape}: expected (H, W[, 3]) of at least {grid}x{grid}")
    try:
        import cv2
    except ImportError:  # pragma: no cover - opencv is a dependency; a bare Pi may lack it
        cv2 = None  # type: ignore[assignment]
    if cv2 is not None and f.dtype == np.uint8:
        g = cv2.cvtColor(f, cv2.COLOR_RGB2GRAY) if f.ndim == 3 else f
        small = cv2.resize(g, (grid, grid), interpolation=cv2.INTER_AREA)
        return (small.astype(np.float32) / np.float32(255.0)).reshape(-1)
    g = to_gray(f)
    h, w = g.shape
    bh, bw = h // grid, w // grid
    top, left = (h - bh * grid) // 2, (w - bw * grid) // 2
    g = g[top : top + bh * grid, left : left + bw * grid]
    small = g.reshape(grid, bh, grid, bw).mean(axis=(1, 3))
    return (np.round(small) / np.float32(255.0)).astype(np.float32).reshape(-1)


def action_target(action: int, current: np.ndarray, step_deg: float = 1.0) -> np.ndarray:
    """The joint target an action asks for: one fixed step of one joint, or the gripper closed."""
    t = np.asarray(current, float).copy()
    if action == GRIP:
        t[3] = 1.0
    else:
        j, s = ACTION_JOINT[action]
        t[j] += s * step_deg
    return t


class Grasper:
    """The robot loop: camera -> policy -> SafetyLayer -> motors, one fixed step per frame."""

    def __init__(
        self,
        camera: Any,
        robot: RobotDriver,
        policy: Policy,
        safety: SafetyLayer,
        grid: int,
        step_deg: float = 1.0,
        max_age: float | None = 0.5,
        timeout: float = 2.0,
    ):
        self.camera, self.robot, self.policy, self.safety = camera, robot, policy, safety
        self.grid, self.step_deg, self.max_age, self.timeout = grid, step_deg, max_age, timeout
        self.log: list[dict[str, Any]] = []

    def step(self) -> dict[str, Any]:
        frame, ts = self.camera.read_latest(max_age=self.max_age, timeout=self.timeout)
        obs = preprocess(frame, self.grid)
        t0 = time.perf_counter()
        action, idk = self.policy.act(obs)
        infer_s = time.perf_counter() - t0
        a = int(validate_action(action, _SEVEN))
        current = self.robot.read().positions
        safe = self.safety.filter(action_target(a, current, self.step_deg), current)
        self.robot.command(safe)
        rec = {
            "action": a,
            "idk": idk,
            "frame_age_s": time.monotonic() - ts,
            "infer_s": infer_s,
            "target": safe.tolist(),
        }
        self.log.append(rec)
        return rec

    def run(
        self, max_steps: int, grasped: Callable[[], bool] | None = None, settle_s: float = 0.0
    ) -> dict[str, Any]:
        """Step until ``grasped()`` after a gripper action (a pressure switch on the real arm) or ``max_steps``."""
        for k in range(max_steps):
            rec = self.step()
            if settle_s:
                time.sleep(settle_s)  # let the camera see the motion before the next decision
            if rec["action"] == GRIP:
                if grasped is not None and grasped():
                    return {"success": True, "steps": k + 1, "idk": sum(r["idk"] for r in self.log)}
                self.robot.command(self._open_gripper())
        return {"success": False, "steps": max_steps, "idk": sum(r["idk"] for r in self.log)}

    def _open_gripper(self) -> np.ndarray:
        cur = self.robot.read().positions
        t = cur.copy()
        t[3] = 0.0
        return self.safety.filter(t, cur)


class GridWorld:
    """The fake world for :class:`Grasper`: joint angles -> the grid sim's object cell and zoom.

    The object starts at ``start = (row, col)`` with the arm at ``robot.start``; 1 degree of hip CW
    moves the object's image one column right, of shoulder CW one row down, of elbow CW one zoom
    level in (as the env's actions 0-5). ``render()`` gives the (N*s, N*s, 3) frame a webcam would.
    """

    def __init__(
        self,
        robot: Any,
        grid: int,
        start: tuple[int, int],
        zoom_levels: int = 2,
        scale: int = 8,
        step_deg: float = 1.0,
    ):
        self.robot, self.grid, self.start, self.zoom_levels = robot, grid, start, zoom_levels
        self.scale, self.step_deg = scale, step_deg
        self.origin = np.asarray(robot.start, float)

    def state(self) -> tuple[int, int, int]:
        d = np.round((self.robot.positions() - self.origin) / self.step_deg).astype(int)
        return (
            self.start[0] + int(d[1]),
            self.start[1] + int(d[0]),
            int(np.clip(d[2], 0, self.zoom_levels - 1)),
        )

    def render(self) -> np.ndarray:
        r, c, z = self.state()
        img = (render_image(self.grid, r, c, z) * 255).astype(np.uint8)
        big = np.kron(img, np.ones((self.scale, self.scale), np.uint8))
        return np.repeat(big[:, :, None], 3, axis=2)

    def safety(self) -> SafetyLayer:
        """Joint limits that keep the object in the image (the sim's motor stops), 1 step per command."""
        r0, c0 = self.start
        lo, hi = JOINT_LOW.copy(), JOINT_HIGH.copy()
        lo[0], hi[0] = (
            self.origin[0] - c0 * self.step_deg,
            self.origin[0] + (self.grid - 1 - c0) * self.step_deg,
        )
        lo[1], hi[1] = (
            self.origin[1] - r0 * self.step_deg,
            self.origin[1] + (self.grid - 1 - r0) * self.step_deg,
        )
        lo[2], hi[2] = self.origin[2], self.origin[2] + (self.zoom_levels - 1) * self.step_deg
        return arm_safety(self.step_deg, np.maximum(lo, JOINT_LOW), np.minimum(hi, JOINT_HIGH))

    def grasped(self) -> bool:
        r, c, z = self.state()
        return (r, c) in centre_cells(self.grid) and z == self.zoom_levels - 1


def main(argv: list[str] | None = None) -> int:
    """``python -m teachbot.robots.pi_arm.grasper --policy idk_policy.npz`` (fake world, fake GPIO), or on a
    Pi ``--camera 0 --gpio auto`` (no world model: runs until the gripper closes or ``--steps``).

    Needs numpy, OpenCV (for a camera) and gymnasium only: neither torch nor MuJoCo is imported
    (docs/hardware/pi-grasper.md). Prints one JSON line; exit 0 if grasped, 1 if not,
    2 for bad input (a missing or broken policy file, a camera that does not open, no GPIO)."""
    import argparse
    import json
    import sys

    from teachbot.embedded.qpolicy import QPolicy
    from teachbot.robots.base import RobotError
    from teachbot.robots.camera import RenderCamera, open_camera
    from teachbot.robots.pi_arm.motors import ArmMotors, arm_safety

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("--policy", required=True, help="weights exported by teachbot.embedded.export")
    ap.add_argument("--camera", default="", help="device index / file / URL; empty: the fake GridWorld")
    ap.add_argument("--gpio", default="fake", help="auto | rpi | gpiozero | fake")
    ap.add_argument("--start", default="0,7", help="fake world: the object's start cell row,col")
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)

    def fail(msg: str) -> int:
        print(f"grasper: error: {msg}", file=sys.stderr)
        return 2

    try:
        policy = QPolicy.load(a.policy, seed=a.seed)
    except (OSError, KeyError, ValueError) as e:
        return fail(f"cannot load policy {a.policy!r}: {type(e).__name__}: {e}")
    try:
        arm = ArmMotors(gpio=a.gpio)
        arm.connect()
    except (RobotError, ValueError) as e:
        return fail(f"GPIO {a.gpio!r}: {e}")
    try:
        if a.camera:
            cam = open_camera(int(a.camera) if a.camera.isdigit() else a.camera)
            if cam is None:
                return fail(f"no camera for {a.camera!r}")
            with cam:
                out = Grasper(cam, arm, policy, arm_safety(), policy.grid).run(a.steps, grasped=lambda: True)
        else:
            r, c = (int(v) for v in a.start.split(","))
            world = GridWorld(arm, policy.grid, (r, c))
            with RenderCamera(world.render, fps=100.0) as cam:
                g = Grasper(cam, arm, policy, world.safety(), policy.grid, max_age=None)
                out = g.run(a.steps, grasped=world.grasped, settle_s=0.03)
    except RobotError as e:
        return fail(str(e))
    finally:
        arm.close()
    print(json.dumps(out))
    return 0 if out["success"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
